"""Reference actuator scheduler: weed targets (odom frame) + odometry -> one stamp per weed.

The stamping tool sits ``tool_offset_x`` behind the camera and ``tool_offset_y`` left of it; its
footprint is a disc of ``tool_radius``. The stamp can be placed anywhere within ``tool_reach``
across the driving direction around that point (a stamp on a lateral axis or a bar of stamps;
``tool_reach`` 0 = one fixed stamp). Firing takes ``actuation_delay`` seconds from the command to
the impact.

The scheduler runs on the odometry clock: every odometry pose is one planning step at its stamp.
For each pending target it predicts, from the current velocity, when the tool centre will be over
the target (``impact_time``) and commands the stamp at ``fire_time = impact_time - delay``; a
command is issued when ``fire_time`` falls before the next step (``lookahead``). Rules:

* exactly once: a fired id never fires again, and a new id within ``tool_radius`` of an
  already-fired target is a duplicate (the stamp already covered it);
* late: a target whose fire time has passed by more than ``late_tolerance`` (metres of overshoot)
  is missed, never fired backwards;
* stop / reverse: nothing fires below ``min_speed`` forward; a missed target that comes ahead of
  the tool again (the robot reversed past it) fires when the robot passes forward over it;
* an odometry discontinuity (time backwards, jump) forgets every target (their odom positions no
  longer hold).
"""
from __future__ import annotations

import dataclasses
import enum
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import ClassVar, Protocol

from ..errors import ConfigError, InputError
from ..pipeline.odometry import OdometryBuffer
from ..types import Pose2D

__all__ = ["MAX_FORGOTTEN_IDS", "odom_to_base", "base_to_odom", "SchedulerConfig", "TargetLike", "Target",
           "TargetStatus", "Trigger", "SchedulerCounters", "Scheduler"]

#: how many forgotten target ids are remembered (a returning id is then ignored, not re-fired)
MAX_FORGOTTEN_IDS = 100_000


def odom_to_base(pose: Pose2D, x: float, y: float) -> tuple[float, float]:
    """A point of the odometry frame in base_link at ``pose`` (scalar :meth:`Pose2D.odom_to_base`)."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    dx, dy = x - pose.x, y - pose.y
    return c * dx + s * dy, -s * dx + c * dy


def base_to_odom(pose: Pose2D, x: float, y: float) -> tuple[float, float]:
    """A point of base_link at ``pose`` in the odometry frame (scalar :meth:`Pose2D.base_to_odom`)."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    return pose.x + c * x - s * y, pose.y + s * x + c * y


@dataclass(frozen=True)
class SchedulerConfig:
    """Tool geometry and timing (metres, seconds). ``camera_x``/``camera_y``: the camera's optical
    centre in base_link, as the segmenter's ``camera_x``/``camera_y``."""

    camera_x: float = 0.0
    camera_y: float = 0.0
    tool_offset_x: float = 0.40     # tool centre behind the camera along the driving direction
    tool_offset_y: float = 0.0      # tool centre left of the camera
    tool_radius: float = 0.015      # radius of the stamp's footprint
    tool_reach: float = 0.25        # lateral positioning range (+-) around tool_offset_y
    actuation_delay: float = 0.10   # command -> impact
    lookahead: float = 0.06         # plan commands due before the next step (> one odometry period)
    late_tolerance: float = 0.005   # a late command overshooting by at most this (m) still fires
    min_speed: float = 0.02         # no firing below this forward speed (stopped, reversing)
    forget_distance: float = 1.0    # targets this far behind the tool are forgotten
    odom_max_gap_s: float = 1.0     # odometry discontinuity checks (see OdometryBuffer)
    odom_max_jump_m: float = 0.25

    #: (low, high) of every field, used by the config check and the node's parameter descriptors
    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "camera_x": (-10.0, 10.0), "camera_y": (-10.0, 10.0), "tool_offset_x": (0.0, 10.0),
        "tool_offset_y": (-5.0, 5.0), "tool_radius": (0.001, 0.5), "tool_reach": (0.0, 5.0),
        "actuation_delay": (0.0, 5.0), "lookahead": (0.0, 2.0), "late_tolerance": (0.0, 0.5),
        "min_speed": (0.0, 5.0), "forget_distance": (0.01, 100.0), "odom_max_gap_s": (0.0, 60.0),
        "odom_max_jump_m": (0.0, 100.0),
    }

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            val = getattr(self, f.name)
            lo, hi = self.RANGES[f.name]
            if not (isinstance(val, (int, float)) and math.isfinite(val) and lo <= val <= hi):
                raise ConfigError(f"scheduler: {f.name} = {val!r} outside [{lo}, {hi}]")

    @property
    def tool_x(self) -> float:
        """Tool centre forward of base_link (m)."""
        return self.camera_x - self.tool_offset_x

    @property
    def tool_y(self) -> float:
        """Tool centre (middle of its lateral range) left of base_link (m)."""
        return self.camera_y + self.tool_offset_y


