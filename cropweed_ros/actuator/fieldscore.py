"""Field score: what a stamping drive did to the simulated field, judged by the true plant positions.

A drive is a list of :class:`~cropweed_ros.actuator.scheduler.Trigger` (from the offline pipeline +
scheduler, from oracle targets, or from the real nodes over DDS). Each stamp lands where the tool
really is at ``impact_time`` (the simulator's true pose, not odometry): the tool centre at
``(tool_x, lateral)`` in base_link, a disc of ``tool_radius``. Scoring:

* a weed is destroyed when a stamp covers its centre;
* a crop is hit when a stamp covers its centre (the stem, where a stamp kills it);
* a stamp covering no plant centre is a stamp on bare soil.

Weeds count when their centre was in some camera image ("in view"); ``in_reach`` further requires
that the tool's lateral range passed over the centre. Per-size bins use the true leaf area.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..types import ClassId, Pose2D
from .scheduler import Scheduler, SchedulerConfig, Target, TargetLike, Trigger, base_to_odom, odom_to_base

__all__ = ["SIZE_BINS_CM2", "Stamp", "BinScore", "FieldScore", "DriveData", "TargetBatch", "run_schedule",
           "land_stamps", "score_drive", "oracle_batches", "pipeline_batches", "drive_for", "format_table",
           "plot_drive"]

#: upper edges (cm^2) of the weed size bins; the last bin is open
SIZE_BINS_CM2: tuple[float, ...] = (2.0, 5.0, 15.0)


@dataclass(frozen=True)
class Stamp:
    """Where one trigger's stamp landed (odom frame) and which plant centres it covered."""

    trigger: Trigger
    x: float
    y: float
    weeds: tuple[int, ...]
    crops: tuple[int, ...]

    @property
    def on_soil(self) -> bool:
        return not self.weeds and not self.crops


@dataclass(frozen=True)
class BinScore:
    """Weeds of one size bin: in view, within the tool's reach, destroyed."""

    label: str
    weeds: int
    in_reach: int
    destroyed: int


@dataclass(frozen=True)
class FieldScore:
    """The score of one drive (see the module docstring)."""

    name: str
    weeds: int
    weeds_in_reach: int
    destroyed: int
    crops: int
    crops_hit: int
    stamps: int
    on_soil: int
    stamped_twice: int          # weeds covered by more than one stamp
    bins: tuple[BinScore, ...]
    counters: dict[str, int]

    @property
    def destroyed_rate(self) -> float:
        """Destroyed / weeds in reach (1.0 when none were in reach)."""
        return self.destroyed / self.weeds_in_reach if self.weeds_in_reach else 1.0

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["destroyed_rate"] = round(self.destroyed_rate, 4)
        return d


@dataclass(frozen=True)
class TargetBatch:
    """Targets that reach the scheduler at ``available`` (odometry clock), e.g. one frame's."""

    available: float
    targets: tuple[TargetLike, ...]


@dataclass(frozen=True)
class DriveData:
    """The ground truth a score needs: plants around the drive, the camera footprints (odom frame,
    (N, 4, 2)), the true pose function, and the odometry the scheduler and pipeline get."""

    plants: tuple[Any, ...]                 # sim.field.Plant
    footprints: np.ndarray
    true_pose: Callable[[float], Pose2D]
    odometry: tuple[Pose2D, ...]
    frame_stamps: tuple[float, ...]


# ------------------------------------------------------------------------------------ scheduling
def run_schedule(batches: Iterable[TargetBatch], odometry: Sequence[Pose2D], scheduler: Scheduler
                 ) -> list[Trigger]:
    """Feed odometry in order; before each pose, every batch available by its stamp (as the node
    receives them over DDS). Returns every trigger, in firing order."""
    pending = sorted(batches, key=lambda b: b.available)
    out: list[Trigger] = []
    i = 0
    for pose in odometry:
        while i < len(pending) and pending[i].available <= pose.stamp:
            scheduler.update_targets(pending[i].targets)
            i += 1
        out.extend(scheduler.add_odometry(pose))
    return out


