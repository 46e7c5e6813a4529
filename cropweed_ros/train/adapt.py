"""Self-supervised adaptation of a model to a new field, from unlabelled drives: the pseudo-labels
and the fine-tune behind ``cropweed adapt`` (:mod:`cropweed_ros.commands.adapt`, which also scores
the model before and after and writes the report).

The idea of Lottes et al. (IROS 2017, semi-supervised online crop/weed classification): the field
labels itself, weakly. Per drive (a bag or an unpacked BoniRob chunk, frames with odometry):

1. **Vegetation** from NDVI (:mod:`~cropweed_ros.eval.weaktruth`); soil is what lies farther than a
   margin from any plant: pseudo-label *soil*.
2. **Rows** from the vegetation of all frames placed with odometry; a plant farther than
   ``weed_min_distance_m`` from every row line is pseudo-labelled *weed*. On a row line (within
   ``row_band_m``), the **crop lattice** decides: the seeding distance from the periodogram of the
   row's plants along the row, the local phase from its neighbours; a plant on a lattice node is
   *crop*, one between nodes is left out (an intra-row *weed* with ``intra_row_weeds``; with
   ``intra_row`` off every row plant is crop). Plants in between, unsure ones, plant edges, and
   plants of frames without a pose are not labelled (ignored by the loss): only confident pixels
   teach.
3. **Fine-tune** the model on sequences of the drive's keyframes (the node's history rule) with these
   pseudo-labels, with the training loop's optimiser, schedule and step (Adam, a short cosine
   schedule, gradient clipping; :mod:`.loop`), weighted cross-entropy, and its augmentation
   restricted to horizontal flips and a brightness jitter. BatchNorm runs in training mode, so its statistics move to the new field.
   When the model was trained on the simulator, every step also replays ``replay_sequences``
   labelled simulated sequences of its own training recipe: a sample of a sown field has few weeds
   (the shipped six frames have none), and pseudo-labels alone would teach "every plant is crop".
4. **Report** (the command): the weak-truth metrics of the model before and after on the same
   drives, printed and written to ``--report`` (JSON and a picture), and the adaptation's
   provenance in the artifact (``training.adaptation``).

Weak truth is what it is: an intra-row weed is pseudo-labelled crop, a crop that grew off the line
weed. The figures say "weak truth"; ground-truth comparisons need labelled data
(``cropweed evaluate --data FOLDER`` or ``sim:PRESET``).
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from ..errors import ConfigError, DatasetError
from ..eval.weaktruth import WeakTruthConfig, drive_rows, lateral_offset, lattice_classes, plant_map
from ..imageops import resize_area
from ..types import CameraMount, ClassId, Frame, Pose2D
from .config import AugmentConfig, OptimConfig

__all__ = ["AdaptConfig", "PseudoLabelled", "pseudo_label_drive", "fine_tune", "IGNORE"]

#: label value the loss ignores
IGNORE = 255


@dataclass(frozen=True)
class AdaptConfig:
    """How ``cropweed adapt`` labels and fine-tunes."""

    steps: int = 300
    lr: float = 2e-4
    batch_size: int = 2
    warmup_steps: int = 20
    class_weights: tuple[float, float, float] = (1.0, 10.0, 10.0)
    grad_clip: float | None = 5.0
    weed_min_distance_m: float = 0.08   # off-row plants at least this far from every row line -> weed
    #: on a row, only plants on the crop lattice (seeding distance, local phase) are crop
    #: pseudo-labels, the others are left out; False: every row plant is a crop pseudo-label.
    #: Measured on simulated drives (the weak-truth probe at git tag research-variants): crop pseudo-labels 80-83 %
    #: right with the lattice, 73-76 % without
    intra_row: bool = True
    #: also label off-lattice row plants weed (intra-row weeds); off by default: on simulated drives
    #: 7-11 of ~50 such labels were crops
    intra_row_weeds: bool = False
    hflip: bool = True
    brightness: float = 15.0            # +- this many grey values per sequence
    #: simulated sequences of the model's own training recipe per step (0: none), so that what it
    #: learned there (crop vs weed by look and arrangement) is kept while soil and light adapt
    replay_sequences: int = 1
    replay_weight: float = 1.0
    seed: int = 0
    threads: int = 1
    max_frames: int | None = None       # per drive
    #: the last this many frames of each drive are not adapted on; the report scores them apart
    holdout_frames: int = 0
    weak: WeakTruthConfig = field(default_factory=WeakTruthConfig)

    def __post_init__(self) -> None:
        if self.holdout_frames < 0:
            raise ConfigError(f"adapt: holdout_frames must be >= 0, got {self.holdout_frames}")
        if self.steps < 1 or self.batch_size < 1 or self.warmup_steps < 0:
            raise ConfigError("adapt: steps and batch_size must be >= 1, warmup_steps >= 0")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ConfigError(f"adapt: lr must be > 0, got {self.lr}")
        if self.grad_clip is not None and not self.grad_clip > 0:
            raise ConfigError(f"adapt: grad_clip must be > 0 or None, got {self.grad_clip}")
        if self.weed_min_distance_m <= self.weak.row_band_m:
            raise ConfigError(f"adapt: weed_min_distance_m ({self.weed_min_distance_m}) must exceed the row "
                              f"band ({self.weak.row_band_m})")

    @property
    def optim(self) -> OptimConfig:
        """The fine-tune's optimiser, schedule and loss, as the training loop takes them."""
        return OptimConfig(lr=self.lr, warmup_steps=self.warmup_steps, class_weights=self.class_weights,
                           grad_clip=self.grad_clip)

    @property
    def augment(self) -> AugmentConfig:
        """Horizontal flips and a brightness jitter (no vertical flip, no contrast jitter)."""
        return AugmentConfig(hflip=self.hflip, vflip=False, brightness=self.brightness, contrast=0.0)


