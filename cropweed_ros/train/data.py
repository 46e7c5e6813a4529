"""Generator-based data pipeline: sequences of S frames -> (B, S, C, H, W) float / (B, H, W) int64.

Training sequences come from the simulator (one seeded field per ``sequences_per_field``
sequences, optional per-field layout draws) or from a Sugar Beets layout folder (sequences of
non-overlapping keyframes, :func:`~cropweed_ros.data.sequences.build_sequences`). Everything is
deterministic in (seed, rank, epoch), so a run resumed at an epoch boundary sees the same data.
Memory stays bounded: streamed sequences are rendered on demand (optionally a few ahead in a
background thread), and a fixed pool holds exactly ``train_sequences`` uint8 sequences.
"""
from __future__ import annotations

import dataclasses
import queue
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple, TypeVar

import cv2
import numpy as np
import torch

from ..data.sequences import build_sequences
from ..errors import DatasetError, InputError
from ..imageops import resize_area
from ..types import CameraModel, CameraMount, Frame, Pose2D
from .config import AugmentConfig, FieldVariation, TrainConfig

if TYPE_CHECKING:
    from pathlib import Path

    from ..data.dataset import LabelledDataset
    from ..sim.config import SimConfig

_T = TypeVar("_T")

__all__ = [
    "Batch",
    "SeqSample",
    "Drive",
    "field_seed",
    "sim_config_for",
    "sim_drive",
    "dataset_drive",
    "DatasetSource",
    "open_dataset",
    "ASSUMED_MM_PER_PX",
    "pixel_shares",
    "inverse_frequency_weights",
    "drive_sequences",
    "resize_frame",
    "augment",
    "to_batch",
    "INTRA_ROW_LABEL",
    "TrainStream",
    "prefetch",
    "ARRANGEMENT_VARIATION",
    "GENERALISATION_VARIATION",
]

#: The paper's arrangement experiment (Sec. IV-F): intra-row 0.15-0.25 m, inter-row 0.30-0.60 m,
#: weed pressure 0-200 % (weeds per crop in view). The row's lateral position is drawn per field
#: too (over more than one row spacing): with a fixed row, "a blob at the row's image column is a
#: crop" is a one-frame rule that already beats the paper's baseline.
ARRANGEMENT_VARIATION = FieldVariation(row_spacing=(0.30, 0.60), intra_row_spacing=(0.15, 0.25),
                                       weed_pressure=(0.0, 2.0), row_offset=(-0.30, 0.30))
#: The simulated arrangement test sets (``sim:NAME:N:SEED``). The paper's crop position noise,
#: "sigma^2 = 10 % of the intra-row distance", has no unit. ``arrangement`` reads it as sigma = 10 %
#: of the spacing (2 cm at 20 cm): then even the true lattice cannot give the paper's Table VI (a
#: crop recall of 95 % admits the 39 % of the intra-row weeds nearest the slots; docs/experiments.md).
#: ``arrangement-tight`` reads it in millimetres, sigma^2 [mm^2] =
#: 0.1 d [mm]: sigma = 3.9-5.0 mm, 2.0-2.6 % of d = 150-250 mm (drawn per field in that range).
ARRANGEMENT_TEST_SETS: dict[str, FieldVariation] = {
    "arrangement": ARRANGEMENT_VARIATION,
    "arrangement-tight": dataclasses.replace(ARRANGEMENT_VARIATION, position_noise=(0.020, 0.026)),
}
#: Training fields of the generalisation experiment (realistic bonn2016 look, varied per field):
#: layout as above (weed pressure 30-150 %), crop areas x 0.1-1.5 and weed areas x 0.3-2 of the
#: preset's, and the look (soil/plant colour, NIR, texture, light) drawn around the preset's; half
#: of the fields on real soil and 30 % of the plants (crops and weeds alike) real cut-outs, from the
#: shipped BoniRob frames (:mod:`~cropweed_ros.sim.realtex`); on half of the fields the weeds take
#: the crops' sizes (``same_sizes``), so that size is no shortcut. Measured in a 1,200-step
#: baseline fine-tune against the same without it: stuttgart 77.3 vs 74.5, bonn2017 83.2 vs 81.8,
#: bonn2016 81.5 vs 83.6 (README "Generalisation").
GENERALISATION_VARIATION = FieldVariation(row_spacing=(0.30, 0.60), intra_row_spacing=(0.15, 0.25),
                                          weed_pressure=(0.3, 1.5), row_offset=(-0.30, 0.30),
                                          crop_size_scale=(0.1, 1.5), weed_size_scale=(0.3, 2.0),
                                          appearance=0.6, real_soil=0.5, real_plants=0.3, same_sizes=0.5)


