from __future__ import annotations

import math

import pytest

from cropweed_ros.errors import InputError
from cropweed_ros.pipeline.odometry import OdometryBuffer
from cropweed_ros.types import Pose2D


def _drive(buf: OdometryBuffer, n: int, dt: float = 0.1, speed: float = 0.5, t0: float = 0.0) -> None:
    for i in range(n):
        t = t0 + i * dt
        assert buf.add(Pose2D(t, speed * t, 0.0, 0.0, vx=speed)) is None


def test_interpolates_between_poses() -> None:
    buf = OdometryBuffer()
    buf.add(Pose2D(1.0, 0.0, 0.0, 0.0))
    buf.add(Pose2D(1.1, 0.05, 0.02, 0.2))
    p = buf.at(1.075)
    assert p is not None
    assert p.stamp == 1.075
    assert p.x == pytest.approx(0.0375) and p.y == pytest.approx(0.015) and p.yaw == pytest.approx(0.15)
    assert buf.at(1.1) == Pose2D(1.1, 0.05, 0.02, 0.2)


def test_yaw_interpolates_across_pi() -> None:
    buf = OdometryBuffer()
    buf.add(Pose2D(0.0, 0.0, 0.0, math.pi - 0.1))
    buf.add(Pose2D(0.1, 0.0, 0.0, -math.pi + 0.1))
    p = buf.at(0.05)
    assert p is not None and math.cos(p.yaw) == pytest.approx(-1.0)


def test_outside_buffer_and_extrapolation_tolerance() -> None:
    buf = OdometryBuffer(extrapolation_s=0.05)
    assert buf.at(0.0) is None
    _drive(buf, 3)  # stamps 0, 0.1, 0.2 at 0.5 m/s
    ahead = buf.at(0.23)
    assert ahead is not None and ahead.x == pytest.approx(0.115)
    behind = buf.at(-0.02)
    assert behind is not None and behind.x == pytest.approx(-0.01)
    assert buf.at(0.3) is None
    assert buf.at(-0.1) is None
    assert buf.at(float("nan")) is None


def test_single_pose_answers_within_tolerance_only() -> None:
    buf = OdometryBuffer(extrapolation_s=0.05)
    buf.add(Pose2D(1.0, 2.0, 3.0, 0.5))
    assert buf.at(1.03) == Pose2D(1.03, 2.0, 3.0, 0.5)
    assert buf.at(1.2) is None


def test_gap_is_not_interpolated() -> None:
    buf = OdometryBuffer(max_gap_s=0.25, max_jump_m=1.0)
    buf.add(Pose2D(0.0, 0.0, 0.0, 0.0))
    buf.add(Pose2D(0.2, 0.1, 0.0, 0.0))
    buf.add(Pose2D(1.0, 0.5, 0.0, 0.0))
    assert buf.at(0.1) is not None
    assert buf.at(0.6) is None


def test_time_backwards_clears_and_reports() -> None:
    buf = OdometryBuffer()
    _drive(buf, 5, t0=10.0)
    event = buf.add(Pose2D(0.0, 0.0, 0.0, 0.0))
    assert event is not None and event.kind == "time_backwards" and "before the last" in event.detail
    assert len(buf) == 1
    assert buf.at(10.2) is None


def test_repeated_stamp_replaces() -> None:
    buf = OdometryBuffer()
    buf.add(Pose2D(0.0, 0.0, 0.0, 0.0))
    assert buf.add(Pose2D(0.0, 0.01, 0.0, 0.0)) is None
    assert len(buf) == 1 and buf.latest is not None and buf.latest.x == 0.01


def test_jump_is_reported_and_not_interpolated_across() -> None:
    buf = OdometryBuffer(max_jump_m=0.2)
    _drive(buf, 5)  # 0.5 m/s, last at t = 0.4, x = 0.2
    event = buf.add(Pose2D(0.5, 3.0, 0.0, 0.0, vx=0.5))
    assert event is not None and event.kind == "jump" and "moved 2.800 m" in event.detail
    assert buf.at(0.42) is None
    assert len(buf) == 1


def test_fast_motion_explained_by_speed_is_no_jump() -> None:
    buf = OdometryBuffer(max_jump_m=0.05)
    buf.add(Pose2D(0.0, 0.0, 0.0, 0.0, vx=2.0))
    assert buf.add(Pose2D(0.1, 0.2, 0.0, 0.0, vx=2.0)) is None
    # no twist reported: the previous segment's speed explains the motion
    buf2 = OdometryBuffer(max_jump_m=0.05)
    buf2.add(Pose2D(0.0, 0.0, 0.0, 0.0))
    assert buf2.add(Pose2D(0.1, 0.04, 0.0, 0.0)) is None
    assert buf2.add(Pose2D(0.2, 0.08, 0.0, 0.0)) is None


def test_non_finite_pose_rejected() -> None:
    buf = OdometryBuffer()
    pose = Pose2D(0.0, 0.0, 0.0, 0.0)
    object.__setattr__(pose, "x", float("nan"))
    with pytest.raises(InputError, match="non-finite"):
        buf.add(pose)
    assert len(buf) == 0


def test_memory_is_bounded() -> None:
    buf = OdometryBuffer(max_age_s=1.0, max_len=50)
    _drive(buf, 200, dt=0.01)
    assert len(buf) == 50
    buf2 = OdometryBuffer(max_age_s=0.5)
    _drive(buf2, 200, dt=0.01)
    assert len(buf2) == 51
    assert buf2.at(1.0) is None and buf2.at(1.9) is not None


@pytest.mark.parametrize("kwargs, match", [({"max_age_s": -1.0}, "max_age_s"),
                                           ({"max_gap_s": float("nan")}, "max_gap_s"),
                                           ({"max_len": 1}, "max_len")])
def test_invalid_settings(kwargs: dict, match: str) -> None:
    with pytest.raises(InputError, match=match):
        OdometryBuffer(**kwargs)
