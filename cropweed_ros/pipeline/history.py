"""The history buffer: visual codes of the last S-1 non-overlapping keyframes (Sec. III-D).

The sequential model sees the current frame together with S-1 earlier frames that each show new
ground. Only their visual codes are kept (each frame is encoded exactly once). A frame becomes a
keyframe when its ground footprint, shrunk by ``1 - overlap_margin``, does not overlap the shrunk
footprint of ANY kept keyframe (an oriented-rectangle test in the odometry frame, so turns and
side-slip are handled as well as straight driving: for straight forward driving the condition is
exactly "travelled >= footprint length * (1 - overlap_margin)").

Policies, chosen so that the buffer never holds two codes of the same ground:

* start-up: fewer than S-1 keyframes are returned as they are (the model runner pads);
* standing still: no new keyframe, the kept ones stay;
* driving backwards over ground already seen: no new keyframe until the camera leaves the ground of
  every kept keyframe (then the history is valid context again); no reset;
* a frame without pose: no keyframe update, counted in ``frames_without_pose``;
* a change of the code's shape (input size) resets the buffer (reason ``'input_size'``).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import torch

from ..errors import InputError
from ..types import CameraModel, CameraMount, Pose2D

__all__ = ["Footprint", "HistoryBuffer"]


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


class HistoryBuffer:
    """Codes of up to ``seq_len - 1`` keyframes, oldest first. See the module docstring."""

    def __init__(self, seq_len: int, mount: CameraMount | None = None, overlap_margin: float = 0.0) -> None:
        if seq_len < 1:
            raise InputError(f"HistoryBuffer: seq_len must be >= 1, got {seq_len}")
        if not 0.0 <= overlap_margin < 1.0:
            raise InputError(f"HistoryBuffer: overlap_margin must be in [0, 1), got {overlap_margin}")
        self.seq_len = seq_len
        self.mount = mount or CameraMount()
        self.overlap_margin = float(overlap_margin)
        # with S = 1 no code is needed, but one footprint still decides the keyframe flag
        self._keep = max(seq_len - 1, 1)
        self._entries: deque[tuple[Footprint, torch.Tensor]] = deque(maxlen=self._keep)
        self.keyframes = 0
        self.frames_without_pose = 0
        self.resets: dict[str, int] = {}

    def __len__(self) -> int:
        return len(self._entries) if self.seq_len > 1 else 0

    @property
    def footprints(self) -> list[Footprint]:
        return [fp for fp, _ in self._entries]

    def past_codes(self) -> list[torch.Tensor]:
        """Codes of the kept keyframes, oldest first (never the current frame)."""
        if self.seq_len <= 1:
            return []
        return [code for _, code in self._entries][-(self.seq_len - 1):]

    def reset(self, reason: str) -> None:
        """Forget every keyframe; ``reason`` is counted in ``resets``."""
        self._entries.clear()
        self.resets[reason] = self.resets.get(reason, 0) + 1

    def is_keyframe(self, footprint: Footprint) -> bool:
        scale = 1.0 - self.overlap_margin
        return not any(footprint.overlaps(fp, scale) for fp, _ in self._entries)

    def offer(self, pose: Pose2D | None, code: torch.Tensor, camera: CameraModel) -> bool:
        """Offer the current frame (after it was segmented); returns whether it became a keyframe."""
        if pose is None:
            self.frames_without_pose += 1
            return False
        if self._entries and self._entries[-1][1].shape != code.shape:
            self.reset("input_size")
        fp = Footprint.of(pose, camera, self.mount)
        if not self.is_keyframe(fp):
            return False
        self._entries.append((fp, code.detach()))
        self.keyframes += 1
        return True
