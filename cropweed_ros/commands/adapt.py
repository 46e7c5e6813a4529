"""``cropweed adapt``: self-supervised adaptation of a model to a new field, from unlabelled drives.

    cropweed adapt field_bag/ --model models/cropweed_bonn2016_seq.pt --out adapted.pt

Per drive (a bag or an unpacked BoniRob chunk, frames with odometry) the frames are pseudo-labelled
from NDVI and the row arrangement, the model is fine-tuned on them (:mod:`cropweed_ros.train.adapt`
says how), and the model before and after is scored against weak truth on the same drives: printed,
written to ``--report`` (JSON and pictures), and the adaptation's provenance kept in the artifact
(``training.adaptation``).
"""
from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, DatasetError
from ..eval.weaktruth import WeakTruthConfig
from ..train.adapt import AdaptConfig, PseudoLabelled, fine_tune, pseudo_label_drive
from ..types import CameraMount, Frame

__all__ = ["adapt", "add_arguments", "run"]


def _drive_frames(path: str, max_frames: int | None) -> tuple[Iterator[Frame], CameraMount, int]:
    """The drive's frames as a stream (a long bag is never held in memory at full size), its mount,
    and how many frames the stream will give."""
    from .evaluate import parse_data_spec, weak_frames
    spec = parse_data_spec(path)
    if not spec.weak:
        raise DatasetError(f"{path}: adapt needs an unlabelled drive with odometry (a bag or a BoniRob "
                           "raw chunk)")
    frames, mount, _odometry, total = weak_frames(spec)
    if total is None:  # the bag could not say: count by reading (frames then come from memory)
        listed = list(itertools.islice(frames, max_frames))
        frames, total = iter(listed), len(listed)
    n = total if max_frames is None else min(total, max_frames)
    if n == 0:
        raise DatasetError(f"{path}: no frames")
    return itertools.islice(frames, n), mount, n


def adapt(model: str | Path, drives: Sequence[str], out: str | Path, cfg: AdaptConfig | None = None, *,
          report: str | Path | None = None, progress: bool = True, log: Any = print) -> dict[str, Any]:
    """Adapt ``model`` to the field of ``drives`` and write the artifact ``out``; returns the report."""
    import torch

    from ..model.artifact import export_model, read_metadata
    from ..model.inference import ModelRunner, model_input_size
    from ..model.network import SequentialFCN
    from ..train.loop import initial_weights
    from .evaluate import evaluate_weak

    cfg = cfg or AdaptConfig()
    t0 = time.perf_counter()
    out = Path(out)
    if out.exists():
        raise ConfigError(f"{out}: exists already, not overwriting")
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    meta = read_metadata(model)
    net = SequentialFCN(meta.network)
    net.load_state_dict(initial_weights(model, meta.network), strict=True)
    seq_len = meta.sequence_length
    data: list[PseudoLabelled] = []
    n_frames: dict[str, int] = {}
    for path in drives:
        frames, mount, n = _drive_frames(path, cfg.max_frames)
        n_frames[str(path)] = n
        if cfg.holdout_frames >= n:
            raise ConfigError(f"{path}: holdout_frames {cfg.holdout_frames} leaves none of its "
                              f"{n} frames to adapt on")
        head = next(frames)
        size = model_input_size(head.camera, mount.height, meta)
        use = itertools.islice(itertools.chain([head], frames), n - cfg.holdout_frames)
        d = pseudo_label_drive(str(path), use, mount, size, cfg)
        data.append(d)
        rows = ", ".join(f"{r:+.3f} m" for r in d.rows_lateral_m) or "none"
        c = d.counts
        log(f"{path}: {c['frames']} frames ({c['placed_frames']} with a pose), rows at {rows}; pseudo-labels: "
            f"{c['crop_plants']} crop / {c['weed_plants']} weed plants ({c['ignored_plants']} left out), "
            f"{len(d.sequences(seq_len))} sequences")
    losses = fine_tune(net, data, seq_len, meta.training, cfg, progress=progress, log=log)
    train_s = time.perf_counter() - t0
    from ..model.metadata import model_ref
    adaptation = {"from_model": Path(model).name, "from_model_ref": model_ref(model),
                  "drives": [Path(str(p)).name for p in drives], "steps": cfg.steps,
                  "lr": cfg.lr, "seconds": round(train_s, 1), "final_loss": float(np.mean(losses[-20:])) if losses
                  else None, "pseudo_labels": {d.name: d.counts for d in data},
                  "rows_lateral_m": {d.name: list(d.rows_lateral_m) for d in data},
                  "method": "NDVI vegetation + row arrangement pseudo-labels (weak truth), confident pixels only",
                  "config": _plain(dataclasses.asdict(cfg))}
    training = {**meta.training, "adaptation": adaptation}
    new_meta = dataclasses.replace(meta, training=training, created="")
    out.parent.mkdir(parents=True, exist_ok=True)
    export_model(net, new_meta, out)

    # before / after on the same drives, weak truth
    before, after = ModelRunner.from_artifact(model), ModelRunner.from_artifact(out)
    table: dict[str, Any] = {}
    pictured: dict[str, Any] = {}   # the after-result (held-out part when there is one) and its samples
    for path in drives:
        n = n_frames[str(path)]
        parts = [("all frames (adapted on)" if not cfg.holdout_frames else "all frames", 0, n)]
        if cfg.holdout_frames:
            parts.append((f"held-out last {cfg.holdout_frames} frames (not adapted on)", n - cfg.holdout_frames,
                          cfg.holdout_frames))
        table[str(path)] = {}
        for label_part, first, count in parts:
            rb, _ = evaluate_weak(before, path, first_frame=first, max_frames=count)
            ra, sa = evaluate_weak(after, path, first_frame=first, max_frames=count)
            key_part = "all" if first == 0 else "holdout"
            table[str(path)][key_part] = {"frames": f"{first}..{first + count - 1}", "before": rb.to_dict(),
                                          "after": ra.to_dict()}
            pictured[str(path)] = (ra, sa)
            log(f"{path}, {label_part}: WEAK TRUTH before -> after adapting")
            for key, label, pct in (("soil_fp_rate", "soil false positives", True),
                                    ("phantom_weeds_per_frame", "phantom weeds per frame", False),
                                    ("row_crop_share", "row plants labelled crop", True),
                                    ("vegetation_recall", "vegetation recall", True)):
                b, a = table[str(path)][key_part]["before"][key], table[str(path)][key_part]["after"][key]
                log(f"  {label:26s} {_fmt(b, pct):>8s} -> {_fmt(a, pct):>8s}")
    summary = {"model": str(out), "from_model": str(model), "truth": "weak truth", "adaptation": adaptation,
               "weak_truth": table, "wall_s": round(time.perf_counter() - t0, 1)}
    if report is not None:
        from ..eval.report import write_adapt_page, write_weak_report
        rep = Path(report)
        rep.mkdir(parents=True, exist_ok=True)
        (rep / "adapt.json").write_text(json.dumps(summary, indent=2) + "\n")
        for key, (res, samples) in pictured.items():
            write_weak_report(rep / _slug(Path(key).name or "drive"), f"{out.stem} (adapted)", res, samples,
                              html=False)
        page = write_adapt_page(rep, summary, pictured)
        log(f"wrote {rep / 'adapt.json'}, pictures and the before/after page {page}")
    log(f"wrote {out} ({cfg.steps} steps, {train_s:.0f} s)")
    return summary


