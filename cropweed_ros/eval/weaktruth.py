"""Weak truth for real, unlabelled RGB+NIR frames, and the metrics a model is scored with on it.

Nobody labelled the frames, so the project computes what physics and the field's layout tell:

* **Vegetation** is where NDVI = (NIR - R) / (NIR + R) exceeds ``ndvi_threshold`` (0.25: living
  leaves reflect NIR and absorb red; soil, stones and straw do not), opened with a small kernel
  (speckle from clod edges) and kept as plants of at least ``min_plant_area_m2``.
* **Soil** is what lies farther than ``soil_margin_m`` from any vegetation pixel (NDVI's fuzzy
  plant edges are neither soil nor plant).
* **Crop rows** come from the plants of every frame placed in the odometry frame with the frame's
  pose, the camera model and the mount: the histogram of their lateral positions (across the drive
  direction, weighted by leaf area) peaks at the row lines. A plant within ``row_band_m`` of a row
  line is a *row plant* (in a sown field: almost always the crop); frames without a pose cannot be
  placed and their plants are not counted as row or off-row.

Metrics (:class:`WeakTruthResult`), all marked "weak truth": vegetation recall (vegetation pixels
the model calls crop or weed), soil false-positive rate (soil pixels it calls crop or weed),
phantom weeds per frame (predicted weed components of at least ``min_plant_area_m2`` of which less
than half lies on vegetation), and the share of row plants labelled crop (the majority of the
plant's crop/weed pixels). A weed in the row counts as a row plant, and a lost seedling leaves a gap:
these are weak, not ground truth, and say so.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from ..errors import InputError
from ..types import CameraMount, ClassId, Frame, Pose2D

__all__ = ["resolution_bound", "WeakTruthConfig", "WeakPlant", "WeakFrame", "WeakTruthResult", "WeakTruthMetric", "PlantMap",
           "ndvi", "vegetation_mask", "plant_map", "weak_frame", "find_rows", "drive_rows", "lattice_spacing",
           "lattice_classes", "lateral_offset", "WEAK_TRUTH", "row_side"]

#: the label every weak-truth figure carries
WEAK_TRUTH = "weak truth"


@dataclass(frozen=True)
class WeakTruthConfig:
    """How weak truth is computed (defaults suit the BoniRob JAI camera's RGB+NIR)."""

    ndvi_threshold: float = 0.25      # NDVI above this is vegetation
    open_m: float = 0.0015            # opening kernel size on the ground (removes clod-edge speckle)
    min_plant_area_m2: float = 0.5e-4  # plants below 0.5 cm^2 are noise (the object metric's minimum)
    soil_margin_m: float = 0.01       # soil = farther than this from vegetation
    row_band_m: float = 0.04          # a plant centre within this of a row line is a row plant
    row_bin_m: float = 0.01           # lateral histogram bin
    row_smooth_m: float = 0.015       # Gaussian smoothing of the histogram
    row_min_share: float = 0.35       # a row's peak holds at least this share of the tallest peak
    row_min_spacing_m: float = 0.20   # row lines are at least this far apart
    phantom_max_vegetation: float = 0.5  # a predicted weed on less than this share of vegetation is a phantom
    #: crop lattice along a row (seeding distance): searched in this range of spacings (m)
    lattice_spacing_m: tuple[float, float] = (0.10, 0.40)
    lattice_window_m: float = 0.8     # the local phase comes from row plants within +- this
    lattice_crop: float = 0.2         # |offset from the nearest lattice node| / spacing <= this: crop
    lattice_weed: float = 0.3         # >= this: an intra-row weed
    lattice_min_coherence: float = 0.3  # a weaker local lattice labels nothing

    def __post_init__(self) -> None:
        if not -1.0 < self.ndvi_threshold < 1.0:
            raise InputError(f"ndvi_threshold must be in (-1, 1), got {self.ndvi_threshold}")
        for name in ("open_m", "min_plant_area_m2", "soil_margin_m"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise InputError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("row_band_m", "row_bin_m", "row_smooth_m", "row_min_spacing_m"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise InputError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0.0 < self.row_min_share <= 1.0 or not 0.0 < self.phantom_max_vegetation <= 1.0:
            raise InputError("row_min_share and phantom_max_vegetation must be in (0, 1]")


def ndvi(image: np.ndarray) -> np.ndarray:
    """NDVI (H, W) float32 in [-1, 1] of an (H, W, 4) R, G, B, NIR image."""
    if image.ndim != 3 or image.shape[2] < 4:
        raise InputError(f"weak truth needs R, G, B, NIR images (H, W, 4), got shape {image.shape}")
    r = image[..., 0].astype(np.float32)
    nir = image[..., 3].astype(np.float32)
    return (nir - r) / np.maximum(nir + r, 1.0)


def _px(length_m: float, m_per_px: float) -> int:
    return max(0, int(round(length_m / m_per_px)))


def vegetation_mask(image: np.ndarray, m_per_px: float, cfg: WeakTruthConfig | None = None) -> np.ndarray:
    """Plants (H, W) bool: NDVI above the threshold, opened, components >= the minimum plant area."""
    cfg = cfg or WeakTruthConfig()
    veg = (ndvi(image) > cfg.ndvi_threshold).astype(np.uint8)
    k = _px(cfg.open_m, m_per_px)
    if k >= 2:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        veg = cv2.morphologyEx(veg, cv2.MORPH_OPEN, kernel)  # type: ignore[assignment]
    n, comp, stats, _ = cv2.connectedComponentsWithStats(veg, connectivity=8)
    min_px = cfg.min_plant_area_m2 / (m_per_px * m_per_px)
    keep = np.zeros(n, dtype=bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_px
    return keep[np.asarray(comp, dtype=np.intp)]



def resolution_bound(vegetation: np.ndarray, width: int, height: int) -> tuple[float, float]:
    """What a perfect segmentation at ``width`` x ``height`` could cover of a camera-resolution
    vegetation mask: the share of its pixels that a majority-downsampled mask covers when brought
    back nearest-neighbour, and when brought back from the bilinearly upsampled plant fraction
    (thresholded at 0.5, the analogue of :func:`~cropweed_ros.imageops.labels_from_probs`)."""
    h, w = vegetation.shape
    total = int(vegetation.sum())
    if total == 0:
        return math.nan, math.nan
    frac = cv2.resize(vegetation.astype(np.float32), (width, height), interpolation=cv2.INTER_AREA)
    near = cv2.resize((frac > 0.5).astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
    smooth = cv2.resize(frac, (w, h), interpolation=cv2.INTER_LINEAR) > 0.5
    return float((near & vegetation).sum()) / total, float((smooth & vegetation).sum()) / total


@dataclass(frozen=True)
class WeakPlant:
    """One weak-truth plant of a frame: its centroid (pixels; odometry metres when the frame had a
    pose, else NaN), leaf area, and the model's crop and weed pixels on it."""

    u: float
    v: float
    x: float
    y: float
    area_m2: float
    pixels: int
    crop_px: int
    weed_px: int

    @property
    def predicted(self) -> ClassId:
        """The model's label of the plant: soil when under half of it is predicted vegetation, else
        the majority of its crop and weed pixels (a tie is crop)."""
        if self.crop_px + self.weed_px < 0.5 * self.pixels:
            return ClassId.SOIL
        return ClassId.CROP if self.crop_px >= self.weed_px else ClassId.WEED


@dataclass(frozen=True)
class WeakFrame:
    """Per-frame pixel counts and plants (the model's labels compared with the weak truth)."""

    stamp: float
    vegetation_px: int
    vegetation_hit_px: int     # vegetation predicted crop or weed
    soil_px: int
    soil_fp_px: int            # soil predicted crop or weed
    phantom_weeds: int
    plants: tuple[WeakPlant, ...]
    placed: bool               # had a pose


@dataclass(frozen=True)
class PlantMap:
    """A frame's weak truth: vegetation and soil masks (H, W) bool, plant components (H, W) int32
    (0 = none, plant j-1 is component j), and per plant its centroid in pixels (``u``, ``v``) and
    in odometry metres (``x``, ``y``; NaN without a pose), leaf area (m^2) and pixel count."""

    vegetation: np.ndarray
    soil: np.ndarray
    components: np.ndarray
    u: np.ndarray
    v: np.ndarray
    x: np.ndarray
    y: np.ndarray
    area_m2: np.ndarray
    pixels: np.ndarray
    m_per_px: float


def plant_map(frame: Frame, mount: CameraMount, cfg: WeakTruthConfig | None = None,
              pose: Pose2D | None = None) -> PlantMap:
    """Vegetation, soil and the plants of ``frame`` placed with ``pose`` (default: the frame's)."""
    cfg = cfg or WeakTruthConfig()
    cam = frame.camera
    m_per_px = cam.ground_resolution(mount.height)
    veg = vegetation_mask(frame.image, m_per_px, cfg)
    margin = _px(cfg.soil_margin_m, m_per_px)
    near = cv2.dilate(veg.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin + 1,) * 2)) \
        if margin > 0 else veg.astype(np.uint8)
    n, comp, stats, cents = cv2.connectedComponentsWithStats(veg.astype(np.uint8), connectivity=8)
    us, vs = cents[1:, 0].astype(np.float64), cents[1:, 1].astype(np.float64)
    pose = pose or frame.pose
    if pose is not None and n > 1:
        bx, by = mount.pixel_to_base(cam, us, vs)
        xs, ys = pose.base_to_odom(bx, by)
    else:
        xs = ys = np.full(n - 1, math.nan)
    pixels = stats[1:, cv2.CC_STAT_AREA].astype(np.int64)
    px_area = (mount.height / cam.fx) * (mount.height / cam.fy)
    return PlantMap(veg, near == 0, comp.astype(np.int32), us, vs, np.asarray(xs, np.float64),
                    np.asarray(ys, np.float64), pixels * px_area, pixels, m_per_px)


def drive_rows(points: np.ndarray, weights: np.ndarray, poses: Sequence[Pose2D],
               cfg: WeakTruthConfig | None = None) -> tuple[np.ndarray, float, float]:
    """The row lines of a drive's placed plants (:func:`find_rows`): their lateral positions in the
    odometry frame, the drive's heading, and the robot's mean lateral position (rows relative to
    its path are ``rows - path``). No rows without plants or poses."""
    if len(points) == 0 or not poses:
        return np.zeros(0), 0.0, 0.0
    heading = _mean_heading(poses)
    rows = find_rows(points, weights, heading, cfg)
    path = float(lateral_offset(np.array([(p.x, p.y) for p in poses]), heading).mean())
    return rows, heading, path


def weak_frame(frame: Frame, labels: np.ndarray, mount: CameraMount, cfg: WeakTruthConfig | None = None,
               pose: Pose2D | None = None) -> WeakFrame:
    """Compare predicted ``labels`` (at the frame's camera size) with the frame's weak truth."""
    cfg = cfg or WeakTruthConfig()
    if labels.shape != frame.image.shape[:2]:
        raise InputError(f"labels {labels.shape} do not match the image {frame.image.shape[:2]}")
    pm = plant_map(frame, mount, cfg, pose)
    veg, soil, m_per_px = pm.vegetation, pm.soil, pm.m_per_px
    pred_veg = labels != ClassId.SOIL
    # phantom weeds: predicted weed components that lie mostly off vegetation
    min_px = cfg.min_plant_area_m2 / (m_per_px * m_per_px)
    n, comp, stats, _ = cv2.connectedComponentsWithStats((labels == ClassId.WEED).astype(np.uint8), connectivity=8)
    phantoms = 0
    if n > 1:
        on_veg = np.bincount(comp[veg], minlength=n)
        for i in range(1, n):
            area = int(stats[i, cv2.CC_STAT_AREA])
            if area >= min_px and on_veg[i] < cfg.phantom_max_vegetation * area:
                phantoms += 1
    # the plants, with the model's crop and weed pixels on each
    n = len(pm.pixels) + 1
    crop = np.bincount(pm.components[labels == ClassId.CROP], minlength=n)
    weed = np.bincount(pm.components[labels == ClassId.WEED], minlength=n)
    plants = tuple(WeakPlant(float(pm.u[j]), float(pm.v[j]), float(pm.x[j]), float(pm.y[j]), float(pm.area_m2[j]),
                             int(pm.pixels[j]), int(crop[j + 1]), int(weed[j + 1])) for j in range(n - 1))
    return WeakFrame(stamp=float(frame.stamp), vegetation_px=int(veg.sum()),
                     vegetation_hit_px=int((veg & pred_veg).sum()), soil_px=int(soil.sum()),
                     soil_fp_px=int((soil & pred_veg).sum()), phantom_weeds=phantoms,
                     plants=plants, placed=(pose or frame.pose) is not None)


def find_rows(points: np.ndarray, weights: np.ndarray, heading: float, cfg: WeakTruthConfig | None = None
              ) -> np.ndarray:
    """Lateral positions (metres, across ``heading``) of the row lines among plant ``points`` (N, 2)
    in odometry coordinates: the peaks of their area-weighted lateral histogram."""
    cfg = cfg or WeakTruthConfig()
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if len(pts) == 0:
        return np.zeros(0)
    lat = lateral_offset(pts, heading)
    lo, hi = lat.min() - 3 * cfg.row_smooth_m, lat.max() + 3 * cfg.row_smooth_m
    nb = max(1, int(math.ceil((hi - lo) / cfg.row_bin_m)))
    hist, edges = np.histogram(lat, bins=nb, range=(lo, lo + nb * cfg.row_bin_m), weights=w)
    sigma = cfg.row_smooth_m / cfg.row_bin_m
    r = int(math.ceil(3 * sigma))
    kern = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    smooth = np.convolve(hist, kern / kern.sum(), mode="same")
    centres = 0.5 * (edges[:-1] + edges[1:])
    if smooth.max() <= 0:
        return np.zeros(0)
    # greedy peak picking: tallest first, then others far enough from the chosen ones
    order = np.argsort(-smooth)
    rows: list[float] = []
    for i in order:
        if smooth[i] < cfg.row_min_share * smooth[order[0]]:
            break
        left = smooth[i - 1] if i > 0 else -np.inf
        right = smooth[i + 1] if i + 1 < len(smooth) else -np.inf
        if smooth[i] < left or smooth[i] < right:
            continue
        if all(abs(centres[i] - c) >= cfg.row_min_spacing_m for c in rows):
            rows.append(float(centres[i]))
    return np.array(sorted(rows))


def lattice_spacing(along: np.ndarray, weights: np.ndarray, cfg: WeakTruthConfig | None = None) -> float:
    """The crop spacing (m) of one row's plants at positions ``along`` (m, along the row): the
    largest spacing whose area-weighted periodogram reaches 85 % of its maximum (a lattice of
    spacing d aligns perfectly at d/2 too, not at 2d). NaN with fewer than 4 plants."""
    cfg = cfg or WeakTruthConfig()
    s = np.asarray(along, np.float64)
    w = np.asarray(weights, np.float64)
    if len(s) < 4:
        return math.nan
    ds = np.arange(cfg.lattice_spacing_m[0], cfg.lattice_spacing_m[1] + 1e-9, 0.002)
    z = np.exp(2j * np.pi * s[None, :] / ds[:, None]) @ w
    power = np.abs(z) / max(w.sum(), 1e-12)
    good = np.flatnonzero(power >= 0.85 * power.max())
    return float(ds[good[-1]])


def lattice_classes(along: np.ndarray, weights: np.ndarray, cfg: WeakTruthConfig | None = None
                    ) -> tuple[np.ndarray, float]:
    """Per row plant: CROP on the crop lattice, WEED between its nodes (an intra-row weed), SOIL for
    "not sure" (a weak local lattice, or between crop and weed tolerance), or 255 where the lattice
    cannot tell (fewer than 4 row plants, or fewer than 2 neighbours); and the spacing. The lattice
    phase is taken locally (row plants within ``lattice_window_m``, the plant itself left out), so
    sowing irregularity and odometry drift over a long drive do not matter."""
    cfg = cfg or WeakTruthConfig()
    s = np.asarray(along, np.float64)
    w = np.asarray(weights, np.float64)
    out = np.full(len(s), 255, np.uint8)
    d = lattice_spacing(s, w, cfg)
    if math.isnan(d):
        return out, d
    e = w * np.exp(2j * np.pi * s / d)
    for i in range(len(s)):
        near = (np.abs(s - s[i]) <= cfg.lattice_window_m)
        near[i] = False
        if near.sum() < 2:
            continue
        z = e[near].sum()
        out[i] = ClassId.SOIL
        if abs(z) / max(w[near].sum(), 1e-12) < cfg.lattice_min_coherence:
            continue
        off = (s[i] / d - np.angle(z) / (2 * np.pi) + 0.5) % 1.0 - 0.5
        if abs(off) <= cfg.lattice_crop:
            out[i] = ClassId.CROP
        elif abs(off) >= cfg.lattice_weed:
            out[i] = ClassId.WEED
    return out, d


def lateral_offset(points: np.ndarray, heading: float) -> np.ndarray:
    """Signed distance of points (N, 2) to the line through the origin along ``heading`` (left +)."""
    return -math.sin(heading) * points[:, 0] + math.cos(heading) * points[:, 1]


def row_side(lateral_m: float) -> str:
    """A row line's offset from the robot's path in words: base_link's y is left, so +0.236 is
    ``0.236 m left of the robot's path`` and -0.058 ``0.058 m right of ...``."""
    if abs(lateral_m) < 0.0005:
        return "on the robot's path"
    return f"{abs(lateral_m):.3f} m {'left' if lateral_m > 0 else 'right'} of the robot's path"


def _mean_heading(poses: Sequence[Pose2D]) -> float:
    """The drive's heading: the circular mean of the poses' yaw (the row lines are parallel to it)."""
    a = np.array([p.yaw for p in poses])
    return math.atan2(float(np.sin(a).mean()), float(np.cos(a).mean()))


@dataclass(frozen=True)
class WeakTruthResult:
    """Weak-truth metrics of a model over a drive (fractions in [0, 1], NaN when undefined)."""

    frames: int
    placed_frames: int
    vegetation_recall: float
    soil_fp_rate: float
    phantom_weeds: int
    row_plants: int
    row_plants_crop: int
    off_row_plants: int
    off_row_plants_weed: int
    rows_lateral_m: tuple[float, ...]     # row lines from the robot's mean path, + left, - right (base_link y)
    config: WeakTruthConfig = field(default_factory=WeakTruthConfig)

    @property
    def phantom_weeds_per_frame(self) -> float:
        return self.phantom_weeds / self.frames if self.frames else math.nan

    @property
    def row_crop_share(self) -> float:
        return self.row_plants_crop / self.row_plants if self.row_plants else math.nan

    @property
    def off_row_weed_share(self) -> float:
        return self.off_row_plants_weed / self.off_row_plants if self.off_row_plants else math.nan

    def to_dict(self) -> dict[str, Any]:
        import dataclasses
        return {"truth": WEAK_TRUTH, "frames": self.frames, "placed_frames": self.placed_frames,
                "vegetation_recall": self.vegetation_recall, "soil_fp_rate": self.soil_fp_rate,
                "phantom_weeds": self.phantom_weeds, "phantom_weeds_per_frame": self.phantom_weeds_per_frame,
                "row_plants": self.row_plants, "row_plants_crop": self.row_plants_crop,
                "row_crop_share": self.row_crop_share, "off_row_plants": self.off_row_plants,
                "off_row_plants_weed": self.off_row_plants_weed, "off_row_weed_share": self.off_row_weed_share,
                "rows_lateral_m": list(self.rows_lateral_m), "config": dataclasses.asdict(self.config)}

    def lines(self) -> list[str]:
        """A short human summary, every line marked weak truth."""
        def pct(v: float) -> str:
            return "n/a" if math.isnan(v) else f"{100 * v:.1f} %"
        rows = ", ".join(row_side(r) for r in self.rows_lateral_m) or "none found"
        return [
            f"WEAK TRUTH (NDVI vegetation, rows from odometry), {self.frames} frames "
            f"({self.placed_frames} with a pose); row lines {rows}",
            f"  vegetation recall      {pct(self.vegetation_recall)}",
            f"  soil false positives   {pct(self.soil_fp_rate)} of soil pixels",
            f"  phantom weeds          {self.phantom_weeds} ({self.phantom_weeds_per_frame:.2f} per frame)",
            f"  row plants -> crop     {pct(self.row_crop_share)} ({self.row_plants_crop}/{self.row_plants})",
            f"  off-row plants -> weed {pct(self.off_row_weed_share)} ({self.off_row_plants_weed}/"
            f"{self.off_row_plants})",
        ]


class WeakTruthMetric:
    """Accumulates :class:`WeakFrame` s of one drive; rows are found over all of them at the end."""

    def __init__(self, mount: CameraMount, cfg: WeakTruthConfig | None = None) -> None:
        self.mount = mount
        self.cfg = cfg or WeakTruthConfig()
        self.frames: list[WeakFrame] = []
        self.poses: list[Pose2D] = []

    def update(self, frame: Frame, labels: np.ndarray, pose: Pose2D | None = None) -> WeakFrame:
        pose = pose or frame.pose
        wf = weak_frame(frame, labels, self.mount, self.cfg, pose)
        self.frames.append(wf)
        if pose is not None:
            self.poses.append(pose)
        return wf

    def extend(self, items: Iterable[tuple[Frame, np.ndarray]]) -> None:
        for frame, labels in items:
            self.update(frame, labels)

    def result(self) -> WeakTruthResult:
        fr = self.frames
        veg = sum(f.vegetation_px for f in fr)
        soil = sum(f.soil_px for f in fr)
        placed = [p for f in fr if f.placed for p in f.plants]
        pts = np.array([(p.x, p.y) for p in placed]).reshape(-1, 2)
        rows, heading, path = drive_rows(pts, np.array([p.area_m2 for p in placed]), self.poses, self.cfg)
        lat = lateral_offset(pts, heading)
        on_row = [bool(len(rows)) and float(np.min(np.abs(rows - v))) <= self.cfg.row_band_m for v in lat]
        rows = rows - path  # reported relative to the robot's mean path (base_link), left positive
        row = [p for p, r in zip(placed, on_row, strict=True) if r]
        off = [p for p, r in zip(placed, on_row, strict=True) if not r]
        return WeakTruthResult(
            frames=len(fr), placed_frames=sum(f.placed for f in fr),
            vegetation_recall=sum(f.vegetation_hit_px for f in fr) / veg if veg else math.nan,
            soil_fp_rate=sum(f.soil_fp_px for f in fr) / soil if soil else math.nan,
            phantom_weeds=sum(f.phantom_weeds for f in fr),
            row_plants=len(row), row_plants_crop=sum(p.predicted == ClassId.CROP for p in row),
            off_row_plants=len(off), off_row_plants_weed=sum(p.predicted == ClassId.WEED for p in off),
            rows_lateral_m=tuple(float(r) for r in rows), config=self.cfg)