#: training sequences of a simulated field start at a random one of its first frames (2 fps: 40 s)
START_SPREAD_FRAMES = 80


@dataclass(frozen=True)
class SeqSample:
    """One sequence, oldest first: images (S, H, W, C) uint8, labels of the last frame (H, W),
    and the intra-row weed flags of the last frame (H, W) bool when known."""

    images: np.ndarray
    labels: np.ndarray
    intra_row: np.ndarray | None = None

class Batch(NamedTuple):
    """One training batch: images (B, S, C, H, W) float32 in uint8 range, labels of the last frames
    (B, H, W) int64."""

    images: torch.Tensor
    labels: torch.Tensor


def field_seed(*key: int) -> int:
    """A 31-bit seed from an integer key (e.g. (seed, rank, field index))."""
    return int(np.random.SeedSequence([int(k) & 0xFFFFFFFF for k in key]).generate_state(1)[0] & 0x7FFFFFFF)


def sim_config_for(mode: str, preset: str, width: int, height: int, vary: FieldVariation | None,
                   seed: int) -> SimConfig:
    """The SimConfig of one field: the preset at ``width`` x ``height``, layout, plant sizes and
    look drawn from ``vary`` (deterministic in ``seed``)."""
    from ..sim.config import preset as sim_preset
    cfg = sim_preset(preset, mode)  # type: ignore[arg-type]  # mode is checked by DataConfig
    cfg = dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, width=width, height=height))
    if vary is None or vary.empty:
        return cfg
    rng = np.random.default_rng([seed, 77])
    changes: dict[str, Any] = {}
    for name in ("row_spacing", "intra_row_spacing", "weed_pressure", "row_offset"):
        r = getattr(vary, name)
        if r is not None:
            changes[name] = float(rng.uniform(r[0], r[1]))
    fld = dataclasses.replace(cfg.field, **changes)
    for name, area in (("crop_size_scale", "crop_area_cm2"), ("weed_size_scale", "weed_area_cm2")):
        r = getattr(vary, name)
        if r is not None:
            k = float(np.exp(rng.uniform(np.log(r[0]), np.log(r[1]))))
            lo, hi = getattr(fld, area)
            scaled: dict[str, Any] = {area: (max(0.05, lo * k), max(0.06, hi * k))}
            fld = dataclasses.replace(fld, **scaled)
    if vary.same_sizes > 0 and np.random.default_rng([seed, 81]).random() < vary.same_sizes:
        fld = dataclasses.replace(fld, weed_area_cm2=fld.crop_area_cm2)
    if vary.position_noise is not None:
        lo, hi = vary.position_noise
        fld = dataclasses.replace(fld, position_noise=float(np.random.default_rng([seed, 80]).uniform(lo, hi)))
    if fld.intra_row_band >= fld.row_spacing / 2:
        fld = dataclasses.replace(fld, intra_row_band=0.4 * fld.row_spacing)
    cfg = dataclasses.replace(cfg, field=fld)
    if vary.appearance > 0:
        cfg = dataclasses.replace(cfg, render=_vary_render(cfg.render, vary.appearance, rng))
    if vary.real_soil > 0 or vary.real_plants > 0:
        # a separate stream, so that fields drawn without real textures stay what they were
        tex = np.random.default_rng([seed, 78])
        cfg = dataclasses.replace(cfg, render=dataclasses.replace(
            cfg.render, real_soil=1.0 if tex.random() < vary.real_soil else 0.0, real_plants=vary.real_plants,
            real_frames=tuple(vary.real_frames)))
    return cfg


