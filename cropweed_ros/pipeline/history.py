"""The history buffer: visual codes of the last S-1 non-overlapping keyframes (Sec. III-D).

The sequential model sees the current frame together with S-1 earlier frames that each show new
ground. Only their visual codes are kept (each frame is encoded exactly once). Keyframes follow
the package's one rule (:mod:`cropweed_ros.keyframes`, shared with training and evaluation): the
frame's ground footprint, shrunk by ``1 - overlap_margin``, overlaps the shrunk footprint of none
of the kept keyframes.

Policies, chosen so that the buffer never holds two codes of the same ground:

* start-up: fewer than S-1 keyframes are returned as they are (the model runner pads);
* standing still: no new keyframe, the kept ones stay;
* driving backwards over ground already seen: no new keyframe until the camera leaves the ground of
  every kept keyframe (then the history is valid context again); no reset;
* a frame without pose: no keyframe update, counted in ``frames_without_pose``;
* a change of the code's shape (input size) resets the buffer (reason ``'input_size'``).
"""
from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

from ..errors import InputError
from ..keyframes import Footprint, KeyframeSelector
from ..types import CameraModel, CameraMount, Pose2D

if TYPE_CHECKING:
    import torch

__all__ = ["Footprint", "HistoryBuffer"]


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
        # the selector holds the keyframes' footprints; the codes sit beside them, in step
        self._selector = KeyframeSelector(self._keep, self.overlap_margin)
        self._codes: deque[torch.Tensor] = deque(maxlen=self._keep)
        self.keyframes = 0
        self.frames_without_pose = 0
        self.resets: dict[str, int] = {}

    def __len__(self) -> int:
        return len(self._codes) if self.seq_len > 1 else 0

    @property
    def footprints(self) -> list[Footprint]:
        return list(self._selector.footprints)

    def past_codes(self) -> list[torch.Tensor]:
        """Codes of the kept keyframes, oldest first (never the current frame)."""
        if self.seq_len <= 1:
            return []
        return list(self._codes)[-(self.seq_len - 1):]

    def reset(self, reason: str) -> None:
        """Forget every keyframe; ``reason`` is counted in ``resets``."""
        self._codes.clear()
        self._selector.clear()
        self.resets[reason] = self.resets.get(reason, 0) + 1

    def is_keyframe(self, footprint: Footprint) -> bool:
        return self._selector.is_keyframe(footprint)

    def offer(self, pose: Pose2D | None, code: torch.Tensor, camera: CameraModel) -> bool:
        """Offer the current frame (after it was segmented); returns whether it became a keyframe."""
        if pose is None:
            self.frames_without_pose += 1
            return False
        if self._codes and self._codes[-1].shape != code.shape:
            self.reset("input_size")
        fp = Footprint.of(pose, camera, self.mount)
        if not self._selector.offer(fp):
            return False
        self._codes.append(code.detach())
        self.keyframes += 1
        return True