@dataclass
class PseudoLabelled:
    """One drive at the model's input size: images (N, h, w, C) uint8, pseudo-labels (N, h, w) uint8
    (soil, crop, weed or IGNORE), poses, and what was labelled."""

    name: str
    images: np.ndarray
    labels: np.ndarray
    poses: list[Pose2D | None]
    camera: Any
    mount: CameraMount
    rows_lateral_m: tuple[float, ...]
    counts: dict[str, int]

    def sequences(self, seq_len: int) -> list[tuple[int, ...]]:
        """Training sequences of ``seq_len`` keyframes (the node's history rule), each ending on a
        frame with a pose; single frames for ``seq_len`` 1."""
        from ..data.sequences import build_sequences
        if seq_len == 1:
            return [(i,) for i in range(len(self.poses))]
        targets = [i for i, p in enumerate(self.poses) if p is not None]
        if not targets:
            return []
        return build_sequences(self.poses, seq_len, camera=self.camera, mount=self.mount, targets=targets,
                               pad=True)


def pseudo_label_drive(name: str, frames: Iterable[Frame], mount: CameraMount, size: tuple[int, int],
                       cfg: AdaptConfig) -> PseudoLabelled:
    """Pseudo-labels of one drive's frames at ``size`` (w, h) (module docstring, steps 1-2); the
    frames are read once, in order, and only kept at ``size``."""
    w, h = size
    wk = cfg.weak
    per_frame: list[tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[float, float, float]]]] = []
    placed_pts: list[tuple[float, float]] = []
    weights: list[float] = []
    poses: list[Pose2D | None] = []
    camera = None
    for f in frames:
        poses.append(f.pose)
        camera = camera or f.camera
        if f.image.ndim != 3 or f.image.shape[2] < 4:
            raise DatasetError(f"{name}: adapt needs R, G, B, NIR frames; got shape {f.image.shape}")
        pm = plant_map(f, mount, wk)
        plants: list[tuple[float, float, float]] = []
        if f.pose is not None:
            plants = [(float(x), float(y), float(a)) for x, y, a in zip(pm.x, pm.y, pm.area_m2, strict=True)]
            placed_pts.extend((x, y) for x, y, _ in plants)
            weights.extend(a for _, _, a in plants)
        img = resize_area(f.image, w, h)
        comp_s = cv2.resize(pm.components.astype(np.float32), (w, h), interpolation=cv2.INTER_NEAREST)
        soil_s = cv2.resize(pm.soil.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)
        per_frame.append((img, comp_s.astype(np.int32), soil_s, plants))
    placed = [p for p in poses if p is not None]
    rows, heading, path_lat = drive_rows(np.array(placed_pts).reshape(-1, 2), np.array(weights), placed, wk)
    lattice = _row_lattice(per_frame, rows, heading, cfg) if cfg.intra_row and len(rows) else {}
    if camera is None:
        raise DatasetError(f"{name}: no frames")
    counts = {"frames": len(poses), "placed_frames": len(placed), "crop_plants": 0, "weed_plants": 0,
              "ignored_plants": 0, "intra_row_weed_plants": 0, "soil_px": 0, "crop_px": 0, "weed_px": 0,
              "ignored_px": 0}
    images = np.stack([p[0] for p in per_frame])
    labels = np.full((len(poses), h, w), IGNORE, np.uint8)
    for k, (_img, comp_s, soil_s, plants) in enumerate(per_frame):
        lab = labels[k]
        lab[soil_s] = ClassId.SOIL
        if plants and len(rows):
            lat = lateral_offset(np.array([(x, y) for x, y, _ in plants]), heading)
            dist = np.min(np.abs(lat[:, None] - rows[None, :]), axis=1)
            cls = np.full(len(plants) + 1, IGNORE, np.uint8)
            cls[1:][dist <= wk.row_band_m] = ClassId.CROP
            cls[1:][dist >= cfg.weed_min_distance_m] = ClassId.WEED
            for j in np.flatnonzero(dist <= wk.row_band_m).tolist():
                if lattice.get((k, int(j)), 255) != 255:   # the crop lattice along the row decides
                    c = lattice[(k, int(j))]
                    if c == ClassId.WEED and not cfg.intra_row_weeds:
                        c = ClassId.SOIL
                    cls[j + 1] = IGNORE if c == ClassId.SOIL else c
                    counts["intra_row_weed_plants"] += int(c == ClassId.WEED)
            on = comp_s > 0
            lab[on] = cls[np.asarray(comp_s[on], dtype=np.intp)]
            counts["crop_plants"] += int((cls[1:] == ClassId.CROP).sum())
            counts["weed_plants"] += int((cls[1:] == ClassId.WEED).sum())
            counts["ignored_plants"] += int((cls[1:] == IGNORE).sum())
    for key, value in (("soil_px", ClassId.SOIL), ("crop_px", ClassId.CROP), ("weed_px", ClassId.WEED),
                       ("ignored_px", IGNORE)):
        counts[key] = int((labels == value).sum())
    return PseudoLabelled(name, images, labels, poses, camera, mount,
                          tuple(float(r - path_lat) for r in rows), counts)