def _vary_render(r: Any, spread: float, rng: np.random.Generator) -> Any:
    """A field's look drawn around the preset's: a log-uniform brightness factor (+-``spread``) and
    per-channel colour factors (+-``spread``/2) on the soil, half of both on the plants, NIR levels
    (plants keep at least 40 grey values more NIR than soil), texture, light colour (white balance)
    and noise; and the camera: per-channel offsets (+-8 x ``spread`` grey values), defocus, motion
    blur, and shadows over part of the view on half of the frames (at ``spread`` 1)."""
    def log_u(s: float) -> float:
        return float(np.exp(rng.uniform(-s, s)))

    def colour(values: tuple[float, ...], s: float) -> tuple[float, ...]:
        common = log_u(s)
        return tuple(float(np.clip(v * common * log_u(s / 2), 5.0, 250.0)) for v in values)

    soil_rgb = colour(r.soil_rgb, spread)
    soil_nir = float(np.clip(r.soil_nir * log_u(spread), 5.0, 200.0))
    plant_rgb = colour(r.plant_rgb, spread / 2)
    plant_nir = float(np.clip(max(r.plant_nir * log_u(spread / 3), soil_nir + 40.0), 0.0, 250.0))
    camera = {
        # the camera: black level / NIR gain offsets, lens focus, shadows over part of the view
        "channel_offset": tuple(float(v) for v in rng.uniform(-8 * spread, 8 * spread, 4)),
        "defocus": float(rng.uniform(0.0, 0.8 * spread)),
        "shadow_probability": float(min(1.0, 0.5 * spread)),
        "shadow_strength": float(rng.uniform(0.2, 0.6)),
        "motion_blur": float(r.motion_blur * log_u(spread / 2)),
    }
    return dataclasses.replace(
        r, **camera, soil_rgb=soil_rgb, soil_nir=soil_nir, plant_rgb=plant_rgb, plant_nir=plant_nir,
        soil_contrast=float(r.soil_contrast * log_u(spread / 2)),
        clod_density=float(r.clod_density * log_u(spread / 2)),
        clod_size=float(r.clod_size * log_u(spread / 3)),
        moisture=float(np.clip(r.moisture + rng.uniform(-0.2, 0.2), 0.0, 1.0)),
        stone_density=float(r.stone_density * log_u(spread)),
        light_rgb=tuple(float(v * log_u(0.08)) for v in r.light_rgb),
        sensor_noise=float(r.sensor_noise * log_u(spread / 2)),
        vignetting=float(np.clip(r.vignetting + rng.uniform(-0.1, 0.1), 0.0, 0.5)))


def _sample_from_frames(frames: Sequence[Frame]) -> SeqSample:
    from ..sim.simulator import SIM_EXTRAS_KEY
    last = frames[-1]
    if last.labels is None:
        raise InputError(f"frame at stamp {last.stamp} has no labels")
    info = last.extras.get(SIM_EXTRAS_KEY)
    intra = getattr(info, "intra_row_mask", None) if info is not None else None
    return SeqSample(np.stack([f.image for f in frames]), last.labels.astype(np.uint8), intra)