def oracle_batches(drive: DriveData, latency: float = 0.0, safety_m: float | None = None,
                   tool_radius: float = SchedulerConfig.tool_radius) -> list[TargetBatch]:
    """Perfect targets: per frame, the true weeds whose centre is in its image, at stamp + latency.
    Weeds whose stamp would cover a crop centre (closer than ``safety_m``, default tool radius +
    5 mm) are withheld, as the pipeline withholds weeds near crops."""
    safety = tool_radius + 0.005 if safety_m is None else safety_m
    crops = np.array([(p.x, p.y) for p in drive.plants if p.cls == ClassId.CROP]).reshape(-1, 2)
    out = []
    for stamp, fp in zip(drive.frame_stamps, drive.footprints, strict=True):
        ts = []
        for p in drive.plants:
            if p.cls != ClassId.WEED or not _inside(fp, p.x, p.y):
                continue
            if len(crops) and float(np.min(np.hypot(crops[:, 0] - p.x, crops[:, 1] - p.y))) < safety:
                continue
            ts.append(Target(p.id, p.x, p.y, stamp))
        out.append(TargetBatch(stamp + latency, tuple(ts)))
    return out


def pipeline_batches(frames: Iterable[Any], odometry: Sequence[Pose2D], pipe: Any, latency: float
                     ) -> Iterator[TargetBatch]:
    """The node's targets: ``pipeline.lockstep`` over ``frames``, each result at stamp + latency."""
    from ..pipeline.lockstep import lockstep

    for frame, result in lockstep(frames, odometry, pipe):
        yield TargetBatch(frame.stamp + latency, tuple(result.targets))


# ------------------------------------------------------------------------------------ scoring
def land_stamps(triggers: Sequence[Trigger], drive: DriveData, cfg: SchedulerConfig) -> list[Stamp]:
    """Where each stamp really landed (true pose at impact) and which plant centres it covered."""
    xy = np.array([(p.x, p.y) for p in drive.plants]).reshape(-1, 2)
    is_weed = np.array([p.cls == ClassId.WEED for p in drive.plants], dtype=bool)
    ids = np.array([p.id for p in drive.plants], dtype=np.int64)
    out = []
    for t in triggers:
        pose = drive.true_pose(t.impact_time)
        lx, ly = base_to_odom(pose, cfg.tool_x, t.lateral)
        hit = np.hypot(xy[:, 0] - lx, xy[:, 1] - ly) <= cfg.tool_radius if len(xy) else np.zeros(0, bool)
        out.append(Stamp(t, lx, ly, tuple(int(i) for i in ids[hit & is_weed]),
                         tuple(int(i) for i in ids[hit & ~is_weed])))
    return out


def _inside(poly: np.ndarray, x: float, y: float) -> bool:
    """Point in a convex polygon (4, 2), either orientation."""
    sign = 0.0
    for k in range(len(poly)):
        ax, ay = poly[k]
        bx, by = poly[(k + 1) % len(poly)]
        cross = (bx - ax) * (y - ay) - (by - ay) * (x - ax)
        if cross != 0:
            if sign == 0:
                sign = cross
            elif (cross > 0) != (sign > 0):
                return False
    return True


def _in_reach(poses: Sequence[Pose2D], cfg: SchedulerConfig, x: float, y: float) -> bool:
    """Whether the tool's lateral range passed over (x, y) on the true drive (``poses``)."""
    prev: tuple[float, float] | None = None
    for pose in poses:
        bx, by = odom_to_base(pose, x, y)
        d, lat = bx - cfg.tool_x, by - cfg.tool_y
        if prev is not None and prev[0] > 0 >= d:
            k = prev[0] / (prev[0] - d) if prev[0] != d else 0.0
            if abs(prev[1] + k * (lat - prev[1])) <= cfg.tool_reach + cfg.tool_radius:
                return True
        prev = (d, lat)
    return False


