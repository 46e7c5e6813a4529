"""A bounded, time-ordered buffer of odometry poses, queried by image stamp.

Images and odometry arrive on separate streams; the pipeline needs the robot pose at each image's
stamp, so poses are kept for ``max_age_s`` and linearly interpolated. Discontinuities are reported
as :class:`OdomEvent` so the caller can reset what depends on a continuous odometry frame (the
history buffer, the tracker): time going backwards (a bag looped, a simulator restarted) clears
the buffer; a position jump that the elapsed time cannot explain clears it too, so no pose is ever
interpolated across the jump.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Literal

from ..errors import InputError
from ..types import Pose2D

__all__ = ["OdomEvent", "OdometryBuffer"]


@dataclass(frozen=True)
class OdomEvent:
    """A discontinuity in the odometry stream, seen when the pose at ``stamp`` was added."""

    kind: Literal["time_backwards", "jump"]
    stamp: float
    detail: str


class OdometryBuffer:
    """Poses of the last ``max_age_s`` seconds (at most ``max_len``), interpolated by stamp.

    ``max_gap_s``: the longest interval between two poses that is still interpolated.
    ``max_jump_m``: how far a pose may lie beyond what its speed times the elapsed time explains.
    ``extrapolation_s``: how far before the first / after the last pose a query is still answered.
    """

    def __init__(self, max_age_s: float = 5.0, max_gap_s: float = 0.25, max_jump_m: float = 0.25,
                 extrapolation_s: float = 0.05, max_len: int = 4096) -> None:
        for name, val in (("max_age_s", max_age_s), ("max_gap_s", max_gap_s), ("max_jump_m", max_jump_m),
                          ("extrapolation_s", extrapolation_s)):
            if not (math.isfinite(val) and val >= 0):
                raise InputError(f"OdometryBuffer: {name} must be finite and >= 0, got {val}")
        if max_len < 2:
            raise InputError(f"OdometryBuffer: max_len must be >= 2, got {max_len}")
        self.max_age_s = float(max_age_s)
        self.max_gap_s = float(max_gap_s)
        self.max_jump_m = float(max_jump_m)
        self.extrapolation_s = float(extrapolation_s)
        self.max_len = int(max_len)
        self._stamps: list[float] = []
        self._poses: list[Pose2D] = []

    def __len__(self) -> int:
        return len(self._poses)

    @property
    def latest(self) -> Pose2D | None:
        return self._poses[-1] if self._poses else None

    def clear(self) -> None:
        self._stamps.clear()
        self._poses.clear()

    def add(self, pose: Pose2D) -> OdomEvent | None:
        """Append ``pose``; returns an event when it breaks the stream's continuity."""
        vals = (pose.stamp, pose.x, pose.y, pose.yaw, pose.vx, pose.vy, pose.wz)
        if not all(math.isfinite(v) for v in vals):
            raise InputError(f"odometry pose has a non-finite value: {pose}")
        event: OdomEvent | None = None
        if self._poses:
            last = self._poses[-1]
            dt = pose.stamp - last.stamp
            if abs(dt) < 1e-9:  # the same stamp up to float noise: a republished message
                dt = 0.0
            if dt < 0:
                event = OdomEvent("time_backwards", pose.stamp,
                                  f"odometry stamp {pose.stamp:.6f} s is {-dt:.3f} s before the last "
                                  f"({last.stamp:.6f} s)")
                self.clear()
            elif dt == 0:
                # a repeated stamp replaces the earlier pose (republished message)
                self._stamps.pop()
                self._poses.pop()
            else:
                dist = math.hypot(pose.x - last.x, pose.y - last.y)
                allowed = self._speed_bound(last, pose) * dt + self.max_jump_m
                if dist > allowed:
                    event = OdomEvent("jump", pose.stamp,
                                      f"odometry moved {dist:.3f} m in {dt:.3f} s (at most {allowed:.3f} m "
                                      f"expected) at stamp {pose.stamp:.6f} s")
                    self.clear()
        self._stamps.append(pose.stamp)
        self._poses.append(pose)
        self._prune()
        return event

    def _speed_bound(self, last: Pose2D, pose: Pose2D) -> float:
        """Largest plausible speed: the reported twists and the previous segment's speed."""
        speed = max(math.hypot(last.vx, last.vy), math.hypot(pose.vx, pose.vy))
        if len(self._poses) >= 2:
            prev = self._poses[-2]
            dt = last.stamp - prev.stamp
            if dt > 0:
                speed = max(speed, math.hypot(last.x - prev.x, last.y - prev.y) / dt)
        return speed

    def _prune(self) -> None:
        horizon = self._stamps[-1] - self.max_age_s
        cut = bisect.bisect_left(self._stamps, horizon)
        cut = max(cut, len(self._stamps) - self.max_len)
        cut = min(cut, len(self._stamps) - 1)  # always keep the newest pose
        if cut > 0:
            del self._stamps[:cut]
            del self._poses[:cut]

    def at(self, stamp: float) -> Pose2D | None:
        """The pose at ``stamp``, or None when the buffer cannot tell (outside it, or in a gap)."""
        if not self._poses or not math.isfinite(stamp):
            return None
        first, last = self._stamps[0], self._stamps[-1]
        if stamp < first - self.extrapolation_s or stamp > last + self.extrapolation_s:
            return None
        if len(self._poses) == 1:
            p = self._poses[0]
            return Pose2D(stamp, p.x, p.y, p.yaw, p.vx, p.vy, p.wz)
        if stamp <= first:
            a, b = self._poses[0], self._poses[1]
        elif stamp >= last:
            a, b = self._poses[-2], self._poses[-1]
        else:
            i = bisect.bisect_left(self._stamps, stamp)
            if self._stamps[i] == stamp:
                return self._poses[i]
            a, b = self._poses[i - 1], self._poses[i]
        if b.stamp - a.stamp > self.max_gap_s:
            return None
        # Pose2D.interpolate extrapolates linearly for stamps just outside [a, b]
        return Pose2D.interpolate(a, b, stamp)