def sim_sequences(mode: str, preset: str, width: int, height: int, vary: FieldVariation | None,
                  seq_len: int, per_field: int, key: Sequence[int]) -> Iterator[SeqSample]:
    """Endless training sequences: field k has seed ``field_seed(*key, k)``.

    Each field's sequences start at a random frame of the first ``START_SPREAD_FRAMES``: starting
    every field at frame 0 showed the model one phase of the robot's steering and speed wander
    only: the arrangement model trained that way scored 85.9 avg F1 on 60 such sequences and 82.2
    on 60 that start anywhere in a drive's first 40 s.
    """
    from ..sim.simulator import Simulator
    k = 0
    while True:
        seed = field_seed(*key, k)
        sim = Simulator(sim_config_for(mode, preset, width, height, vary, seed), seed)
        start = int(np.random.default_rng([seed, 79]).integers(0, START_SPREAD_FRAMES))
        for frames in sim.sequences(seq_len, count=per_field, start=start):
            yield _sample_from_frames(frames)
        k += 1


# --------------------------------------------------------------------------- drives (evaluation)
@dataclass(frozen=True)
class Drive:
    """Random access to one drive's frames, with poses known up front (for sequence building)."""

    poses: tuple[Pose2D | None, ...]
    camera: CameraModel
    mount: CameraMount
    get: Callable[[int], Frame]
    name: str
    synthetic: bool


def sim_drive(mode: str, preset: str, width: int, height: int, vary: FieldVariation | None, seed: int,
              frames: int) -> Drive:
    """A simulated drive of ``frames`` camera frames (rendered on access)."""
    from ..sim.simulator import Simulator
    sim = Simulator(sim_config_for(mode, preset, width, height, vary, seed), seed)
    poses = tuple(sim.odom.at(sim.stamp(i)) for i in range(frames))
    return Drive(poses, sim.camera, sim.mount, sim.frame, f"sim:{preset}:{mode}:{seed}", True)


def dataset_drive(root: str | Path | LabelledDataset, *, mm_per_px: float | None = None) -> Drive:
    """A labelled dataset folder (or an opened one) as a drive (images read on access).

    ``mm_per_px``: the images' ground resolution when the folder has no calibration. A folder of
    single images has no poses; its frames are never sequences (see :func:`dataset_sequences`).
    """
    from ..data.dataset import LabelledDataset
    if isinstance(root, LabelledDataset):
        if mm_per_px is not None:
            raise InputError(f"{root.root}: mm_per_px applies when opening a folder, not to an opened dataset")
        ds = root
    else:
        ds = LabelledDataset(root, ground_resolution_m=None if mm_per_px is None else mm_per_px / 1000.0)
    return Drive(tuple(ds.poses), ds.camera, ds.mount, ds.__getitem__, str(ds.root), False)


def drive_sequences(drive: Drive, seq_len: int, *, pad: bool = False) -> list[tuple[int, ...]]:
    """Sequences of non-overlapping keyframes (the data/sequences rule), oldest first."""
    return build_sequences(list(drive.poses), seq_len, camera=drive.camera, mount=drive.mount, pad=pad)