def _plain(d: dict[str, Any]) -> dict[str, Any]:
    return json.loads(json.dumps(d, default=list))


def _fmt(v: float | None, pct: bool) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return f"{100 * v:.1f} %" if pct else f"{v:.2f}"


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name) or "drive"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("drives", nargs="+",
                   help="unlabelled drives of the new field: bags (ROS 2 directory, .mcap, .db3, ROS 1 .bag), "
                        "BoniRob raw chunks, or sample:bonirob")
    p.add_argument("--model", required=True, help="the model artifact to adapt (.pt)")
    p.add_argument("--out", required=True, help="write the adapted model artifact here (must not exist)")
    d = AdaptConfig()
    p.add_argument("--steps", type=int, default=d.steps, help="fine-tuning steps (default: %(default)s)")
    p.add_argument("--lr", type=float, default=d.lr, help="peak learning rate (default: %(default)s)")
    p.add_argument("--batch-size", type=int, default=d.batch_size, help="sequences per step (default: %(default)s)")
    p.add_argument("--max-frames", type=int, help="use at most this many frames of each drive (default: all)")
    p.add_argument("--ndvi-threshold", type=float, default=d.weak.ndvi_threshold,
                   help="NDVI above this is vegetation (default: %(default)s)")
    p.add_argument("--row-band", type=float, default=d.weak.row_band_m,
                   help="plants within this of a row line [m] are crop pseudo-labels (default: %(default)s)")
    p.add_argument("--weed-distance", type=float, default=d.weed_min_distance_m,
                   help="plants at least this far from every row line [m] are weed pseudo-labels "
                        "(default: %(default)s)")
    p.add_argument("--holdout-frames", type=int, default=0,
                   help="do not adapt on the last N frames of each drive; the report scores them apart "
                        "(default: %(default)s)")
    p.add_argument("--replay", type=int, default=d.replay_sequences,
                   help="simulated sequences of the model's training recipe replayed per step, 0 for none "
                        "(default: %(default)s)")
    p.add_argument("--report", help="write adapt.json, before/after pictures and report.html (one self-contained "
                                    "page) into this folder")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: %(default)s)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from ..model.artifact import blob_model_note, read_metadata
    note = blob_model_note(read_metadata(args.model)) if Path(args.model).is_file() else None
    if note:
        print(f"cropweed adapt: warning: {note}", file=sys.stderr)
    weak = WeakTruthConfig(ndvi_threshold=args.ndvi_threshold, row_band_m=args.row_band)
    cfg = AdaptConfig(steps=args.steps, lr=args.lr, batch_size=args.batch_size, max_frames=args.max_frames,
                      weed_min_distance_m=args.weed_distance, threads=args.threads, seed=args.seed, weak=weak,
                      holdout_frames=args.holdout_frames, replay_sequences=args.replay)
    adapt(args.model, args.drives, args.out, cfg, report=args.report, progress=not args.no_progress)
    return 0