def _bin_label(k: int) -> str:
    e = SIZE_BINS_CM2
    if k == 0:
        return f"< {e[0]:g} cm2"
    if k == len(e):
        return f">= {e[-1]:g} cm2"
    return f"{e[k - 1]:g}-{e[k]:g} cm2"


def score_drive(name: str, triggers: Sequence[Trigger], drive: DriveData, cfg: SchedulerConfig,
                counters: dict[str, int] | None = None) -> tuple[FieldScore, list[Stamp]]:
    """Score ``triggers`` against the true plants of ``drive``; returns the score and the stamps."""
    if len(drive.footprints) != len(drive.frame_stamps):
        raise InputError(f"drive has {len(drive.footprints)} footprints but {len(drive.frame_stamps)} frames")
    stamps = land_stamps(triggers, drive, cfg)
    covered: dict[int, int] = {}
    for s in stamps:
        for w in s.weeds:
            covered[w] = covered.get(w, 0) + 1
    crop_hits = {c for s in stamps for c in s.crops}

    def seen(p: Any) -> bool:
        return any(_inside(fp, p.x, p.y) for fp in drive.footprints)

    weeds = [p for p in drive.plants if p.cls == ClassId.WEED and seen(p)]
    crops = [p for p in drive.plants if p.cls == ClassId.CROP and seen(p)]
    poses = [drive.true_pose(p.stamp) for p in drive.odometry]
    reach = {p.id for p in weeds if _in_reach(poses, cfg, p.x, p.y)}
    n_bins = len(SIZE_BINS_CM2) + 1
    per: list[list[int]] = [[0, 0, 0] for _ in range(n_bins)]
    for p in weeds:
        k = int(np.searchsorted(SIZE_BINS_CM2, p.area * 1e4, side="right"))
        per[k][0] += 1
        per[k][1] += p.id in reach
        per[k][2] += p.id in covered
    bins = tuple(BinScore(_bin_label(k), *per[k]) for k in range(n_bins))
    score = FieldScore(
        name=name, weeds=len(weeds), weeds_in_reach=len(reach),
        destroyed=sum(p.id in covered for p in weeds), crops=len(crops),
        crops_hit=len(crop_hits), stamps=len(stamps), on_soil=sum(s.on_soil for s in stamps),
        stamped_twice=sum(n > 1 for n in covered.values()), bins=bins, counters=dict(counters or {}))
    return score, stamps


def drive_for(sim: Any, n_frames: int, cfg: SchedulerConfig, tail_s: float | None = None) -> DriveData:
    """Ground truth of a drive of ``n_frames`` camera frames of ``sim`` (a Simulator), with odometry
    long enough for the tool to pass the last image (``tail_s`` after it; default from the geometry)."""
    if n_frames < 1:
        raise InputError(f"a drive needs at least one frame, got {n_frames}")
    stamps = tuple(sim.stamp(i) for i in range(n_frames))
    fps = np.stack([sim.footprint(i) for i in range(n_frames)])
    if tail_s is None:
        rb = sim.config.robot
        along = float(np.ptp(fps[0][:, 0]))
        slow = rb.speed * (1.0 - rb.speed_variation)
        tail_s = (cfg.tool_offset_x + along / 2 + cfg.tool_radius + 0.05) / slow + cfg.actuation_delay + 0.2
    odometry = tuple(sim.odometry(stamps[-1] + tail_s))
    x_max = float(fps[:, :, 0].max()) + 0.1
    plants = tuple(sim.plants_until(x_max))
    return DriveData(plants, fps, sim.true_pose, odometry, stamps)