def _row_lattice(per_frame: Sequence[tuple[Any, Any, Any, list[tuple[float, float, float]]]], rows: np.ndarray,
                 heading: float, cfg: AdaptConfig) -> dict[tuple[int, int], int]:
    """(frame, plant index) -> CROP / WEED / SOIL ("not sure") for the plants on a row line, from
    the crop lattice along that row (:func:`~cropweed_ros.eval.weaktruth.lattice_classes`). The
    same plant seen in several overlapping frames is merged first (within 2 cm)."""
    wk = cfg.weak
    c, s_ = math.cos(heading), math.sin(heading)
    entries: dict[int, list[tuple[float, float, float, int, int]]] = {}
    for k, (_i, _c, _s, plants) in enumerate(per_frame):
        for j, (x, y, area) in enumerate(plants):
            lat = -s_ * x + c * y
            r = int(np.argmin(np.abs(rows - lat)))
            if abs(rows[r] - lat) <= wk.row_band_m:
                entries.setdefault(r, []).append((c * x + s_ * y, lat, area, k, j))
    out: dict[tuple[int, int], int] = {}
    for items in entries.values():
        items.sort()
        groups: list[list[tuple[float, float, float, int, int]]] = []
        for it in items:
            if groups and it[0] - groups[-1][-1][0] <= 0.02 and abs(it[1] - groups[-1][-1][1]) <= 0.02:
                groups[-1].append(it)
            else:
                groups.append([it])
        along = np.array([np.mean([g[0] for g in grp]) for grp in groups])
        areas = np.array([max(g[2] for g in grp) for grp in groups])
        cls, _ = lattice_classes(along, areas, wk)
        for grp, cl in zip(groups, cls, strict=True):
            for g in grp:
                out[(g[3], g[4])] = int(cl)
    return out


