"""Training configuration: frozen dataclasses loaded from YAML (unknown keys are rejected).

Defaults follow the paper (Sec. IV-B) where it learns here: weighted cross-entropy (soil 1, crop
10, weed 10), He initialisation, mini-batches of B=2 sequences of S=5 images. They depart from it
where the paper's recipe measurably did not learn (docs/experiments.md): Adam 1e-3 with warm-up
and a cosine decay in steps instead of RMSprop 0.01 cut per epoch, and gradient clipping. Keys of
options since retired are read by :mod:`cropweed_ros.model.retired`.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from ..config import from_dict, read_yaml_mapping, to_dict
from ..errors import ConfigError
from ..model.netconfig import NetworkConfig
from ..model.retired import drop_retired_train

__all__ = [
    "cli_overrides",
    "FieldVariation",
    "DataConfig",
    "InputConfig",
    "OptimConfig",
    "AugmentConfig",
    "TrainConfig",
    "load_train_config",
    "config_with_overrides",
]

Range = tuple[float, float]


_SCALARS = ("real_soil", "real_plants", "same_sizes")


@dataclass(frozen=True)
class FieldVariation:
    """Per-field random draws (uniform in [min, max]; None keeps the preset's value).

    Layout: the paper's arrangement experiment varies the intra-row distance (0.15-0.25 m), the
    inter-row distance (0.30-0.60 m) and the weed pressure (0-200 % of the crops in view); the
    row's lateral position (``row_offset``, m) is drawn too so that no image column means "crop".
    Plant sizes: ``crop_size_scale`` / ``weed_size_scale`` multiply the preset's area ranges (drawn
    log-uniform), so size alone cannot tell crop from weed on every field. Look (realistic mode):
    ``appearance`` > 0 draws soil and plant colours, NIR levels, soil texture, light colour and
    noise per field around the preset's, with log-spread ``appearance`` for the soil (half of it
    for plants); 0 keeps the preset's look. Real textures (realistic mode, from the real BoniRob
    frames the package ships): ``real_soil`` is the probability that a field's soil is a mosaic of
    real soil (else procedural), ``real_plants`` the share of its plants, crops and weeds alike,
    drawn as real plant cut-outs. ``position_noise``: the crops' Gaussian position noise as a
    fraction of the intra-row distance (None keeps the preset's 0.10; drawn from its own random
    stream, so the other draws of a field do not change with it). ``same_sizes``: the probability
    that a field's weeds take its crops' area range, so that on such a field size says nothing and
    only shape, colour and the arrangement tell crop from weed (own random stream too).
    """

    row_spacing: Range | None = None
    intra_row_spacing: Range | None = None
    weed_pressure: Range | None = None
    row_offset: Range | None = None
    crop_size_scale: Range | None = None
    weed_size_scale: Range | None = None
    appearance: float = 0.0
    real_soil: float = 0.0
    real_plants: float = 0.0
    real_frames: tuple[int, ...] = ()   # source frames of the real textures (empty: all six)
    position_noise: Range | None = None
    same_sizes: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            r = getattr(self, f.name)
            if f.name == "real_frames":
                continue
            if f.name == "appearance":
                if not 0.0 <= r <= 1.5:
                    raise ConfigError(f"data.vary.appearance: expected 0 <= value <= 1.5, got {r}")
                continue
            if f.name in _SCALARS:
                if not 0.0 <= r <= 1.0:
                    raise ConfigError(f"data.vary.{f.name}: expected 0 <= value <= 1, got {r}")
                continue
            if r is None:
                continue
            ok = r[0] <= r[1] if f.name == "row_offset" else 0.0 <= r[0] <= r[1]
            if f.name.endswith("_scale"):
                ok = ok and r[0] > 0
            if not ok:
                raise ConfigError(f"data.vary.{f.name}: expected min <= max, got {r}")

    @property
    def empty(self) -> bool:
        return self.appearance == 0.0 and all(getattr(self, n) == 0.0 for n in _SCALARS) and all(
            getattr(self, f.name) is None for f in dataclasses.fields(self)
            if f.name not in ("appearance", "real_frames") and f.name not in _SCALARS)


@dataclass(frozen=True)
class DataConfig:
    """Where training sequences come from.

    ``source: sim``: the simulator (``mode``, ``preset``), one field per ``sequences_per_field``
    sequences, field seeds drawn from ``seed`` (and the process rank). ``train_sequences`` renders
    a fixed pool once and reuses it every epoch (like a dataset); without it every step gets fresh
    sequences. ``source: dataset``: a labelled folder at ``path`` (any layout
    :class:`~cropweed_ros.data.dataset.LabelledDataset` reads); ``mm_per_px`` gives the images'
    ground resolution when the folder has no calibration (it overrides one that it has); without
    either, 1.0 mm/px is assumed (the run says so: object sizes are then in that assumed scale).
    ``classes``: what the masks' values mean, e.g. ``0:soil,1:weed,2:crop`` or colours
    ``#000000:soil,#00ff00:crop,#ff0000:weed`` (:mod:`~cropweed_ros.data.classmap`; default ours).
    Validation holds out a seeded random draw (``val_seed``) of ``val_sequences`` of its
    sequences, or ``val_fraction`` of them when set (at least one, always one left for training);
    ``val_sequences: 0`` turns validation off. ``folds`` (k-fold cross-validation, dataset only):
    validate on fold ``fold`` (0-based) of ``folds`` seeded random parts instead (``cropweed train
    --folds K`` trains every fold).
    """

    source: Literal["sim", "dataset"] = "sim"
    mode: Literal["realistic", "arrangement"] = "realistic"
    preset: str = "bonn2016"
    seed: int = 0
    sequences_per_field: int = 4
    sequences_per_epoch: int = 200
    train_sequences: int | None = None
    vary: FieldVariation = field(default_factory=FieldVariation)
    path: str | None = None
    val_sequences: int = 16
    val_seed: int = 1_000_003
    prefetch: int = 2
    mm_per_px: float | None = None
    val_fraction: float | None = None
    classes: str | None = None
    folds: int | None = None
    fold: int = 0

    def __post_init__(self) -> None:
        if self.folds is not None:
            if self.source != "dataset":
                raise ConfigError("data.folds applies to data.source 'dataset' only")
            if self.folds < 2 or not 0 <= self.fold < self.folds:
                raise ConfigError(f"data.folds must be >= 2 and data.fold in 0..folds-1, got {self.folds} and "
                                  f"{self.fold}")
        if self.classes is not None:
            from ..data.classmap import parse_class_map
            from ..errors import InputError
            if self.source != "dataset":
                raise ConfigError("data.classes applies to data.source 'dataset' only")
            try:
                parse_class_map(self.classes)
            except InputError as err:
                raise ConfigError(f"data.classes: {err}") from err
        if self.source == "dataset" and not self.path:
            raise ConfigError("data.path is required when data.source is 'dataset'")
        if self.source == "sim":
            from ..sim.config import PRESETS
            if self.preset not in PRESETS:
                raise ConfigError(f"data.preset: unknown simulator preset {self.preset!r}; known: {sorted(PRESETS)}")
        if self.sequences_per_field < 1 or self.sequences_per_epoch < 1:
            raise ConfigError("data.sequences_per_field and data.sequences_per_epoch must be >= 1")
        if self.train_sequences is not None and self.train_sequences < 1:
            raise ConfigError(f"data.train_sequences must be >= 1 or null, got {self.train_sequences}")
        if self.val_sequences < 0 or self.prefetch < 0:
            raise ConfigError("data.val_sequences and data.prefetch must be >= 0")
        if self.val_seed == self.seed:
            raise ConfigError(f"data.val_seed must differ from data.seed ({self.seed})")
        if self.source != "dataset" and (self.mm_per_px is not None or self.val_fraction is not None):
            raise ConfigError("data.mm_per_px and data.val_fraction apply to data.source 'dataset' only")
        if self.mm_per_px is not None and not (math.isfinite(self.mm_per_px) and self.mm_per_px > 0):
            raise ConfigError(f"data.mm_per_px must be > 0 (millimetres per image pixel), got {self.mm_per_px}")
        if self.val_fraction is not None and not 0.0 < self.val_fraction < 1.0:
            raise ConfigError(f"data.val_fraction must be in (0, 1) or null, got {self.val_fraction}")


@dataclass(frozen=True)
class InputConfig:
    """Network input size; ``ground_resolution_m`` (m/px) is derived from the camera when null
    and checked against it (5 % tolerance) when given."""

    width: int = 128
    height: int = 96
    ground_resolution_m: float | None = None

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ConfigError(f"input size must be positive, got {self.width}x{self.height}")
        if self.ground_resolution_m is not None and not self.ground_resolution_m > 0:
            raise ConfigError(f"input.ground_resolution_m must be > 0, got {self.ground_resolution_m}")


@dataclass(frozen=True)
class OptimConfig:
    """Loss, optimiser and learning-rate schedule. Every schedule length is in optimiser steps.

    Adam; the rate rises linearly over ``warmup_steps`` to ``lr``, then decays on a cosine to
    ``lr * min_lr_ratio`` at the run's last step.
    """

    lr: float = 1e-3
    eps: float = 1e-8
    weight_decay: float = 0.0
    warmup_steps: int = 50
    min_lr_ratio: float = 0.05
    #: per class; ``auto``: from the training masks' pixel shares, inverse frequency relative to the
    #: most frequent class, clipped to [1, ``class_weight_max``] (labelled folders only)
    class_weights: tuple[float, ...] | Literal["auto"] = (1.0, 10.0, 10.0)
    class_weight_max: float = 10.0
    #: extra loss weight of weed pixels inside the crop row (simulated data flags them), on top of
    #: the weed class weight: the weeds only the arrangement tells apart (1 = plain class weights)
    intra_row_weight: float = 1.0
    grad_clip: float | None = 5.0

    def __post_init__(self) -> None:
        if not self.lr > 0 or not self.eps > 0:
            raise ConfigError(f"optim: need lr > 0, eps > 0; got {self.lr}, {self.eps}")
        if self.warmup_steps < 0 or not 0.0 <= self.min_lr_ratio <= 1.0:
            raise ConfigError(f"optim: need warmup_steps >= 0 and 0 <= min_lr_ratio <= 1; got "
                              f"{self.warmup_steps}, {self.min_lr_ratio}")
        if not self.intra_row_weight > 0:
            raise ConfigError(f"optim.intra_row_weight must be > 0, got {self.intra_row_weight}")
        if not self.class_weight_max >= 1.0:
            raise ConfigError(f"optim.class_weight_max must be >= 1, got {self.class_weight_max}")
        if self.class_weights != "auto" and any(w < 0 for w in self.class_weights):
            raise ConfigError(f"optim.class_weights must be >= 0, got {self.class_weights}")
        if self.grad_clip is not None and not self.grad_clip > 0:
            raise ConfigError(f"optim.grad_clip must be > 0 or null, got {self.grad_clip}")


@dataclass(frozen=True)
class AugmentConfig:
    """Augmentations that keep the row geometry; flips act identically on all frames of a sequence.

    ``brightness`` (grey levels) and ``contrast`` (relative) are the half-widths of uniform
    jitters drawn once per sequence. ``crop`` ([width, height], null = off) trains on a random
    window of that size, at the same place in every frame of a sequence and at the input's
    ground resolution: the fully convolutional network then learns at full resolution for a
    fraction of a full frame's cost (validation stays on full frames). ``crops_per_sequence``
    windows are cut from each rendered sequence (simulated data costs as much to render as a
    cropped step to train). ``rot90`` also turns windows by a random multiple of 90 degrees (square
    crops only). ``scale`` ([min, max], null = off) cuts the window at a random zoom drawn
    log-uniform in that range around the input's ground resolution (resampled to the window size;
    needs ``crop``). ``hue`` (degrees) and ``saturation`` (relative) are half-widths of per-sequence
    colour jitters on R, G, B: the network standardises every channel of every image by its own mean
    and spread, which undoes a global brightness or contrast change but not a change of colour.
    """

    hflip: bool = True
    vflip: bool = True
    brightness: float = 15.0
    contrast: float = 0.15
    crop: tuple[int, int] | None = None
    crops_per_sequence: int = 1
    rot90: bool = False
    scale: tuple[float, float] | None = None
    hue: float = 0.0
    saturation: float = 0.0

    def __post_init__(self) -> None:
        if self.rot90 and (self.crop is None or self.crop[0] != self.crop[1]):
            raise ConfigError("augment.rot90 needs a square augment.crop (a turned window must keep its size)")
        if self.scale is not None and (self.crop is None or not 0 < self.scale[0] <= self.scale[1]):
            raise ConfigError(f"augment.scale needs augment.crop and 0 < min <= max, got {self.scale}")
        if not 0.0 <= self.hue <= 90.0 or not 0.0 <= self.saturation < 1.0:
            raise ConfigError(f"augment: need 0 <= hue <= 90 (degrees), 0 <= saturation < 1; got "
                              f"{self.hue}, {self.saturation}")
        if self.brightness < 0 or not 0.0 <= self.contrast < 1.0:
            raise ConfigError(f"augment: need brightness >= 0, 0 <= contrast < 1; got "
                              f"{self.brightness}, {self.contrast}")
        if self.crop is not None and min(self.crop) <= 0:
            raise ConfigError(f"augment.crop: need a positive [width, height], got {list(self.crop)}")
        if self.crops_per_sequence < 1:
            raise ConfigError(f"augment.crops_per_sequence must be >= 1, got {self.crops_per_sequence}")


@dataclass(frozen=True)
class TrainConfig:
    """One training run."""

    name: str = "run"
    data: DataConfig = field(default_factory=DataConfig)
    input: InputConfig = field(default_factory=InputConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    batch_size: int = 2
    epochs: int = 40
    steps_per_epoch: int | None = None   # default: data.sequences_per_epoch / (batch * processes)
    seed: int = 0
    threads: int = 1
    device: str = "auto"                 # auto | cpu | cuda | cuda:N
    checkpoint_every: int = 1            # epochs
    export: Literal["best", "last"] = "best"
    #: what "best" means for best.ckpt and ``export: best``: "avg_f1", the validation avg. F1
    #: (object-wise, crop and weed alike); "avg_f1_intra", the mean of avg. F1 and intra-row weed
    #: recall, for runs that must find the weeds inside the crop row (the arrangement experiments:
    #: avg. F1 alone hardly moves when intra-row weeds are traded for crops); it falls back to avg.
    #: F1 when the validation set has no intra-row weeds
    select: Literal["avg_f1", "avg_f1_intra"] = "avg_f1"
    progress: bool = True
    #: "backprop": gradients flow through the encoder for every frame of a sequence (the paper);
    #: "no_grad": the S-1 earlier frames are encoded without gradients (only the current frame
    #: trains the encoder; the sequential module still learns from all codes), as the node uses
    #: cached codes; cheaper per step (docs/experiments.md measures it side by side)
    past_frames: Literal["backprop", "no_grad"] = "backprop"
    #: start from these weights (a run's .ckpt or a model artifact .pt with the same network);
    #: optimiser, schedule, best score and history start fresh (fine-tuning, adaptation)
    init_from: str | None = None

    def __post_init__(self) -> None:
        stride = self.network.stride
        if self.input.width % stride or self.input.height % stride:
            raise ConfigError(f"input size {self.input.width}x{self.input.height} must be a multiple of "
                              f"the network stride {stride}")
        crop = self.augment.crop
        if crop is not None and (crop[0] % stride or crop[1] % stride or crop[0] > self.input.width
                                 or crop[1] > self.input.height):
            raise ConfigError(f"augment.crop {crop[0]}x{crop[1]} must be a multiple of the network stride "
                              f"{stride} and fit in the input {self.input.width}x{self.input.height}")
        if self.optim.class_weights == "auto" and self.data.source != "dataset":
            raise ConfigError("optim.class_weights: auto needs data.source 'dataset' (weights from its masks)")
        if self.optim.class_weights != "auto" and len(self.optim.class_weights) != self.network.num_classes:
            raise ConfigError(f"optim.class_weights has {len(self.optim.class_weights)} values for "
                              f"{self.network.num_classes} classes")
        if self.batch_size < 1 or self.epochs < 1 or self.checkpoint_every < 1 or self.threads < 0:
            raise ConfigError("batch_size, epochs and checkpoint_every must be >= 1, threads >= 0")
        if self.steps_per_epoch is not None and self.steps_per_epoch < 1:
            raise ConfigError(f"steps_per_epoch must be >= 1 or null, got {self.steps_per_epoch}")
        if self.select not in ("avg_f1", "avg_f1_intra"):
            raise ConfigError(f"select must be avg_f1 or avg_f1_intra, got {self.select!r}")
        if self.past_frames not in ("backprop", "no_grad"):
            raise ConfigError(f"past_frames must be backprop or no_grad, got {self.past_frames!r}")
        if not (self.device in ("auto", "cpu", "cuda") or self.device.startswith("cuda:")):
            raise ConfigError(f"device must be auto, cpu, cuda or cuda:N, got {self.device!r}")

    @property
    def seq_len(self) -> int:
        """Frames per training sequence: S for the sequential model, 1 for the baseline (which
        only ever looks at the last frame; longer sequences would drop a dataset's first S-1
        frames from its training set and render frames it never sees)."""
        return self.network.seq_len if self.network.sequential else 1

    def to_dict(self) -> dict[str, object]:
        return to_dict(self)


def load_train_config(path: str | Path) -> TrainConfig:
    """Read a TrainConfig from YAML (retired keys at their neutral values are dropped:
    :mod:`cropweed_ros.model.retired`)."""
    return from_dict(TrainConfig, drop_retired_train(read_yaml_mapping(path), str(path)), str(path))


def add_tuning_arguments(p: Any, init_from_help: str | None = None) -> None:
    """The options ``cropweed train`` and ``cropweed experiment`` share beyond epochs and device:
    ``--lr``, ``--past-frames``, ``--init-from`` (read back by :func:`cli_overrides`)."""
    p.add_argument("--lr", type=float, help="override the peak learning rate (optim.lr)")
    p.add_argument("--past-frames", choices=("backprop", "no_grad"),
                   help="gradients through the earlier frames' encoder passes (backprop, the default) or not "
                        "(no_grad: cheaper steps)")
    p.add_argument("--init-from", metavar="WEIGHTS",
                   help=init_from_help or ("start from these weights (a run's .ckpt or a model .pt of the same "
                                           "network); optimiser, schedule and best score start fresh (fine-tuning)"))


def cli_overrides(args: Any) -> dict[str, object]:
    """Dotted overrides from the training options the train and experiment commands share
    (``--epochs``, ``--steps-per-epoch``, ``--device``, ``--lr``, ``--init-from``, and
    ``--no-progress`` where present)."""
    overrides: dict[str, object] = {}
    if getattr(args, "lr", None) is not None:
        overrides["optim.lr"] = args.lr
    if getattr(args, "init_from", None):
        overrides["init_from"] = args.init_from
    if getattr(args, "past_frames", None):
        overrides["past_frames"] = args.past_frames
    if args.epochs is not None:
        overrides["epochs"] = args.epochs
    if args.steps_per_epoch is not None:
        overrides["steps_per_epoch"] = args.steps_per_epoch
    if args.device:
        overrides["device"] = args.device
    if getattr(args, "no_progress", False):
        overrides["progress"] = False
    return overrides


def config_with_overrides(cfg: TrainConfig, overrides: dict[str, object]) -> TrainConfig:
    """Copy with dotted overrides (``{'network.sequential': False, 'epochs': 2}``), re-validated."""
    data = to_dict(cfg)
    for key, value in overrides.items():
        node = data
        parts = key.split(".")
        for p in parts[:-1]:
            if not isinstance(node.get(p), dict):
                raise ConfigError(f"override {key!r}: {p!r} is not a section")
            node = node[p]  # type: ignore[assignment]
        if parts[-1] not in node:
            raise ConfigError(f"override {key!r}: unknown key {parts[-1]!r}")
        node[parts[-1]] = list(value) if isinstance(value, tuple) else value
    return from_dict(TrainConfig, data)
