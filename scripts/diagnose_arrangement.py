"""Diagnose a sequential model on simulated drives (SYNTHETIC data, labels known).

    python scripts/diagnose_arrangement.py [--model models/cropweed_arrangement_seq.pt]
        [--sequences 2000] [--seed 777] [--fields-per-subset 20] [--out runs/diag_arrangement]
        [--threads 1] [--check-cli] [--no-progress]

Run from the repository root. The data is ``sim:arrangement:N:SEED`` (N = ``--sequences``; or
``--test-set NAME``: ``sim:NAME:N:SEED`` of another arrangement set or of a realistic preset,
``bonn2016``, ``stuttgart``, ``bonn2017``, for the generalisation models; a preset's fields all
share its row offset, so "another field's history" there still shows the row line),
scored exactly as ``cropweed evaluate --model M --data sim:arrangement:N:SEED`` scores it: the
same drives (one simulated field each, 5 sequences per field), the same keyframe sequences, the
same resizing, frame cache and history, and the same object-wise metric. The first 100 sequences
(20 fields) of seed 777 are the official test set ``sim:arrangement:100:777``; ``--check-cli``
also runs ``cropweed_ros.eval.commands.evaluate`` and stops with an error unless its metrics equal
this script's "true history" row.

What it computes:

1. The object-wise metric over all N sequences (avg F1, crop / weed / intra-row recall and
   precision), and the spread of avg F1 over consecutive, disjoint subsets of K fields
   (``--fields-per-subset``; K = 20 fields = 100 sequences, the size of the official test set):
   mean, sample sd, 5th / 95th percentile, and the first subset (= ``sim:arrangement:5K:SEED``).
   Only complete subsets count.
2. The same metric with no history (the runner's start-of-drive policy: the current frame's own
   code stands in for every past code, as at the start of a drive) and with another field's
   history (field k gets the past codes of the last sequence of field k - 1; field 0 those of the
   last field), to show what the history contributes.
3. The error breakdown by ground-truth object, exactly the objects the metric counts (class-wise
   8-connected components of at least 0.5 cm^2): crops, intra-row weeds and off-row weeds, with
   n, % correct (for each of the three histories), and share of all errors (true history).
4. Idealised lattice classifiers from the simulator's ground truth (perfect segmentation; the
   intra-row spacing d, the row lines and each object's visible-pixel centroid known). A GT object
   is called crop when it lies within t sigma (sigma = the crops' position noise, 0.1 d) of a slot
   of the crop lattice the classifier assumes, at most one crop per slot (the closest), t tuned
   over 1-4 for the best avg F1. The lattice phase is
   A: the true one (A0: the same without the one-crop-per-slot rule);
   C1 / C4: carried from the previous / the oldest keyframe of the sequence assuming the nominal
   keyframe gap (the mean over the run), so off by the true gap's deviation from it;
   B: fitted to the current frame's in-row objects only (per row, 2 mm grid);
   B+C1: that fit with a Gaussian prior from C1.
   They are scored object by object (no soil: every object is crop or weed), like the model rows
   of that table.

Prints a short table and writes OUT/diagnosis.json (every figure, plus per-field and per-subset
values) and OUT/diagnosis.md (the tables). Runtime on one CPU thread: about 0.1 s per sequence.
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse
import dataclasses
import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from tqdm import tqdm

from cropweed_ros.eval.commands import (
    _MIN_EVAL_LEN,
    SEQUENCES_PER_DRIVE,
    _DriveCache,
    _drives,
    evaluate,
    parse_data_spec,
)
from cropweed_ros.eval.metric import MetricResult, ObjectMetric, format_table
from cropweed_ros.model.inference import ModelRunner, model_input_size
from cropweed_ros.sim.config import PRESETS
from cropweed_ros.sim.simulator import Simulator, sim_info
from cropweed_ros.train.data import ARRANGEMENT_TEST_SETS, drive_offsets, drive_sequences
from cropweed_ros.types import ClassId, Frame

CROP, WEED, SOIL = int(ClassId.CROP), int(ClassId.WEED), int(ClassId.SOIL)
#: the test sets this diagnosis runs on: the arrangement sets and the realistic presets
TEST_SETS = [*sorted(ARRANGEMENT_TEST_SETS), *sorted(PRESETS)]
#: model variants: which past codes the target frame is segmented with
VARIANTS = {"history": "true history", "no_history": "no history (start of drive)",
            "other_field": "another field's history"}
SHORT = {"history": "hist", "no_history": "no hist", "other_field": "other field"}
#: lattice classifiers: the window t (in sigma) is tuned over this grid
T_GRID = np.arange(1.0, 4.01, 0.25)
#: grid step (m) of the current-frame phase fit (B)
FIT_STEP = 0.002


# ----------------------------------------------------------------------------------------- helpers
class _FrameMemo:
    """``drive.get`` that keeps the last few rendered Frames, so the target's simulator ground
    truth is read without rendering it twice."""

    def __init__(self, get: Any, capacity: int) -> None:
        self._get, self._capacity = get, capacity
        self._frames: dict[int, Frame] = {}

    def __call__(self, i: int) -> Frame:
        if i not in self._frames:
            self._frames[i] = self._get(i)
            while len(self._frames) > self._capacity:
                self._frames.pop(next(iter(self._frames)))
        return self._frames[i]


def _f1(tp: float, fp: float, fn: float) -> float:
    den = 2 * tp + fp + fn
    return 2 * tp / den if den > 0 else math.nan


def _pct(v: float | None, digits: int = 1) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{100 * v:.{digits}f}"


def _json_num(v: float) -> float | None:
    return None if not math.isfinite(v) else float(v)


def _metric_summary(r: MetricResult) -> dict[str, Any]:
    """The CLI's figures of one result (fractions), plus the error counts the ceiling table assumes away."""
    out = r.to_dict()
    oc = r.object_confusion
    out["missed_objects"] = int(oc[0][SOIL] + oc[1][SOIL])               # GT objects predicted soil
    out["unmatched_predictions"] = int(r.crop.fp - oc[1][CROP] + r.weed.fp - oc[0][WEED])  # on soil
    return out


