"""Training/evaluation sequences of S frames whose ground footprints do not overlap.

Rule. Two frames do not overlap when the camera's optical centre moved, between them, by at least
``footprint_along * (1 - margin)`` along the driving direction (the image's vertical axis at the
later frame, i.e. odometry yaw + mount yaw), where ``footprint_along`` is the ground length of the
image's vertical axis, ``camera.footprint(mount.height)[1]``. Without poses (all None) every frame
counts as non-overlapping with its predecessor, i.e. consecutive frames are used.

* :func:`select_keyframes` walks forward: frame 0 (the first with a pose) is a keyframe, then each
  first frame that does not overlap the previous keyframe.
* :func:`build_sequences` gives, for each target frame, ``(h_{S-1}, ..., h_1, target)``: walking
  backward from the target, each history frame is the latest earlier frame that does not overlap
  the frame chosen just after it. Targets default to the keyframes. A target without S-1 such
  frames is left out (or padded with its earliest history frame when ``pad=True``).
  Frames without a pose are never chosen (targets or history) when any frame has a pose.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..errors import InputError
from ..types import CameraModel, CameraMount, Frame, Pose2D

__all__ = ["build_sequences", "overlap_threshold", "select_keyframes", "travel_along"]

FrameOrPose = Frame | Pose2D | None
_EPS = 1e-9  # metres: a travel equal to the threshold up to rounding counts as enough


def _pose(item: FrameOrPose) -> Pose2D | None:
    return item.pose if isinstance(item, Frame) else item


def overlap_threshold(camera: CameraModel, mount: CameraMount, margin: float = 0.0) -> float:
    """Travel (m) along the image's vertical axis beyond which two frames do not overlap."""
    if not 0.0 <= margin < 1.0:
        raise InputError(f"margin must be in [0, 1), got {margin}")
    return camera.footprint(mount.height)[1] * (1.0 - margin)


def travel_along(a: Pose2D, b: Pose2D, mount: CameraMount) -> float:
    """|Camera-centre displacement from ``a`` to ``b``| projected on ``b``'s image vertical axis."""
    ax, ay = a.base_to_odom(np.asarray(mount.x), np.asarray(mount.y))
    bx, by = b.base_to_odom(np.asarray(mount.x), np.asarray(mount.y))
    heading = b.yaw + mount.yaw
    return abs(float(bx - ax) * math.cos(heading) + float(by - ay) * math.sin(heading))


def _frame_camera(frames: Sequence[FrameOrPose], camera: CameraModel | None) -> CameraModel | None:
    if camera is not None:
        return camera
    for f in frames:
        if isinstance(f, Frame):
            return f.camera
    return None


def _setup(frames: Sequence[FrameOrPose], camera: CameraModel | None, mount: CameraMount | None,
           margin: float) -> tuple[list[Pose2D | None], bool, float, CameraMount]:
    poses = [_pose(f) for f in frames]
    use_poses = any(p is not None for p in poses)
    mount = mount if mount is not None else CameraMount()
    threshold = 0.0
    if use_poses:
        cam = _frame_camera(frames, camera)
        if cam is None:
            raise InputError("select_keyframes needs a camera model when given poses only")
        threshold = overlap_threshold(cam, mount, margin)
    return poses, use_poses, threshold, mount


def select_keyframes(frames: Sequence[FrameOrPose], camera: CameraModel | None = None,
                     mount: CameraMount | None = None, margin: float = 0.0) -> list[int]:
    """Indices of forward-selected non-overlapping keyframes (see the module docstring).

    ``frames`` are Frames or poses (None = unknown); ``camera`` defaults to the frames' camera,
    ``mount`` to ``CameraMount()``.
    """
    poses, use_poses, threshold, mount = _setup(frames, camera, mount, margin)
    if not use_poses:
        return list(range(len(frames)))
    keys: list[int] = []
    last: Pose2D | None = None
    for i, p in enumerate(poses):
        if p is None:
            continue
        if last is None or travel_along(last, p, mount) >= threshold - _EPS:
            keys.append(i)
            last = p
    return keys


def build_sequences(frames: Sequence[FrameOrPose], length: int, *, camera: CameraModel | None = None,
                    mount: CameraMount | None = None, margin: float = 0.0,
                    targets: Sequence[int] | None = None, pad: bool = False) -> list[tuple[int, ...]]:
    """Sequences ``(oldest, ..., target)`` of ``length`` frame indices (see the module docstring)."""
    if length < 1:
        raise InputError(f"sequence length must be >= 1, got {length}")
    poses, use_poses, threshold, mount = _setup(frames, camera, mount, margin)
    if targets is None:
        targets = select_keyframes(frames, camera, mount, margin)
    out: list[tuple[int, ...]] = []
    for t in targets:
        if not 0 <= t < len(frames):
            raise InputError(f"target index {t} out of range (0..{len(frames) - 1})")
        if use_poses and poses[t] is None:
            continue
        chain = [t]
        while len(chain) < length:
            nxt = _previous(poses, chain[-1], use_poses, threshold, mount)
            if nxt is None:
                break
            chain.append(nxt)
        if len(chain) < length:
            if not pad:
                continue
            chain += [chain[-1]] * (length - len(chain))
        out.append(tuple(reversed(chain)))
    return out


def _previous(poses: list[Pose2D | None], j: int, use_poses: bool, threshold: float,
              mount: CameraMount) -> int | None:
    if not use_poses:
        return j - 1 if j > 0 else None
    ref = poses[j]
    assert ref is not None
    for i in range(j - 1, -1, -1):
        p = poses[i]
        if p is not None and travel_along(p, ref, mount) >= threshold - _EPS:
            return i
    return None
