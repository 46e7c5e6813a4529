from __future__ import annotations

import math

import pytest
import torch
from pipeline_helpers import ALONG, CAMERA, MOUNT

from cropweed_ros.errors import InputError
from cropweed_ros.pipeline.history import Footprint, HistoryBuffer
from cropweed_ros.types import CameraMount, Pose2D


def _code(i: float) -> torch.Tensor:
    return torch.full((1, 2, 3, 4), float(i))


def _ids(buf: HistoryBuffer) -> list[float]:
    return [float(c[0, 0, 0, 0]) for c in buf.past_codes()]


def _pose(x: float, y: float = 0.0, yaw: float = 0.0, t: float = 0.0) -> Pose2D:
    return Pose2D(t, x, y, yaw)


def test_start_up_fills_then_caps_oldest_first() -> None:
    buf = HistoryBuffer(5, MOUNT)
    assert buf.past_codes() == []
    for i in range(7):
        assert buf.offer(_pose(i * ALONG), _code(i), CAMERA)
        assert _ids(buf) == [float(k) for k in range(max(0, i - 3), i + 1)]
    assert len(buf) == 4 and buf.keyframes == 7


def test_standing_still_adds_no_keyframes() -> None:
    buf = HistoryBuffer(5, MOUNT)
    assert buf.offer(_pose(0.0), _code(0), CAMERA)
    for i in range(1, 20):
        assert not buf.offer(_pose(0.001 * (i % 2), t=i * 0.1), _code(i), CAMERA)
    assert _ids(buf) == [0.0]


@pytest.mark.parametrize("margin, step, expect", [(0.0, 1.0, True), (0.0, 0.99, False),
                                                  (0.5, 0.5, True), (0.5, 0.45, False)])
def test_keyframe_needs_one_footprint_travel(margin: float, step: float, expect: bool) -> None:
    buf = HistoryBuffer(3, MOUNT, overlap_margin=margin)
    buf.offer(_pose(0.0), _code(0), CAMERA)
    assert buf.offer(_pose(step * ALONG), _code(1), CAMERA) is expect


def test_travel_is_measured_along_the_image_axis() -> None:
    """With the camera turned 90 degrees, forward driving runs along the image's long axis."""
    across = CAMERA.footprint(MOUNT.height)[0]
    step = 0.5 * (ALONG + across)
    straight, turned = HistoryBuffer(3, MOUNT), HistoryBuffer(3, CameraMount(height=0.85, yaw=math.pi / 2))
    for buf in (straight, turned):
        buf.offer(_pose(0.0), _code(0), CAMERA)
    assert straight.offer(_pose(step), _code(1), CAMERA)
    assert not turned.offer(_pose(step), _code(1), CAMERA)
    # the robot's heading in odom does not matter, only the motion relative to the image
    rotated = HistoryBuffer(3, MOUNT)
    rotated.offer(_pose(0.0, yaw=2.0), _code(0), CAMERA)
    assert rotated.offer(_pose(ALONG * math.cos(2.0), ALONG * math.sin(2.0), yaw=2.0), _code(1), CAMERA)


def test_turning_on_the_spot_is_no_keyframe() -> None:
    buf = HistoryBuffer(3, MOUNT)
    buf.offer(_pose(0.0), _code(0), CAMERA)
    assert not buf.offer(_pose(0.0, yaw=math.pi / 2), _code(1), CAMERA)


def test_driving_backwards_over_seen_ground() -> None:
    buf = HistoryBuffer(5, MOUNT)
    for i in range(4):
        buf.offer(_pose(i * ALONG), _code(i), CAMERA)
    before = _ids(buf)
    for x in (2.5, 2.0, 1.0, 0.2, 0.0, -0.5):
        assert not buf.offer(_pose(x * ALONG), _code(99), CAMERA)
    assert _ids(buf) == before
    # once past the oldest keyframe, the ground is new again
    assert buf.offer(_pose(-1.0 * ALONG), _code(4), CAMERA)
    assert _ids(buf) == [1.0, 2.0, 3.0, 4.0]


def test_frame_without_pose_is_counted_not_kept() -> None:
    buf = HistoryBuffer(3, MOUNT)
    buf.offer(_pose(0.0), _code(0), CAMERA)
    assert not buf.offer(None, _code(1), CAMERA)
    assert buf.frames_without_pose == 1 and _ids(buf) == [0.0]


def test_reset_and_input_size_change() -> None:
    buf = HistoryBuffer(3, MOUNT)
    buf.offer(_pose(0.0), _code(0), CAMERA)
    buf.reset("odom_jump")
    assert buf.past_codes() == [] and buf.resets == {"odom_jump": 1}
    buf.offer(_pose(0.0), _code(0), CAMERA)
    assert buf.offer(_pose(0.0), torch.zeros(1, 2, 5, 5), CAMERA)  # new shape: reset, then keyframe
    assert buf.resets["input_size"] == 1 and len(buf) == 1


def test_single_frame_model_keeps_no_codes() -> None:
    buf = HistoryBuffer(1, MOUNT)
    assert buf.offer(_pose(0.0), _code(0), CAMERA)
    assert not buf.offer(_pose(0.1), _code(1), CAMERA)
    assert buf.past_codes() == [] and len(buf) == 0


def test_footprint_centre_follows_mount_and_pose() -> None:
    mount = CameraMount(height=0.85, x=0.5, y=0.2)
    fp = Footprint.of(Pose2D(0.0, 1.0, 2.0, math.pi / 2), CAMERA, mount)
    assert (fp.cx, fp.cy) == pytest.approx((1.0 - 0.2, 2.0 + 0.5))
    assert fp.along == pytest.approx(ALONG)


@pytest.mark.parametrize("kwargs, match", [({"seq_len": 0}, "seq_len"), ({"overlap_margin": 1.0}, "margin")])
def test_invalid_settings(kwargs: dict, match: str) -> None:
    args = {"seq_len": 3, **kwargs}
    with pytest.raises(InputError, match=match):
        HistoryBuffer(args.pop("seq_len"), MOUNT, **args)