def resize_frame(image: np.ndarray, labels: np.ndarray | None, width: int, height: int,
                 extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Resize to ``width`` x ``height``: area averaging for the image
    (:func:`~cropweed_ros.imageops.resize_area`), nearest for labels/flags."""
    if image.shape[1] == width and image.shape[0] == height:
        return image, labels, extra
    img = resize_area(image, width, height)
    if img.ndim == 2:
        img = img[..., None]
    lab = None if labels is None else cv2.resize(labels, (width, height), interpolation=cv2.INTER_NEAREST)
    ext = None if extra is None else cv2.resize(extra.astype(np.uint8), (width, height),
                                                interpolation=cv2.INTER_NEAREST).astype(bool)
    return img, lab, ext


#: the scale assumed for a labelled folder without a calibration and without ``data.mm_per_px``
ASSUMED_MM_PER_PX = 1.0


class DatasetSource(NamedTuple):
    """A labelled folder opened for training: its sequences, a loader to SeqSample at the input
    size, the input's m/px, and the dataset (``scale_assumed`` when no scale was known)."""

    sequences: list[tuple[int, ...]]
    load: Callable[[tuple[int, ...]], SeqSample]
    m_per_px: float
    dataset: LabelledDataset


def dataset_sequences(root: str, seq_len: int, width: int, height: int, *, mm_per_px: float | None = None,
                      channels: int | None = None
                      ) -> tuple[list[tuple[int, ...]], Callable[[tuple[int, ...]], SeqSample], float]:
    """Index sequences of a dataset folder, a loader to SeqSample at the input size, and m/px
    (:func:`open_dataset` without its class map and assumed scale)."""
    src = open_dataset(root, seq_len, width, height, mm_per_px=mm_per_px, channels=channels, assume_scale=False)
    return src.sequences, src.load, src.m_per_px


def open_dataset(root: str, seq_len: int, width: int, height: int, *, mm_per_px: float | None = None,
                 channels: int | None = None, classes: str | None = None, assume_scale: bool = True
                 ) -> DatasetSource:
    """Index sequences of a dataset folder, a loader to SeqSample at the input size, and m/px.

    Single images (no timestamps) give one sample per image and refuse ``seq_len`` > 1 (a
    sequential model has nothing to learn from unrelated images). ``channels``: what the network
    takes (a clear DatasetError, e.g. "no NIR folder", when the frames differ). ``classes``: the
    masks' class map (:func:`~cropweed_ros.data.classmap.parse_class_map`). Without a calibration
    and ``mm_per_px``, ``assume_scale`` takes :data:`ASSUMED_MM_PER_PX` (``dataset.scale_assumed``).
    """
    from ..data.classmap import parse_class_map
    from ..data.dataset import LabelledDataset
    ds = LabelledDataset(root, ground_resolution_m=None if mm_per_px is None else mm_per_px / 1000.0,
                         classes=None if classes is None else parse_class_map(classes),
                         default_mm_per_px=ASSUMED_MM_PER_PX if assume_scale else None)
    if channels is not None:
        ds.check_channels(channels, f"the network (network.in_channels {channels})")
    drive = dataset_drive(ds)
    if ds.single_images:
        if seq_len > 1:
            raise DatasetError(f"{root}: {len(ds)} single images (no timestamps file) make no sequences for a "
                               f"sequential model (seq_len {seq_len}); train a baseline "
                               "(network.sequential: false), or add timestamps and odometry")
        seqs: list[tuple[int, ...]] = [(i,) for i in range(len(ds))]
    else:
        seqs = drive_sequences(drive, seq_len)
    if not seqs:
        raise DatasetError(f"{root}: no sequences of {seq_len} non-overlapping frames")
    cache: OrderedDict[int, tuple[np.ndarray, np.ndarray]] = OrderedDict()
    capacity = max(4 * seq_len, 256)  # resized frames at the input size: a few MB

    def frame(i: int) -> tuple[np.ndarray, np.ndarray]:
        if i in cache:
            cache.move_to_end(i)
            return cache[i]
        f = drive.get(i)
        img, lab, _ = resize_frame(f.image, f.labels, width, height)
        assert lab is not None
        cache[i] = (img, lab)
        if len(cache) > capacity:
            cache.popitem(last=False)
        return img, lab

    def load(seq: tuple[int, ...]) -> SeqSample:
        items = [frame(i) for i in seq]
        return SeqSample(np.stack([im for im, _ in items]), items[-1][1])

    res = drive.camera.scaled(width, height).ground_resolution(drive.mount.height)
    return DatasetSource(seqs, load, res, ds)


def pixel_shares(labels: Sequence[np.ndarray], num_classes: int) -> np.ndarray:
    """Share of each class among the pixels of ``labels`` (sums to 1)."""
    counts = np.zeros(num_classes, dtype=np.float64)
    for lab in labels:
        counts += np.bincount(lab.ravel(), minlength=num_classes)[:num_classes]
    return counts / max(1.0, counts.sum())


def inverse_frequency_weights(shares: np.ndarray, max_weight: float) -> tuple[float, ...]:
    """Class weights: the most frequent class's share over each class's, clipped to [1,
    ``max_weight``] (a class absent from the data gets ``max_weight``)."""
    top = float(shares.max())
    return tuple(float(np.clip(top / s, 1.0, max_weight)) if s > 0 else float(max_weight) for s in shares)


# ------------------------------------------------------------------------------- augmentation
def _resample(images: np.ndarray, labels: np.ndarray, intra: np.ndarray | None, width: int, height: int
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """A window resampled to ``width`` x ``height``: area (shrinking) or bilinear (enlarging) for
    the images, nearest for labels and flags."""
    interp = cv2.INTER_AREA if width < labels.shape[1] else cv2.INTER_LINEAR
    frames = [cv2.resize(np.ascontiguousarray(im), (width, height), interpolation=interp) for im in images]
    out = np.stack([f if f.ndim == 3 else f[..., None] for f in frames])
    lab = cv2.resize(np.ascontiguousarray(labels), (width, height), interpolation=cv2.INTER_NEAREST)
    ext = None if intra is None else cv2.resize(np.ascontiguousarray(intra).astype(np.uint8), (width, height),
                                                interpolation=cv2.INTER_NEAREST).astype(bool)
    return out, lab, ext


def _colour_jitter(images: np.ndarray, hue: float, saturation: float) -> np.ndarray:
    """Shift the hue by ``hue`` degrees and scale the saturation by 1 + ``saturation`` (R, G, B only)."""
    out = images.copy()
    for i in range(out.shape[0]):
        hsv = cv2.cvtColor(np.ascontiguousarray(out[i, ..., :3]), cv2.COLOR_RGB2HSV).astype(np.float32)
        hsv[..., 0] = np.mod(hsv[..., 0] + hue / 2.0, 180.0)  # OpenCV's 8-bit hue is degrees / 2
        hsv[..., 1] = np.clip(hsv[..., 1] * (1.0 + saturation), 0, 255)
        out[i, ..., :3] = cv2.cvtColor(hsv.round().astype(np.uint8), cv2.COLOR_HSV2RGB)
    return out


def augment(sample: SeqSample, cfg: AugmentConfig, rng: np.random.Generator) -> SeqSample:
    """A random window (``crop``, at a random zoom with ``scale``), flips and 90-degree turns (same
    for every frame and the labels), a per-sequence brightness/contrast and hue/saturation jitter."""
    images, labels, intra = sample.images, sample.labels, sample.intra_row
    if cfg.crop is not None:
        cw, ch = cfg.crop
        h, w = labels.shape
        if cw > w or ch > h:
            raise InputError(f"augment.crop {cw}x{ch} is larger than the training images ({w}x{h})")
        zoom = 1.0
        if cfg.scale is not None:
            lo, hi = max(cfg.scale[0], cw / w, ch / h), max(cfg.scale[1], cw / w, ch / h)
            zoom = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
        sw, sh = min(w, int(round(cw / zoom))), min(h, int(round(ch / zoom)))
        x0, y0 = int(rng.integers(0, w - sw + 1)), int(rng.integers(0, h - sh + 1))
        images, labels = images[:, y0:y0 + sh, x0:x0 + sw], labels[y0:y0 + sh, x0:x0 + sw]
        intra = None if intra is None else intra[y0:y0 + sh, x0:x0 + sw]
        if (sw, sh) != (cw, ch):
            images, labels, intra = _resample(images, labels, intra, cw, ch)
    if cfg.hflip and rng.random() < 0.5:
        images, labels = images[:, :, ::-1], labels[:, ::-1]
        intra = None if intra is None else intra[:, ::-1]
    if cfg.vflip and rng.random() < 0.5:
        images, labels = images[:, ::-1], labels[::-1]
        intra = None if intra is None else intra[::-1]
    if cfg.rot90:
        k = int(rng.integers(0, 4))
        if k:
            images, labels = np.rot90(images, k, axes=(1, 2)), np.rot90(labels, k)
            intra = None if intra is None else np.rot90(intra, k)
    if cfg.brightness > 0 or cfg.contrast > 0:
        gain = 1.0 + rng.uniform(-cfg.contrast, cfg.contrast)
        bias = rng.uniform(-cfg.brightness, cfg.brightness)
        mean = images.mean(axis=(1, 2), keepdims=True)
        images = np.clip((images - mean) * gain + mean + bias, 0, 255).astype(np.uint8)
    if cfg.hue > 0 or cfg.saturation > 0:
        images = _colour_jitter(np.ascontiguousarray(images), float(rng.uniform(-cfg.hue, cfg.hue)),
                                float(rng.uniform(-cfg.saturation, cfg.saturation)))
    return SeqSample(np.ascontiguousarray(images), np.ascontiguousarray(labels),
                     None if intra is None else np.ascontiguousarray(intra))


#: training label of a weed pixel inside the crop row (``optim.intra_row_weight`` != 1): the loss
#: scores it as a weed with that extra weight (:func:`cropweed_ros.train.loop.make_loss`)
INTRA_ROW_LABEL = 3


def to_batch(samples: Sequence[SeqSample], *, mark_intra_row: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """SeqSamples -> images (B, S, C, H, W) float32 in uint8 range, labels (B, H, W) int64.

    ``mark_intra_row``: weed pixels flagged intra-row (simulated data) get :data:`INTRA_ROW_LABEL`.
    """
    imgs = torch.from_numpy(np.stack([s.images for s in samples])).permute(0, 1, 4, 2, 3).float()
    lab = np.stack([s.labels for s in samples]).astype(np.int64)
    if mark_intra_row:
        for i, s in enumerate(samples):
            if s.intra_row is not None:
                lab[i][(lab[i] == 2) & s.intra_row] = INTRA_ROW_LABEL
    return imgs, torch.from_numpy(lab)


# ------------------------------------------------------------------------------ training stream
class TrainStream:
    """Per-epoch batches for one process (``rank`` of ``world``), deterministic in (seed, rank, epoch)."""

    def __init__(self, cfg: TrainConfig, rank: int = 0, world: int = 1) -> None:
        self.cfg = cfg
        self.rank, self.world = rank, world
        d = cfg.data
        w, h = cfg.input.width, cfg.input.height
        self._pool: list[SeqSample] | None = None
        self._dataset: tuple[list[tuple[int, ...]], Callable[[tuple[int, ...]], SeqSample]] | None = None
        self._vary = None if d.vary.empty else d.vary
        self.source: DatasetSource | None = None
        self.train_index: list[tuple[int, ...]] = []
        if d.source == "dataset":
            from ..data.dataset import fold_split, holdout_split
            assert d.path is not None
            src = open_dataset(d.path, cfg.seq_len, w, h, mm_per_px=d.mm_per_px, channels=cfg.network.in_channels,
                               classes=d.classes)
            seqs, load, self.m_per_px = src.sequences, src.load, src.m_per_px
            self.source = src
            n_val = d.val_sequences
            if d.val_fraction is not None and n_val > 0:
                n_val = max(1, round(d.val_fraction * len(seqs)))
            if d.folds is not None:
                train, self.val_index = fold_split(seqs, d.folds, d.fold, d.val_seed, source=d.path)
            else:
                train, self.val_index = holdout_split(seqs, n_val, d.val_seed, source=d.path)
            self.train_index = train
            self._dataset = (train[rank::world] or train, load)
            self.sequences_per_epoch = len(train)
        else:
            from ..sim.simulator import Simulator
            probe = Simulator(sim_config_for(d.mode, d.preset, w, h, None, 0), 0)
            self.m_per_px = probe.camera.ground_resolution(probe.mount.height)
            self.val_index = []
            self.sequences_per_epoch = d.train_sequences or d.sequences_per_epoch
        want = cfg.input.ground_resolution_m
        if want is not None and abs(want - self.m_per_px) > 0.05 * self.m_per_px:
            raise InputError(f"input.ground_resolution_m {want} does not match the data's {self.m_per_px:.5f} m/px "
                             f"at {w}x{h}")

    def class_shares(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Pixel shares of the classes in the training and validation masks (a labelled folder;
        None for simulated data)."""
        if self.source is None:
            return None
        n = self.cfg.network.num_classes
        load = self.source.load
        return (pixel_shares([load(s).labels for s in self.train_index], n),
                pixel_shares([load(s).labels for s in self.val_index], n))

    @property
    def steps_per_epoch(self) -> int:
        if self.cfg.steps_per_epoch is not None:
            return self.cfg.steps_per_epoch
        return max(1, self.sequences_per_epoch // (self.cfg.batch_size * self.world))

    def _sim_source(self, key: Sequence[int]) -> Iterator[SeqSample]:
        d, i = self.cfg.data, self.cfg.input
        return sim_sequences(d.mode, d.preset, i.width, i.height, self._vary, self.cfg.seq_len,
                             d.sequences_per_field, key)

    def _pool_samples(self) -> list[SeqSample]:
        if self._pool is None:
            d = self.cfg.data
            n = max(1, (d.train_sequences or 1) // self.world)
            src = self._sim_source((d.seed, self.rank, 0xF00D))
            self._pool = [next(src) for _ in range(n)]
        return self._pool

    def validation(self) -> list[SeqSample]:
        """Held-out sequences (fixed seed, independent of rank and of the training seeds)."""
        d = self.cfg.data
        if d.source == "dataset":
            assert self._dataset is not None
            return [self._dataset[1](s) for s in self.val_index]
        src = self._sim_source((d.val_seed, 0xBEEF))
        return [next(src) for _ in range(d.val_sequences)]

    def epoch(self, epoch: int) -> Iterator[Batch]:
        """``steps_per_epoch`` :class:`Batch` es of epoch ``epoch`` (0-based)."""
        cfg, d = self.cfg, self.cfg.data
        rng = np.random.default_rng([d.seed, self.rank, epoch, 5])
        source: Iterator[SeqSample]
        if self._dataset is not None or d.train_sequences is not None:
            items: Sequence[object]
            if self._dataset is not None:
                items, load = self._dataset[0], self._dataset[1]
            else:
                items, load = self._pool_samples(), None

            def cycle() -> Iterator[SeqSample]:
                while True:
                    for j in rng.permutation(len(items)):
                        it = items[int(j)]
                        yield load(it) if load is not None else it  # type: ignore[arg-type,misc]
            source = cycle()
        else:
            source = self._sim_source((d.seed, self.rank, epoch))

        def repeated() -> Iterator[SeqSample]:  # each sequence cut into several windows
            for sample in source:
                for _ in range(cfg.augment.crops_per_sequence if cfg.augment.crop is not None else 1):
                    yield sample

        def batches() -> Iterator[Batch]:
            samples_in = repeated()
            for _ in range(self.steps_per_epoch):
                samples = [augment(next(samples_in), cfg.augment, rng) for _ in range(cfg.batch_size)]
                yield Batch(*to_batch(samples, mark_intra_row=cfg.optim.intra_row_weight != 1.0))
        return prefetch(batches(), d.prefetch)


_END = object()


def prefetch(it: Iterator[_T], depth: int) -> Iterator[_T]:
    """Run ``it`` in a background thread, at most ``depth`` items ahead (0: inline)."""
    if depth <= 0:
        yield from it
        return
    q: queue.Queue[object] = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def work() -> None:
        try:
            for item in it:
                while not stop.is_set():
                    try:
                        q.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put(_END)
        except BaseException as err:  # re-raised in the consumer
            q.put(err)

    t = threading.Thread(target=work, name="cropweed-data", daemon=True)
    t.start()
    try:
        while True:
            item = q.get()
            if item is _END:
                return
            if isinstance(item, BaseException):
                raise item
            yield item  # type: ignore[misc]
    finally:
        stop.set()
        t.join(timeout=5)
