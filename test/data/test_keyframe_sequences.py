"""Keyframe selection and sequence building: the node's rule (cropweed_ros.keyframes) on poses."""
from __future__ import annotations

import math

import pytest
import torch

from cropweed_ros.data.bonirob import read_bonirob_chunk
from cropweed_ros.data.samples import bonirob_sample_dir
from cropweed_ros.data.sequences import build_sequences, select_keyframes
from cropweed_ros.errors import InputError
from cropweed_ros.pipeline.history import HistoryBuffer
from cropweed_ros.types import CameraModel, CameraMount, Pose2D

# footprint along the image's vertical axis: 40 px * 1.0 m / 100 px = 0.4 m
CAM = CameraModel(60, 40, 100.0, 100.0, 29.5, 19.5)
MOUNT = CameraMount(height=1.0)


def _drive(n: int, step: float, yaw: float = 0.7) -> list[Pose2D]:
    return [Pose2D(float(i), i * step * math.cos(yaw), i * step * math.sin(yaw), yaw) for i in range(n)]


def test_margin_is_checked() -> None:
    with pytest.raises(InputError, match="margin must be in"):
        select_keyframes(_drive(3, 0.1), CAM, MOUNT, margin=1.0)


@pytest.mark.parametrize("margin, expected", [(0.0, [0, 4, 8]), (0.25, [0, 3, 6, 9]), (0.5, [0, 2, 4, 6, 8])])
def test_keyframes_along_the_drive(margin: float, expected: list[int]) -> None:
    assert select_keyframes(_drive(10, 0.1), CAM, MOUNT, margin) == expected


def test_sideways_motion_does_not_count() -> None:
    yaw = 0.3
    side = [Pose2D(float(i), -i * 0.2 * math.sin(yaw), i * 0.2 * math.cos(yaw), yaw) for i in range(6)]
    # 0.2 m per frame sideways against a 0.6 m wide footprint: a new keyframe every 3 frames
    assert select_keyframes(side, CAM, MOUNT) == [0, 3]


def test_mount_offset_and_yaw_are_used() -> None:
    # turning on the spot (180 deg) moves a camera 0.3 m ahead of base_link by 0.6 m: new ground
    poses = [Pose2D(0, 0, 0, 0.0), Pose2D(1, 0, 0, math.pi)]
    assert select_keyframes(poses, CAM, CameraMount(height=1.0, x=0.3)) == [0, 1]
    assert select_keyframes(poses, CAM, MOUNT) == [0]
    # a 90 deg mount yaw: driving 0.5 m along the robot's y crosses the 0.4 m image height
    side = [Pose2D(0, 0, 0, 0.0), Pose2D(1, 0, 0.5, 0.0)]
    assert select_keyframes(side, CAM, CameraMount(height=1.0, yaw=math.pi / 2)) == [0, 1]


def test_sequences_are_the_last_keyframes_before_each_target() -> None:
    poses = _drive(10, 0.1)
    assert build_sequences(poses, 2, camera=CAM, mount=MOUNT) == [(0, 4), (4, 8)]
    assert build_sequences(poses, 3, camera=CAM, mount=MOUNT, targets=[9, 8, 7]) == [(4, 8, 9), (0, 4, 8), (0, 4, 7)]
    assert build_sequences(poses, 3, camera=CAM, mount=MOUNT, targets=[5], pad=True) == [(0, 4, 5)]
    assert build_sequences(poses, 4, camera=CAM, mount=MOUNT, targets=[5], pad=True) == [(0, 0, 4, 5)]
    assert build_sequences(poses, 3, camera=CAM, mount=MOUNT, targets=[0], pad=True) == [(0, 0, 0)]
    assert build_sequences(poses, 1, camera=CAM, mount=MOUNT) == [(0,), (4,), (8,)]


@pytest.mark.parametrize("seq_len", [2, 3, 5])
def test_sequences_equal_what_the_node_history_holds(seq_len: int) -> None:
    """One rule: training/evaluation sequences are the node's history buffer on the same poses,
    here on a drive that speeds up, turns and reverses."""
    poses: list[Pose2D] = []
    x = y = yaw = 0.0
    for i in range(60):
        v = 0.06 + 0.05 * math.sin(i / 5.0) - (0.2 if 30 <= i < 36 else 0.0)
        yaw += 0.04 * math.sin(i / 9.0)
        x += v * math.cos(yaw)
        y += v * math.sin(yaw)
        poses.append(Pose2D(float(i), x, y, yaw))
    buffer = HistoryBuffer(seq_len, MOUNT)
    node: dict[int, tuple[int, ...]] = {}
    for i, p in enumerate(poses):
        held = [int(c) for c in buffer.past_codes()]  # each "code" is its frame's index
        if len(held) == seq_len - 1:
            node[i] = (*held, i)
        buffer.offer(p, torch.full((1,), float(i)), CAM)
    targets = list(range(len(poses)))
    ours = {s[-1]: s for s in build_sequences(poses, seq_len, camera=CAM, mount=MOUNT, targets=targets)}
    assert ours == node and len(ours) > 5


def test_without_poses_consecutive_frames() -> None:
    frames = [None] * 5
    assert select_keyframes(frames) == [0, 1, 2, 3, 4]
    assert build_sequences(frames, 3) == [(0, 1, 2), (1, 2, 3), (2, 3, 4)]
    assert build_sequences(frames, 3, targets=[1], pad=True) == [(0, 0, 1)]


def test_frames_without_pose_are_not_chosen() -> None:
    poses: list[Pose2D | None] = [None, *_drive(9, 0.1)]
    assert select_keyframes(poses, CAM, MOUNT) == [1, 5, 9]
    assert build_sequences(poses, 2, camera=CAM, mount=MOUNT, targets=[0, 9]) == [(5, 9)]


def test_on_the_real_sample() -> None:
    chunk = read_bonirob_chunk(bonirob_sample_dir())
    # 0.25 m per frame against a 0.38 m footprint: every second frame; frame 0 has no pose
    assert select_keyframes(chunk.frames, mount=chunk.mount) == [1, 3, 5]
    assert build_sequences(chunk.frames, 3, mount=chunk.mount) == [(1, 3, 5)]


def test_errors() -> None:
    with pytest.raises(InputError, match="sequence length must be >= 1"):
        build_sequences([None], 0)
    with pytest.raises(InputError, match="target index 5 out of range"):
        build_sequences([None] * 3, 1, targets=[5])
    with pytest.raises(InputError, match="needs a camera model"):
        select_keyframes(_drive(3, 0.1))