def format_table(scores: Sequence[FieldScore]) -> str:
    """The per-drive and per-size-bin table that ``cropweed fieldtest`` prints."""
    head = (f"{'drive':<24} {'weeds':>6} {'reach':>6} {'destroyed':>9} {'rate':>6} {'crops':>6} "
            f"{'crop hits':>9} {'stamps':>6} {'soil':>5} {'twice':>5}")
    lines = [head, "-" * len(head)]
    for s in scores:
        lines.append(f"{s.name:<24} {s.weeds:>6} {s.weeds_in_reach:>6} {s.destroyed:>9} "
                     f"{s.destroyed_rate:>6.1%} {s.crops:>6} {s.crops_hit:>9} {s.stamps:>6} {s.on_soil:>5} "
                     f"{s.stamped_twice:>5}")
        for b in s.bins:
            rate = f"{b.destroyed / b.in_reach:.1%}" if b.in_reach else "-"
            lines.append(f"  {b.label:<22} {b.weeds:>6} {b.in_reach:>6} {b.destroyed:>9} {rate:>6}")
    return "\n".join(lines)


def plot_drive(score: FieldScore, stamps: Sequence[Stamp], drive: DriveData, cfg: SchedulerConfig,
               path: str | Path) -> Path:
    """A top view of the drive: camera footprints, tool band, crops, weeds (destroyed or not), stamps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon

    path = Path(path)
    fps = drive.footprints
    x0, x1 = float(fps[:, :, 0].min()) - 0.05, float(fps[:, :, 0].max()) + 0.05
    y0, y1 = float(fps[:, :, 1].min()) - 0.05, float(fps[:, :, 1].max()) + 0.05
    width = min(max(6.0, (x1 - x0) * 6.0), 40.0)
    fig, ax = plt.subplots(figsize=(width, max(2.5, width * (y1 - y0) / (x1 - x0) + 1.0)))
    for fp in fps:
        ax.add_patch(Polygon(fp, closed=True, fill=False, ec="0.8", lw=0.5))
    ts = np.array([p.stamp for p in drive.odometry])
    tool = np.array([base_to_odom(drive.true_pose(t), cfg.tool_x, cfg.tool_y) for t in ts])
    ax.plot(tool[:, 0], tool[:, 1], "-", c="0.5", lw=0.8, label="tool centre path")
    hi = np.array([base_to_odom(drive.true_pose(t), cfg.tool_x, cfg.tool_y + cfg.tool_reach) for t in ts])
    lo = np.array([base_to_odom(drive.true_pose(t), cfg.tool_x, cfg.tool_y - cfg.tool_reach) for t in ts])
    ax.plot(hi[:, 0], hi[:, 1], ":", c="0.6", lw=0.6)
    ax.plot(lo[:, 0], lo[:, 1], ":", c="0.6", lw=0.6)
    destroyed = {w for s in stamps for w in s.weeds}
    for p in drive.plants:
        if not (x0 <= p.x <= x1 and y0 <= p.y <= y1):
            continue
        r = math.sqrt(p.area / math.pi)
        if p.cls == ClassId.CROP:
            ax.add_patch(Circle((p.x, p.y), r, color=(0.1, 0.7, 0.1), alpha=0.6, lw=0))
        else:
            ax.add_patch(Circle((p.x, p.y), r, fc=(0.9, 0.1, 0.1) if p.id in destroyed else "none",
                                ec=(0.9, 0.1, 0.1), alpha=0.8, lw=0.8))
    for s in stamps:
        colour = "m" if s.crops else ("0.4" if s.on_soil else "k")
        ax.add_patch(Circle((s.x, s.y), cfg.tool_radius, fill=False, ec=colour, lw=1.0))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x along the row (odom, m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{score.name}: {score.destroyed}/{score.weeds_in_reach} weeds in reach destroyed, "
                 f"{score.crops_hit} crops hit, {score.on_soil}/{score.stamps} stamps on soil\n"
                 "(red filled: destroyed, hollow: missed; black: stamp, magenta: crop hit, grey: soil)",
                 fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
