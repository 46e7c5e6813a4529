"""Keyframe selection and sequence building from poses and the ground footprint."""
from __future__ import annotations

import math

import pytest

from cropweed_ros.data.bonirob import read_bonirob_chunk
from cropweed_ros.data.samples import bonirob_sample_dir
from cropweed_ros.data.sequences import build_sequences, overlap_threshold, select_keyframes, travel_along
from cropweed_ros.errors import InputError
from cropweed_ros.types import CameraModel, CameraMount, Pose2D

# footprint along the image's vertical axis: 40 px * 1.0 m / 100 px = 0.4 m
CAM = CameraModel(60, 40, 100.0, 100.0, 29.5, 19.5)
MOUNT = CameraMount(height=1.0)


def _drive(n: int, step: float, yaw: float = 0.7) -> list[Pose2D]:
    return [Pose2D(float(i), i * step * math.cos(yaw), i * step * math.sin(yaw), yaw) for i in range(n)]


def test_threshold_from_footprint() -> None:
    assert overlap_threshold(CAM, MOUNT) == pytest.approx(0.4)
    assert overlap_threshold(CAM, MOUNT, margin=0.25) == pytest.approx(0.3)
    with pytest.raises(InputError, match="margin must be in"):
        overlap_threshold(CAM, MOUNT, margin=1.0)


@pytest.mark.parametrize("margin, expected", [(0.0, [0, 4, 8]), (0.25, [0, 3, 6, 9]), (0.5, [0, 2, 4, 6, 8])])
def test_keyframes_along_the_drive(margin: float, expected: list[int]) -> None:
    assert select_keyframes(_drive(10, 0.1), CAM, MOUNT, margin) == expected


def test_sideways_motion_does_not_count() -> None:
    yaw = 0.3
    side = [Pose2D(float(i), -i * 0.2 * math.sin(yaw), i * 0.2 * math.cos(yaw), yaw) for i in range(6)]
    assert select_keyframes(side, CAM, MOUNT) == [0]
    assert travel_along(side[0], side[5], MOUNT) == pytest.approx(0.0, abs=1e-12)


def test_mount_offset_and_yaw_are_used() -> None:
    # turning on the spot moves an offset camera; a 90 deg mount yaw measures along the robot's y
    a, b = Pose2D(0, 0, 0, 0.0), Pose2D(1, 0, 0.5, 0.0)
    assert travel_along(a, b, CameraMount(yaw=math.pi / 2)) == pytest.approx(0.5)
    assert travel_along(a, b, CameraMount()) == pytest.approx(0.0, abs=1e-12)
    turn = Pose2D(1, 0, 0, math.pi)
    assert travel_along(a, turn, CameraMount(x=0.3)) == pytest.approx(0.6)


def test_sequences_walk_back_from_each_target() -> None:
    poses = _drive(10, 0.1)
    assert build_sequences(poses, 2, camera=CAM, mount=MOUNT) == [(0, 4), (4, 8)]
    assert build_sequences(poses, 3, camera=CAM, mount=MOUNT, targets=[9, 8, 7]) == [(1, 5, 9), (0, 4, 8)]
    assert build_sequences(poses, 3, camera=CAM, mount=MOUNT, targets=[5], pad=True) == [(1, 1, 5)]
    assert build_sequences(poses, 1, camera=CAM, mount=MOUNT) == [(0,), (4,), (8,)]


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