def fine_tune(net: Any, data: Sequence[PseudoLabelled], seq_len: int, training: dict[str, Any], cfg: AdaptConfig,
              *, progress: bool = True, log: Any = print) -> list[float]:
    """Fine-tune ``net`` in place on sequences of ``seq_len`` keyframes of the pseudo-labelled drives
    (module docstring, step 3), replaying simulated sequences of the recipe that ``training`` (the
    model's metadata record) names; leaves ``net`` in eval mode and returns the finite step losses."""
    import torch
    from tqdm import tqdm

    from .data import SeqSample, augment, to_batch
    from .loop import make_loss, make_optimizer, train_step

    seqs = [(di, seq) for di, d in enumerate(data) for seq in d.sequences(seq_len)]
    if not seqs:
        raise DatasetError("adapt: no training sequences (frames need odometry poses)")
    if not any(d.counts["crop_px"] + d.counts["weed_px"] for d in data):
        log("adapt: warning: no plant was pseudo-labelled (no rows found?); adapting to soil only")

    loss_fn = make_loss(cfg.optim, ignore_index=IGNORE)
    sim_loss = make_loss(cfg.optim)
    params = list(net.parameters())
    opt, sched = make_optimizer(cfg.optim, params, cfg.steps)
    replay = _replay_stream(training, cfg, log)
    rng = np.random.default_rng(cfg.seed)
    torch.manual_seed(cfg.seed)
    net.train()
    losses: list[float] = []
    bar = tqdm(total=cfg.steps, desc="adapt", unit="step", disable=not progress, dynamic_ncols=True)
    for _step in range(cfg.steps):
        picked = [seqs[int(j)] for j in rng.integers(0, len(seqs), cfg.batch_size)]
        x, y = to_batch([augment(SeqSample(data[di].images[list(seq)], data[di].labels[seq[-1]]), cfg.augment, rng)
                         for di, seq in picked])
        loss = loss_fn(net(x), y)
        if replay is not None:
            rb = next(replay)
            loss = loss + cfg.replay_weight * sim_loss(net(rb.images), rb.labels)
        lv = train_step(loss, params, opt, sched, cfg.grad_clip)
        if math.isfinite(lv):  # a step without a finite loss is skipped, not fatal
            losses.append(lv)
        bar.update(1)
        bar.set_postfix(loss=f"{losses[-1]:.4f}" if losses else "n/a")
    bar.close()
    net.eval()
    return losses


def _replay_stream(training: dict[str, Any], cfg: AdaptConfig, log: Any) -> Any:
    """An endless iterator of simulated :class:`~.data.Batch` es of the model's training recipe, or None."""
    if cfg.replay_sequences <= 0:
        return None
    from ..config import from_dict
    from ..model.retired import drop_retired_train
    from .config import TrainConfig
    raw = training.get("config")
    if not isinstance(raw, dict) or not isinstance(raw.get("data"), dict) or raw["data"].get("source") != "sim":
        log("adapt: the model was not trained on the simulator; no replay of its training data")
        return None
    raw = {**raw, "batch_size": cfg.replay_sequences, "steps_per_epoch": 50, "progress": False,
           "data": {**raw["data"], "val_sequences": 0, "prefetch": 0, "seed": raw["data"].get("seed", 0) + 7919}}
    tcfg = from_dict(TrainConfig, drop_retired_train(raw, "model training config"), "model training config")
    from .data import TrainStream
    stream = TrainStream(tcfg)

    def endless() -> Any:
        epoch = 0
        while True:
            yield from stream.epoch(epoch)
            epoch += 1
    return endless()