class TargetLike(Protocol):
    """What the scheduler reads from a target (a :class:`~cropweed_ros.pipeline.WeedTarget` fits)."""

    @property
    def id(self) -> int: ...
    @property
    def x(self) -> float: ...
    @property
    def y(self) -> float: ...
    @property
    def stamp(self) -> float: ...


@dataclass(frozen=True)
class Target:
    """A weed target as the stamper receives it: stable ``id``, odom position, stamp of its image."""

    id: int
    x: float
    y: float
    stamp: float
    near_crop: bool = False


class TargetStatus(enum.Enum):
    PENDING = "pending"
    MISSED = "missed"          # passed without a stamp (late or out of reach); fires if passed again
    FIRED = "fired"
    DUPLICATE = "duplicate"    # within tool_radius of a fired target


@dataclass(frozen=True)
class Trigger:
    """One stamp command. ``fire_time``: when to command the actuator (odometry clock);
    ``impact_time`` = fire_time + actuation_delay, when the tool centre is over the target;
    ``lateral``: where the stamp must be across the robot at impact (base_link y, m);
    ``x``/``y``: the target in the odometry frame; ``planned_at``: the odometry stamp of the plan."""

    id: int
    fire_time: float
    impact_time: float
    x: float
    y: float
    lateral: float
    planned_at: float

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), separators=(",", ":"))

    @staticmethod
    def from_json(text: str) -> Trigger:
        try:
            d = json.loads(text)
            return Trigger(int(d["id"]), float(d["fire_time"]), float(d["impact_time"]), float(d["x"]),
                           float(d["y"]), float(d["lateral"]), float(d["planned_at"]))
        except (ValueError, KeyError, TypeError) as err:
            raise InputError(f"not a trigger message: {text[:80]!r} ({err})") from err


@dataclass
class SchedulerCounters:
    """What the scheduler did (targets count distinct ids)."""

    odometry: int = 0
    targets: int = 0
    fired: int = 0
    duplicates: int = 0
    late: int = 0             # targets missed because they came (or were due) too late
    out_of_reach: int = 0     # targets whose lateral position the tool cannot reach
    refired_after_reverse: int = 0  # missed targets stamped on a later forward pass
    forgotten_unfired: int = 0
    resets: int = 0

    def as_dict(self) -> dict[str, int]:
        return dataclasses.asdict(self)


@dataclass
class _Entry:
    id: int
    x: float
    y: float
    stamp: float
    status: TargetStatus = TargetStatus.PENDING
    reasons: set[str] = field(default_factory=set)


