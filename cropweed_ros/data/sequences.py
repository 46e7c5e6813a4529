"""Training/evaluation sequences of S frames: the node's keyframes, from poses and calibration.

Rule: :mod:`cropweed_ros.keyframes`, the same one the node's history buffer applies, so a model is
trained and scored on the sequences the node builds at run time.

* :func:`select_keyframes` walks forward as the node does: a frame with a pose is a keyframe when
  its ground footprint overlaps none of the last S-1 keyframes' (shrunk by ``1 - margin``).
  Without poses (all None) every frame is a keyframe, i.e. consecutive frames are used.
* :func:`build_sequences` gives, for each target frame, ``(h_{S-1}, ..., h_1, target)``: the last
  S-1 keyframes before the target, which is what the node's buffer holds when the target arrives.
  Targets default to the keyframes. A target with fewer than S-1 earlier keyframes is left out
  (or, with ``pad=True``, filled with its oldest history frame, as the node's runner pads).
  Frames without a pose are never history, and never targets when any frame has a pose.
"""
from __future__ import annotations

from collections.abc import Sequence

from .. import keyframes
from ..errors import InputError
from ..types import CameraModel, CameraMount, Frame, Pose2D

__all__ = ["build_sequences", "select_keyframes"]

FrameOrPose = Frame | Pose2D | None


def _pose(item: FrameOrPose) -> Pose2D | None:
    return item.pose if isinstance(item, Frame) else item


def _frame_camera(frames: Sequence[FrameOrPose], camera: CameraModel | None) -> CameraModel | None:
    if camera is not None:
        return camera
    for f in frames:
        if isinstance(f, Frame):
            return f.camera
    return None


def _camera_mount(frames: Sequence[FrameOrPose], camera: CameraModel | None, mount: CameraMount | None
                  ) -> tuple[list[Pose2D | None], CameraModel | None, CameraMount]:
    poses = [_pose(f) for f in frames]
    mount = mount if mount is not None else CameraMount()
    cam = _frame_camera(frames, camera)
    if cam is None and any(p is not None for p in poses):
        raise InputError("select_keyframes needs a camera model when given poses only")
    return poses, cam, mount


def select_keyframes(frames: Sequence[FrameOrPose], camera: CameraModel | None = None,
                     mount: CameraMount | None = None, margin: float = 0.0, seq_len: int = 5) -> list[int]:
    """Indices of the keyframes, forward as the node selects them (see the module docstring).

    ``frames`` are Frames or poses (None = unknown); ``camera`` defaults to the frames' camera,
    ``mount`` to ``CameraMount()``; ``seq_len`` is the model's S (keyframes are tested against the
    last S-1).
    """
    if not 0.0 <= margin < 1.0:
        raise InputError(f"margin must be in [0, 1), got {margin}")
    poses, cam, mount = _camera_mount(frames, camera, mount)
    if cam is None:
        return list(range(len(poses)))
    return keyframes.select_keyframes(poses, cam, mount, seq_len=seq_len, margin=margin)


def build_sequences(frames: Sequence[FrameOrPose], length: int, *, camera: CameraModel | None = None,
                    mount: CameraMount | None = None, margin: float = 0.0,
                    targets: Sequence[int] | None = None, pad: bool = False) -> list[tuple[int, ...]]:
    """Sequences ``(oldest, ..., target)`` of ``length`` frame indices (see the module docstring)."""
    if length < 1:
        raise InputError(f"sequence length must be >= 1, got {length}")
    keys = select_keyframes(frames, camera, mount, margin, seq_len=length)
    poses = [_pose(f) for f in frames]
    use_poses = any(p is not None for p in poses)
    if targets is None:
        targets = keys
    for t in targets:
        if not 0 <= t < len(frames):
            raise InputError(f"target index {t} out of range (0..{len(frames) - 1})")
    targets = [t for t in targets if not use_poses or poses[t] is not None]
    return keyframes.keyframe_histories(keys, targets, length, pad=pad)
