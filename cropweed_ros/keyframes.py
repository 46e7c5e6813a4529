"""The one keyframe rule: which frames show new ground (Sec. III-D), for every part of the package.

The node's history buffer, the simulated and dataset training sequences and the evaluation all
use this module, so a model is trained and scored on the sequences the node builds at run time.

Rule. A frame with a pose is a keyframe when its ground footprint (from the odometry pose, the
camera model and the mount), shrunk by ``1 - margin``, overlaps the shrunk footprint of none of the
last ``keep`` keyframes (``keep`` = S-1 for a model of S frames, at least 1). The test is on
oriented rectangles in the odometry frame, so turns and side-slip are handled like straight
driving, where it is exactly "travelled >= footprint length x (1 - margin)". Frames without a pose
are never keyframes; when no frame of a drive has a pose, every frame is one (consecutive frames).
"""
from __future__ import annotations

import bisect
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .types import CameraModel, CameraMount, Pose2D

__all__ = ["Footprint", "KeyframeSelector", "keep_for", "select_keyframes", "keyframe_histories"]


@dataclass(frozen=True)
class Footprint:
    """A camera's ground rectangle in the odometry frame: centre, image-up direction, extents."""

    cx: float
    cy: float
    heading: float  # direction of the image's "up" axis in odom (radians)
    along: float  # extent along the image's vertical axis (metres)
    across: float  # extent along the image's horizontal axis (metres)

    @staticmethod
    def of(pose: Pose2D, camera: CameraModel, mount: CameraMount) -> Footprint:
        """Ground footprint of ``camera`` on ``mount`` with the robot at ``pose``."""
        across, along = camera.footprint(mount.height)
        # the footprint is centred on the image centre, not on the principal point
        bx, by = mount.pixel_to_base(camera, np.array((camera.width - 1) / 2.0),
                                     np.array((camera.height - 1) / 2.0))
        cx, cy = pose.base_to_odom(bx, by)
        return Footprint(float(cx), float(cy), pose.yaw + mount.yaw, along, across)

    def _corners(self, scale: float) -> np.ndarray:
        c, s = math.cos(self.heading), math.sin(self.heading)
        up = np.array([c, s]) * self.along * scale / 2.0
        right = np.array([s, -c]) * self.across * scale / 2.0
        ctr = np.array([self.cx, self.cy])
        return np.stack([ctr + up + right, ctr + up - right, ctr - up - right, ctr - up + right])

    def overlaps(self, other: Footprint, scale: float = 1.0) -> bool:
        """Whether both rectangles, each shrunk to ``scale`` of its size, overlap (separating axes)."""
        if scale <= 0:
            return False
        a, b = self._corners(scale), other._corners(scale)
        for heading in (self.heading, other.heading):
            for axis in (np.array([math.cos(heading), math.sin(heading)]),
                         np.array([-math.sin(heading), math.cos(heading)])):
                pa, pb = a @ axis, b @ axis
                # touching edges (travelled exactly one footprint) count as not overlapping
                if pa.max() <= pb.min() + 1e-9 or pb.max() <= pa.min() + 1e-9:
                    return False
        return True


def keep_for(seq_len: int) -> int:
    """Keyframes a model of ``seq_len`` frames keeps (and tests new frames against)."""
    if seq_len < 1:
        raise InputError(f"sequence length must be >= 1, got {seq_len}")
    return max(seq_len - 1, 1)


class KeyframeSelector:
    """The streaming rule: footprints of the last ``keep`` keyframes (see the module docstring)."""

    def __init__(self, keep: int, margin: float = 0.0) -> None:
        if keep < 1:
            raise InputError(f"KeyframeSelector: keep must be >= 1, got {keep}")
        if not 0.0 <= margin < 1.0:
            raise InputError(f"overlap margin must be in [0, 1), got {margin}")
        self.margin = float(margin)
        self.footprints: deque[Footprint] = deque(maxlen=keep)

    def is_keyframe(self, footprint: Footprint) -> bool:
        scale = 1.0 - self.margin
        return not any(footprint.overlaps(fp, scale) for fp in self.footprints)

    def offer(self, footprint: Footprint) -> bool:
        """Keep ``footprint`` when it is a keyframe; returns whether it was."""
        if not self.is_keyframe(footprint):
            return False
        self.footprints.append(footprint)
        return True

    def clear(self) -> None:
        self.footprints.clear()


def select_keyframes(poses: Sequence[Pose2D | None], camera: CameraModel, mount: CameraMount, *,
                     seq_len: int, margin: float = 0.0) -> list[int]:
    """Indices of the keyframes of a drive, walking forward as the node does."""
    if not any(p is not None for p in poses):
        return list(range(len(poses)))
    sel = KeyframeSelector(keep_for(seq_len), margin)
    return [i for i, p in enumerate(poses) if p is not None and sel.offer(Footprint.of(p, camera, mount))]


def keyframe_histories(keyframes: Sequence[int], targets: Sequence[int], seq_len: int, *,
                       pad: bool = False) -> list[tuple[int, ...]]:
    """``(h_{S-1}, ..., h_1, target)`` per target: the last S-1 keyframes before it, as the node's
    history buffer holds them when the target arrives. A target with fewer is left out, or with
    ``pad`` filled with its oldest history frame (the target itself when it has none), as the
    node's model runner pads at start-up."""
    keys = sorted(keyframes)
    out: list[tuple[int, ...]] = []
    for t in targets:
        k = bisect.bisect_left(keys, t)
        hist = keys[max(0, k - (seq_len - 1)):k] if seq_len > 1 else []
        if len(hist) < seq_len - 1:
            if not pad:
                continue
            fill = hist[0] if hist else t
            hist = [fill] * (seq_len - 1 - len(hist)) + hist
        out.append((*hist, t))
    return out