class Scheduler:
    """Plans one stamp per weed target; see the module docstring. Not thread-safe."""

    def __init__(self, cfg: SchedulerConfig | None = None) -> None:
        self.cfg = cfg or SchedulerConfig()
        self.counters = SchedulerCounters()
        self._entries: dict[int, _Entry] = {}
        self._fired: list[tuple[float, float]] = []
        self._done: dict[int, TargetStatus] = {}  # forgotten ids -> final status (bounded, oldest out)
        self._odom = OdometryBuffer(max_age_s=2.0, max_gap_s=self.cfg.odom_max_gap_s,
                                    max_jump_m=self.cfg.odom_max_jump_m, max_len=64)
        self._prev: Pose2D | None = None
        self._pose: Pose2D | None = None

    # ------------------------------------------------------------------------------ state
    @property
    def pose(self) -> Pose2D | None:
        """The latest odometry pose."""
        return self._pose

    def status(self, target_id: int) -> TargetStatus | None:
        e = self._entries.get(target_id)
        return self._done.get(target_id) if e is None else e.status

    @property
    def pending(self) -> int:
        """Targets still waiting for the tool (pending or missed-but-rearmable)."""
        return sum(e.status in (TargetStatus.PENDING, TargetStatus.MISSED) for e in self._entries.values())

    def reset(self) -> None:
        """Forget every target and fired stamp (an odometry discontinuity)."""
        self._entries.clear()
        self._fired.clear()
        self._done.clear()
        self._prev = None
        self.counters.resets += 1

    # ------------------------------------------------------------------------------ input
    def update_targets(self, targets: Iterable[TargetLike]) -> None:
        """New or refined targets (odometry frame). A known id updates its position until it fires."""
        r2 = self.cfg.tool_radius ** 2
        for t in targets:
            tid, x, y = int(t.id), float(t.x), float(t.y)
            if not (math.isfinite(x) and math.isfinite(y)):
                raise InputError(f"target {tid} has a non-finite position ({x}, {y})")
            if tid in self._done:
                continue  # forgotten far behind the tool: never fire backwards
            e = self._entries.get(tid)
            if e is not None:
                if e.status in (TargetStatus.PENDING, TargetStatus.MISSED):
                    e.x, e.y, e.stamp = x, y, float(t.stamp)
                continue
            self.counters.targets += 1
            e = _Entry(tid, x, y, float(t.stamp))
            if any((x - fx) ** 2 + (y - fy) ** 2 <= r2 for fx, fy in self._fired):
                e.status = TargetStatus.DUPLICATE
                self.counters.duplicates += 1
            self._entries[tid] = e

    def add_odometry(self, pose: Pose2D) -> list[Trigger]:
        """One planning step at ``pose.stamp``; returns the stamps to command now."""
        event = self._odom.add(pose)
        self.counters.odometry += 1
        if event is not None:
            self.reset()
        self._prev, self._pose = self._pose if event is None else None, pose
        return self._plan(pose)

    # ------------------------------------------------------------------------------ planning
    def velocity(self) -> tuple[float, float]:
        """Current (forward, left) speed in base_link: the odometry twist, or the last two poses'
        displacement when the twist is zero (odometry without twist)."""
        p = self._pose
        if p is None:
            return 0.0, 0.0
        if p.vx != 0.0 or p.vy != 0.0:
            return p.vx, p.vy
        q = self._prev
        if q is None or p.stamp <= q.stamp:
            return 0.0, 0.0
        dt = p.stamp - q.stamp
        fwd, left = odom_to_base(q, p.x, p.y)  # displacement in the previous base frame
        return fwd / dt, left / dt

    def _plan(self, pose: Pose2D) -> list[Trigger]:
        cfg = self.cfg
        now = pose.stamp
        v, vy = self.velocity()
        tx, ty = cfg.tool_x, cfg.tool_y
        r2 = cfg.tool_radius ** 2
        out: list[Trigger] = []
        for e in list(self._entries.values()):
            bx, by = odom_to_base(pose, e.x, e.y)
            d = bx - tx  # how far the target lies ahead of the tool centre
            if d < -cfg.forget_distance:
                final = e.status
                if e.status in (TargetStatus.PENDING, TargetStatus.MISSED):
                    self.counters.forgotten_unfired += 1
                    final = TargetStatus.MISSED
                del self._entries[e.id]
                self._done[e.id] = final
                if len(self._done) > MAX_FORGOTTEN_IDS:
                    del self._done[next(iter(self._done))]
                continue
            if e.status not in (TargetStatus.PENDING, TargetStatus.MISSED) or v < max(cfg.min_speed, 1e-6):
                continue  # done, or stopped / reversing: never fire now
            impact = now + d / v
            fire = impact - cfg.actuation_delay
            if fire > now + cfg.lookahead:
                continue  # not due yet (a missed target ahead again is simply pending)
            if fire < now:
                if (now - fire) * v > cfg.late_tolerance:
                    self._miss(e, "late")
                    continue
                fire, impact = now, now + cfg.actuation_delay
            lateral = by - vy * (impact - now)
            if abs(lateral - ty) > cfg.tool_reach + cfg.tool_radius:
                self._miss(e, "out_of_reach")
                continue
            if any((e.x - fx) ** 2 + (e.y - fy) ** 2 <= r2 for fx, fy in self._fired):
                e.status = TargetStatus.DUPLICATE
                self.counters.duplicates += 1
                continue
            lateral = min(max(lateral, ty - cfg.tool_reach), ty + cfg.tool_reach)
            if e.status is TargetStatus.MISSED:
                self.counters.refired_after_reverse += 1
            e.status = TargetStatus.FIRED
            self._fired.append((e.x, e.y))
            self.counters.fired += 1
            out.append(Trigger(e.id, fire, impact, e.x, e.y, lateral, now))
        self._prune_fired(pose)
        return out

    def _miss(self, e: _Entry, reason: str) -> None:
        e.status = TargetStatus.MISSED
        if reason not in e.reasons:
            e.reasons.add(reason)
            if reason == "late":
                self.counters.late += 1
            else:
                self.counters.out_of_reach += 1

    def _prune_fired(self, pose: Pose2D) -> None:
        if len(self._fired) < 256:
            return
        limit = self.cfg.tool_x - self.cfg.forget_distance
        self._fired = [f for f in self._fired if odom_to_base(pose, *f)[0] >= limit]