def _git_state() -> str:
    try:
        root = Path(__file__).resolve().parents[1]
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, check=True).stdout.strip()
        return head + (" (working tree modified)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


# ------------------------------------------------------------------------------- ground-truth objects
def _gt_objects(labels: np.ndarray, intra: np.ndarray, instances: np.ndarray, wx: np.ndarray, wy: np.ndarray,
                min_px: float, min_vegetation: float, preds: dict[str, np.ndarray | None]
                ) -> dict[str, np.ndarray]:
    """One entry per GT object the metric counts (same components, size filter and matching rule as
    :class:`~cropweed_ros.eval.metric.ObjectMetric`): class, predicted class per variant (-1 when
    not run yet), intra-row flag, image-border / other-class contact, plants in it, world centroid."""
    h, w = labels.shape
    gt = labels.astype(np.int64)
    parts: list[dict[str, np.ndarray]] = []
    for cls in (CROP, WEED):
        other = WEED if cls == CROP else CROP
        n, lab, stats, _ = cv2.connectedComponentsWithStats((gt == cls).astype(np.uint8), connectivity=8)
        area = stats[1:, cv2.CC_STAT_AREA]
        keep = area >= min_px
        flat = lab.ravel()
        obj: dict[str, np.ndarray] = {"cls": np.full(int(keep.sum()), cls, np.int64)}
        for name, pred in preds.items():
            if pred is None:
                obj[name] = np.full(int(keep.sum()), -1, np.int64)
                continue
            counts = np.bincount(flat * 3 + pred.astype(np.int64).ravel(), minlength=n * 3).reshape(n, 3)[1:]
            veg = counts[:, CROP] + counts[:, WEED]
            p = np.where(counts[:, other] > counts[:, cls], other, cls)
            obj[name] = np.where(veg < min_vegetation * area, SOIL, p)[keep]
        flagged = np.bincount(flat, weights=intra.ravel().astype(np.float64), minlength=n)[1:]
        obj["intra"] = ((flagged * 2 > area) & (cls == WEED))[keep]
        x0, y0, bw, bh = (stats[1:, k] for k in range(4))
        obj["border"] = ((x0 == 0) | (y0 == 0) | (x0 + bw == w) | (y0 + bh == h))[keep]
        near_other = cv2.dilate((gt == other).astype(np.uint8), np.ones((3, 3), np.uint8)).ravel()
        obj["touch_other"] = (np.bincount(flat, weights=near_other, minlength=n)[1:] > 0)[keep]
        inst = instances.astype(np.int64).ravel()
        on = (flat > 0) & (inst > 0)
        big = int(inst.max()) + 1
        pairs = np.unique(flat[on] * big + inst[on])
        obj["n_plants"] = np.bincount(pairs // big, minlength=n)[1:][keep]
        obj["cx"] = (np.bincount(flat, weights=wx.ravel(), minlength=n)[1:] / area)[keep]
        obj["cy"] = (np.bincount(flat, weights=wy.ravel(), minlength=n)[1:] / area)[keep]
        parts.append(obj)
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


# ------------------------------------------------------------------------------------ model pass
@dataclasses.dataclass
class Collected:
    """Everything the model pass gathers; per-object and per-sequence arrays."""

    metrics: dict[str, MetricResult]
    field_counts: np.ndarray        # (fields, 9): crop tp fp fn, weed tp fp fn, intra tp fp fn (true history)
    objects: dict[str, np.ndarray]  # per GT object, incl. "seq" and lattice geometry
    seqs: dict[str, np.ndarray]     # per sequence: field, d, sigma, gap_last, gap_total
    n_fields: int
    input_size: tuple[int, int]
    m_per_px: float


def _counts(r: MetricResult) -> list[int]:
    iw = r.intra_weed
    return [r.crop.tp, r.crop.fp, r.crop.fn, r.weed.tp, r.weed.fp, r.weed.fn,
            *((iw.tp, iw.fp, iw.fn) if iw is not None else (0, 0, 0))]


def run_model(runner: ModelRunner, data: str, progress: bool, odometry: bool = True) -> Collected:
    """Segment every sequence of ``data`` with the three histories (one encoding per frame).
    ``odometry``: a ``strip`` model is given where the past frames lie (False: its nominal spacing)."""
    use_offsets = odometry and runner.uses_offsets
    spec = parse_data_spec(data)
    if spec.kind != "sim" or spec.name not in TEST_SETS:
        raise SystemExit(f"{data}: this diagnosis needs sim:NAME:N:SEED data, NAME one of {', '.join(TEST_SETS)}")
    meta = runner.meta
    length = max(_MIN_EVAL_LEN, runner.seq_len)  # the CLI's default --seq-len
    metrics = {v: ObjectMetric() for v in VARIANTS}
    min_vegetation = metrics["history"].min_vegetation
    field_counts: list[list[int]] = []
    objects: list[dict[str, np.ndarray]] = []
    seq_rows: list[dict[str, float]] = []
    deferred: list[tuple[int, list[torch.Tensor], np.ndarray, np.ndarray, float]] = []
    prev_history: list[torch.Tensor] | None = None   # last sequence's past codes, previous field
    prev_offsets: list[float] | None = None
    offsets: list[float] | None = None
    size, res = (meta.input_width, meta.input_height), math.nan
    bar = tqdm(total=spec.count, unit="seq", desc="diagnose", disable=not progress, dynamic_ncols=True)
    drives = _drives(spec, meta.input_width, meta.input_height, length, runner.channels)
    for field_no, (drive, take, _) in enumerate(drives):
        sim: Simulator = drive.get.__self__  # sim_drive's frame getter is Simulator.frame
        memo = _FrameMemo(drive.get, 2 * length + 2)
        drive = dataclasses.replace(drive, get=memo)
        seqs = [s for s in drive_sequences(drive, length, pad=True) if len(set(s)) == len(s)][:take]
        size = model_input_size(drive.camera, drive.mount.height, meta)
        res = drive.camera.scaled(*size).ground_resolution(drive.mount.height)
        if size != (drive.camera.width, drive.camera.height):
            raise SystemExit(f"{data}: frames {drive.camera.width}x{drive.camera.height} are resized to {size}; "
                             "the ground-truth geometry here assumes the model's own size")
        min_px = metrics["history"].min_area_m2 / res ** 2
        cache = _DriveCache(drive, runner, size, 2 * length)
        field_metric = ObjectMetric()
        fcfg, fld = sim.config.field, sim.field
        d = fcfg.intra_row_spacing
        vv, uu = np.mgrid[0:size[1], 0:size[0]]
        bx, by = drive.mount.pixel_to_base(drive.camera, uu.ravel(), vv.ravel())
        history: list[torch.Tensor] = []
        for seq in seqs:
            target = seq[-1]
            info = sim_info(memo(target))
            image, labels, intra = cache.frame(target)
            assert labels is not None and intra is not None
            hist_idx = seq[-runner.seq_len:-1] if runner.seq_len > 1 else ()
            history = [cache.code(i) for i in hist_idx]
            offsets = drive_offsets(drive, hist_idx, target) if use_offsets else None
            feats = runner.encode(image)
            cache.codes[target] = feats[-1]
            preds: dict[str, np.ndarray | None] = {
                "history": runner.segment(feats, history, offsets).argmax(0).astype(np.uint8),
                "no_history": runner.segment(feats, [], [] if use_offsets else None).argmax(0).astype(np.uint8),
                "other_field": (runner.segment(feats, prev_history, prev_offsets).argmax(0).astype(np.uint8)
                                if prev_history is not None else None)}
            if prev_history is None:  # field 0: scored with the last field's history at the end
                deferred.append((len(objects), feats, labels, intra, res))
            for name, pred in preds.items():
                if pred is not None:
                    metrics[name].update(pred, labels, res, intra_row_mask=intra)
            field_metric.update(preds["history"], labels, res, intra_row_mask=intra)
            wx, wy = info.true_pose.base_to_odom(bx, by)
            obj = _gt_objects(labels, intra, info.instances, wx.reshape(labels.shape), wy.reshape(labels.shape),
                              min_px, min_vegetation, preds)
            jrow, dlat = fld.nearest_row(obj["cy"])
            obj["jrow"], obj["dlat"] = jrow, dlat
            obj["rel"] = obj["cx"] - np.array([fld.row_phase.get(int(j), 0.0) for j in jrow])
            obj["seq"] = np.full(len(obj["cls"]), len(seq_rows), np.int64)
            objects.append(obj)
            xs = [sim.true_pose(sim.stamp(i)).x for i in seq]
            seq_rows.append({"field": field_no, "d": d, "sigma": fcfg.position_noise * d,
                             "gap_last": xs[-1] - xs[-2], "gap_total": xs[-1] - xs[0]})
            bar.update(1)
        field_counts.append(_counts(field_metric.result()))
        prev_history, prev_offsets = history, offsets
    bar.close()
    n_fields = len(field_counts)
    if n_fields > 1:
        assert prev_history is not None
        for k, feats, labels, intra, res0 in deferred:
            pred = runner.segment(feats, prev_history, prev_offsets).argmax(0).astype(np.uint8)
            metrics["other_field"].update(pred, labels, res0, intra_row_mask=intra)
            o = objects[k]
            # the same objects as before, now matched against this prediction
            redo = _gt_objects(labels, intra, np.zeros_like(labels, np.int32), np.zeros(labels.shape),
                               np.zeros(labels.shape), metrics["history"].min_area_m2 / res0 ** 2,
                               min_vegetation, {"other_field": pred})
            assert np.array_equal(redo["cls"], o["cls"])
            o["other_field"] = redo["other_field"]
    results = {v: m.result() for v, m in metrics.items() if v != "other_field" or n_fields > 1}
    obj_all = {k: np.concatenate([o[k] for o in objects]) for k in objects[0]}
    seq_all = {k: np.array([r[k] for r in seq_rows]) for k in seq_rows[0]}
    for v, r in results.items():  # the per-object table is exactly what the metric counted
        got = [[int(((obj_all["cls"] == c) & (obj_all[v] == p)).sum()) for p in (SOIL, CROP, WEED)]
               for c in (CROP, WEED)]
        assert got == [list(row) for row in r.object_confusion], (v, got, r.object_confusion)
    return Collected(results, np.array(field_counts, np.int64), obj_all, seq_all, n_fields,
                     (int(size[0]), int(size[1])), float(res))


# ------------------------------------------------------------------------------------- analyses
def subset_spread(field_counts: np.ndarray, k: int) -> dict[str, Any]:
    """Avg F1 (and intra-row recall) pooled over consecutive, disjoint subsets of ``k`` fields."""
    n_sub = len(field_counts) // k
    vals, intra = [], []
    for i in range(n_sub):
        c = field_counts[i * k:(i + 1) * k].sum(0)
        vals.append(0.5 * (_f1(*c[0:3]) + _f1(*c[3:6])))
        intra.append(c[6] / max(c[6] + c[8], 1))
    a = np.array(vals)
    out: dict[str, Any] = {"fields_per_subset": k, "sequences_per_subset": None, "n_subsets": n_sub,
                           "fields_left_out": len(field_counts) - n_sub * k,
                           "avg_f1": [_json_num(v) for v in vals], "intra_recall": [_json_num(v) for v in intra]}
    if n_sub:
        out.update(mean=float(a.mean()), sd=float(a.std(ddof=1)) if n_sub > 1 else None,
                   p5=float(np.percentile(a, 5)), p95=float(np.percentile(a, 95)),
                   min=float(a.min()), max=float(a.max()), first=float(a[0]),
                   intra_mean=float(np.mean(intra)))
    return out


def _breakdown(o: dict[str, np.ndarray], variants: list[str]) -> list[dict[str, Any]]:
    """Per object category: n, % correct per variant, errors and share of all errors (true history)."""
    crop, weed = o["cls"] == CROP, o["cls"] == WEED
    intra = weed & o["intra"]
    ok = {v: o[v] == o["cls"] for v in variants}
    total_err = int((~ok["history"]).sum())
    isolated = ~o["border"] & ~o["touch_other"] & (o["n_plants"] == 1)
    rows = []
    cats = [("crops", crop, 0), ("crops touching the image border", crop & o["border"], 1),
            ("crops touching a weed", crop & o["touch_other"], 1),
            ("crops isolated, interior, one plant", crop & isolated, 1),
            ("intra-row weeds", intra, 0), ("intra-row weeds touching the image border", intra & o["border"], 1),
            ("intra-row weeds touching a crop", intra & o["touch_other"], 1),
            ("intra-row weeds isolated, interior, one plant", intra & isolated, 1),
            ("off-row weeds", weed & ~intra, 0)]
    for name, m, level in cats:
        n = int(m.sum())
        err = int((m & ~ok["history"]).sum())
        rows.append({"category": name, "level": level, "n": n,
                     "correct": {v: _json_num(ok[v][m].mean() if n else math.nan) for v in variants},
                     "errors": err, "missed": int((m & (o["history"] == SOIL)).sum()),
                     "share_of_errors": _json_num(err / total_err if total_err else math.nan)})
    return rows


def _score(o: dict[str, np.ndarray], pc: np.ndarray) -> dict[str, float]:
    """Object-only scores of "predicted crop" flags (every object is crop or weed; no soil)."""
    crop, weed = o["cls"] == CROP, o["cls"] == WEED
    intra = weed & o["intra"]
    tp_c, fn_c, fp_c = (crop & pc).sum(), (crop & ~pc).sum(), (weed & pc).sum()
    tp_w = (weed & ~pc).sum()
    c, w = _f1(tp_c, fp_c, fn_c), _f1(tp_w, fn_c, fp_c)

    def rate(m: np.ndarray, hit: np.ndarray) -> float:
        return float((m & hit).sum() / m.sum()) if m.any() else math.nan
    return {"avg_f1": 0.5 * (c + w), "crop_f1": c, "weed_f1": w, "crop_r": rate(crop, pc),
            "weed_r": rate(weed, ~pc), "intra_r": rate(intra, ~pc), "offrow_r": rate(weed & ~intra, ~pc)}


class Lattice:
    """Idealised lattice classifiers on the GT objects (module docstring, item 4)."""

    def __init__(self, o: dict[str, np.ndarray], s: dict[str, np.ndarray]) -> None:
        self.o, self.s = o, s
        seq = o["seq"]
        self.d, self.sig = s["d"][seq], s["sigma"][seq]
        g1 = s["gap_last"] - s["gap_last"].mean()          # phase error carried over one gap
        g4 = s["gap_total"] - s["gap_total"].mean()        # ... over all four gaps
        self.err1, self.err4 = g1, g4
        self.prior_sd = float(g1.std())

    def _classify(self, shift: np.ndarray, one_per_slot: bool) -> tuple[np.ndarray, np.ndarray]:
        """Per object: distance r (in sigma) to the nearest slot of the shifted lattice, and whether
        it is the closest object of that slot."""
        o = self.o
        u = (o["rel"] - shift) / self.d
        k = np.round(u)
        r = np.hypot((u - k) * self.d, o["dlat"]) / self.sig
        if not one_per_slot:
            return r, np.ones(len(r), bool)
        _, slot = np.unique(np.stack([o["seq"], o["jrow"], k.astype(np.int64)], 1), axis=0, return_inverse=True)
        slot = slot.ravel()
        order = np.lexsort((r, slot))   # stable: ties go to the first object, as in a forward scan
        first = np.ones(len(order), bool)
        first[1:] = slot[order][1:] != slot[order][:-1]
        winner = np.zeros(len(r), bool)
        winner[order[first]] = True
        return r, winner

    def tuned(self, shift: np.ndarray, one_per_slot: bool = True) -> dict[str, Any]:
        r, winner = self._classify(shift, one_per_slot)
        best: dict[str, Any] | None = None
        for t in T_GRID:
            sc = _score(self.o, winner & (r < t))
            if best is None or sc["avg_f1"] > best["avg_f1"]:
                best = {**sc, "t": float(t)}
        assert best is not None
        return best

    def fitted_shift(self, prior: bool) -> np.ndarray:
        """B (and B+C1): per sequence and row, the phase shift that puts most in-row objects (within
        3 sigma of the row line) on a slot; with ``prior``, a Gaussian prior around C1's shift."""
        o = self.o
        shift = np.zeros(len(o["seq"]))
        _, group = np.unique(np.stack([o["seq"], o["jrow"]], 1), axis=0, return_inverse=True)
        group = group.ravel()
        for g in np.unique(group):
            idx = np.flatnonzero(group == g)
            sq = int(o["seq"][idx[0]])
            d, sig = float(self.s["d"][sq]), float(self.s["sigma"][sq])
            p = float(self.err1[sq]) if prior else 0.0
            sel = idx[np.abs(o["dlat"][idx]) < 3 * sig]
            if len(sel) == 0:
                shift[idx] = p
                continue
            grid = np.arange(-d / 2, d / 2, FIT_STEP)
            u = (o["rel"][sel][None, :] - grid[:, None]) / d
            dx = (u - np.round(u)) * d
            score = np.exp(-0.5 * (dx / sig) ** 2).sum(1)
            if prior:
                e = (grid - p) / d
                score = score - 0.5 * (((e - np.round(e)) * d) / self.prior_sd) ** 2
            shift[idx] = grid[int(np.argmax(score))]
        return shift

    def table(self, variants: list[str]) -> list[dict[str, Any]]:
        seq = self.o["seq"]
        zero = np.zeros(len(seq))
        rows = [("A: true lattice phase", self.tuned(zero)),
                ("A0: true lattice, no one-crop-per-slot rule", self.tuned(zero, one_per_slot=False)),
                ("C1: phase carried from the previous keyframe (nominal gap)", self.tuned(self.err1[seq])),
                ("C4: phase carried from the oldest keyframe (nominal gaps)", self.tuned(self.err4[seq])),
                ("B: phase fitted to the current frame only", self.tuned(self.fitted_shift(False))),
                ("B+C1: current-frame fit with a prior from C1", self.tuned(self.fitted_shift(True)))]
        rows += [(f"model, {VARIANTS[v]}", _score(self.o, self.o[v] == CROP)) for v in variants]
        return [{"classifier": name, **{k: _json_num(x) if k != "t" else x for k, x in sc.items()}}
                for name, sc in rows]


# --------------------------------------------------------------------------------------- output
def _metric_rows(results: dict[str, MetricResult]) -> list[str]:
    head = ["| variant | avg F1 | crop R | weed R | intra R | crop P | weed P | intra P |",
            "|---|---|---|---|---|---|---|---|"]
    for v, r in results.items():
        iw = r.intra_weed
        head.append(f"| {VARIANTS[v]} | {_pct(r.avg_f1)} | {_pct(r.crop.recall)} | {_pct(r.weed.recall)} | "
                    f"{_pct(iw.recall if iw else None)} | {_pct(r.crop.precision)} | {_pct(r.weed.precision)} | "
                    f"{_pct(iw.precision if iw else None)} |")
    return head


def _subset_line(sp: dict[str, Any], data: str) -> str:
    if not sp["n_subsets"]:
        return f"fewer than {sp['fields_per_subset']} fields: no subset spread"
    if sp["n_subsets"] == 1:
        return (f"one complete subset of {sp['fields_per_subset']} fields ({sp['sequences_per_subset']} "
                f"sequences, = {data}): avg F1 {_pct(sp['first'])}; no spread")
    return (f"avg F1 over {sp['n_subsets']} consecutive subsets of {sp['fields_per_subset']} fields "
            f"({sp['sequences_per_subset']} sequences): mean {_pct(sp['mean'])}, sd {100 * sp['sd']:.1f}, "
            f"5-95 % {_pct(sp['p5'])}-{_pct(sp['p95'])}, range {_pct(sp['min'])}-{_pct(sp['max'])}; "
            f"first subset (= {data}) {_pct(sp['first'])}")


def _breakdown_rows(rows: list[dict[str, Any]], variants: list[str]) -> list[str]:
    cols = " | ".join(f"correct % {SHORT[v]}" for v in variants)
    out = [f"| category | n | {cols} | errors | share of errors % |",
           "|---|---|" + "---|" * len(variants) + "---|---|"]
    for r in rows:
        name = r["category"] if r["level"] else f"**{r['category']}**"
        cells = " | ".join(_pct(r["correct"][v]) for v in variants)
        out.append(f"| {name} | {r['n']} | {cells} | {r['errors']} | {_pct(r['share_of_errors'])} |")
    return out


def _lattice_rows(rows: list[dict[str, Any]]) -> list[str]:
    out = ["| classifier (object-only F1) | t (sigma) | avg F1 | crop R | weed R | intra R | off-row R |",
           "|---|---|---|---|---|---|---|"]
    for r in rows:
        t = f"{r['t']:.2f}" if "t" in r else "-"
        out.append(f"| {r['classifier']} | {t} | {_pct(r['avg_f1'])} | {_pct(r['crop_r'])} | {_pct(r['weed_r'])} | "
                   f"{_pct(r['intra_r'])} | {_pct(r['offrow_r'])} |")
    return out


def _plain(md_rows: list[str]) -> str:
    """A markdown table as aligned plain text (header, rule, rows)."""
    cells = [[c.strip().replace("**", "") for c in line.strip("|").split("|")] for line in md_rows]
    body = [cells[0]] + cells[2:]
    widths = [max(len(r[i]) for r in body) for i in range(len(cells[0]))]
    lines = ["  ".join(c.rjust(wd) if i else c.ljust(wd) for i, (c, wd) in enumerate(zip(r, widths, strict=True)))
             for r in body]
    return "\n".join([lines[0], "-" * len(lines[0]), *lines[1:]])


# ----------------------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", default="models/cropweed_arrangement_seq.pt", help="model artifact (.pt)")
    p.add_argument("--sequences", type=int, default=2000, help="N of sim:arrangement:N:SEED (default 2000)")
    p.add_argument("--seed", type=int, default=777, help="SEED of sim:arrangement:N:SEED (default 777)")
    p.add_argument("--test-set", default="arrangement", choices=TEST_SETS,
                   help="NAME of sim:NAME:N:SEED (default arrangement; arrangement-tight: crop position "
                        "noise 2-2.6 %% of the spacing instead of 10 %%; a realistic preset for the "
                        "generalisation models)")
    p.add_argument("--fields-per-subset", type=int, default=20,
                   help="K: fields per subset for the spread of avg F1 (default 20 = 100 sequences)")
    p.add_argument("--out", default="runs/diag_arrangement", help="output folder (default runs/diag_arrangement)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--check-cli", action="store_true",
                   help="also run cropweed evaluate's evaluate() and fail unless its metrics equal ours")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--nominal-offsets", action="store_true",
                   help="a strip model gets its nominal keyframe spacing, not the odometry's (no effect on "
                        "a conv3d model)")
    a = p.parse_args(argv)
    if a.sequences < 1 or a.fields_per_subset < 1:
        p.error("--sequences and --fields-per-subset must be >= 1")
    torch.set_num_threads(a.threads)
    cv2.setNumThreads(1)
    data = f"sim:{a.test_set}:{a.sequences}:{a.seed}"
    t0 = time.perf_counter()
    runner = ModelRunner.from_artifact(a.model, "cpu")
    col = run_model(runner, data, progress=not a.no_progress, odometry=not a.nominal_offsets)
    t_model = time.perf_counter() - t0
    variants = list(col.metrics)
    k = a.fields_per_subset
    spread = subset_spread(col.field_counts, k)
    spread["sequences_per_subset"] = k * SEQUENCES_PER_DRIVE
    first = f"sim:{a.test_set}:{k * SEQUENCES_PER_DRIVE}:{a.seed}"
    breakdown = _breakdown(col.objects, variants)
    lattice = Lattice(col.objects, col.seqs).table(variants)
    runtime = time.perf_counter() - t0

    cli_check = None
    if a.check_cli:
        ev = evaluate(runner, data, progress=False)
        ours = col.metrics["history"].to_dict()
        cli_check = ev.result.to_dict() == ours
        if not cli_check:
            print(json.dumps({"cropweed evaluate": ev.result.to_dict(), "this script": ours}, indent=1))
            raise SystemExit("the true-history metrics differ from cropweed evaluate's")

    h = col.metrics["history"]
    n_obj = len(col.objects["cls"])
    head = (f"SYNTHETIC data: {data}, model {a.model}: {a.sequences} sequences ({col.n_fields} fields) at "
            f"{col.input_size[0]}x{col.input_size[1]} ({1000 * col.m_per_px:.2f} mm/px), {n_obj} GT objects "
            f"({int((col.objects['cls'] == CROP).sum())} crops, {int((col.objects['cls'] == WEED).sum())} weeds, "
            f"{int(col.objects['intra'].sum())} of them intra-row); {h.n_ignored} objects < "
            f"{h.min_area_m2 * 1e4:.1f} cm^2 ignored")
    notes = [f"missed objects (predicted soil): {_metric_summary(r)['missed_objects']}, predicted components on "
             f"soil: {_metric_summary(r)['unmatched_predictions']} ({VARIANTS[v]})" for v, r in col.metrics.items()]
    if cli_check:
        notes.append(f"--check-cli: the true-history metrics equal cropweed evaluate's on {data}")
    bd_md = _breakdown_rows(breakdown, variants)
    lat_md = _lattice_rows(lattice)
    met_md = _metric_rows(col.metrics)
    timing = f"runtime {runtime:.0f} s ({t_model:.0f} s model pass, {a.threads} torch thread(s))"

    print(head)
    print("\n1-2. object-wise metric, as cropweed evaluate (%)")
    print(format_table({VARIANTS[v]: r for v, r in col.metrics.items()}))
    print(_subset_line(spread, first))
    print("\n3. errors by GT object category (sub-rows overlap; correct % with the true history (hist), no history,"
          " another field's history; errors and their share: true history)")
    print(_plain(bd_md))
    print("\n4. lattice classifiers from the simulator's ground truth vs the model (object-only scores, %)")
    print(_plain(lat_md))
    print("\n" + "\n".join(notes))
    print(timing)

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "python scripts/diagnose_arrangement.py " + " ".join(sys.argv[1:] if argv is None else argv)
    doc = {"synthetic": True, "data": data, "model": a.model, "command": command.strip(), "code": _git_state(),
           "n_sequences": a.sequences, "n_fields": col.n_fields, "n_objects": n_obj,
           "input_size": list(col.input_size), "m_per_px": col.m_per_px,
           "metrics": {v: _metric_summary(r) for v, r in col.metrics.items()},
           "subsets": spread, "per_field_avg_f1": [_json_num(0.5 * (_f1(*c[0:3]) + _f1(*c[3:6])))
                                                    for c in col.field_counts],
           "breakdown": breakdown, "lattice": lattice,
           "lattice_nominal": {"gap_last_mean_m": float(col.seqs["gap_last"].mean()),
                               "gap_last_sd_m": float(col.seqs["gap_last"].std()),
                               "t_grid_sigma": T_GRID.tolist(), "fit_step_m": FIT_STEP},
           "cli_check": cli_check, "runtime_s": runtime, "torch_threads": a.threads}
    (out / "diagnosis.json").write_text(json.dumps(doc, indent=1) + "\n")
    what = ("simulated arrangement drives (binary blobs)" if a.test_set in ARRANGEMENT_TEST_SETS
            else f"simulated drives of the realistic {a.test_set} preset")
    md = [f"# Sequential model diagnosis: {data} (SYNTHETIC)", "",
          f"SYNTHETIC data: {what}, not real fields.", "",
          f"Produced by `{command.strip()}` (code {doc['code']}); {timing}.", "", head + ".", "",
          "## 1-2. Object-wise metric, as `cropweed evaluate` (%)", "",
          "No history: the current frame's code stands in for every past code (start of a drive). "
          "Another field's history: field k segmented with the past codes of field k - 1's last sequence "
          "(field 0: the last field's).", "", *met_md, "", _subset_line(spread, first) + ".", "",
          "## 3. Errors by GT object category", "",
          "Objects as the metric counts them. Sub-rows overlap. Correct %: with the true history (hist), no "
          "history, another field's history. Errors and share of errors: of all GT objects misclassified with "
          "the true history.", "", *bd_md, "",
          "## 4. Lattice classifiers from the simulator's ground truth", "",
          "Perfect segmentation; d, the row lines and object centroids known; crop iff within t sigma "
          "(sigma = 0.1 d) of a slot of the assumed lattice, one crop per slot, t tuned for avg F1. "
          "Object-only scores: every GT object is crop or weed (the model rows likewise).", "", *lat_md, "",
          *[f"* {n}" for n in notes], ""]
    (out / "diagnosis.md").write_text("\n".join(md))
    print(f"wrote {out / 'diagnosis.json'} and {out / 'diagnosis.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
