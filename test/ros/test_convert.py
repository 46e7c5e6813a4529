"""Message conversion: round trips and every rejection branch."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("sensor_msgs")

from cropweed_ros.errors import InputError  # noqa: E402
from cropweed_ros.ros import convert  # noqa: E402
from cropweed_ros.types import CameraModel, Pose2D  # noqa: E402

RNG = np.random.default_rng(0)
RGBN = RNG.integers(0, 256, (6, 8, 4), dtype=np.uint8)


def _header(t: float = 12.5, frame: str = "cam") -> object:
    return convert.make_header(t, frame)


@pytest.mark.parametrize("encoding", sorted(convert.FOUR_CHANNEL_ENCODINGS))
def test_rgbn_round_trip(encoding: str) -> None:
    msg = convert.image_from_rgbn(RGBN, _header(), encoding)
    assert msg.encoding == encoding and msg.step == 8 * 4
    np.testing.assert_array_equal(convert.rgbn_from_image(msg), RGBN)


def test_bgra_channel_order() -> None:
    msg = convert.image_from_array(RGBN, "bgra8", _header())  # data bytes are B, G, R, A
    out = convert.rgbn_from_image(msg)
    np.testing.assert_array_equal(out[:, :, 0], RGBN[:, :, 2])
    np.testing.assert_array_equal(out[:, :, 3], RGBN[:, :, 3])


def test_padded_step_is_accepted() -> None:
    msg = convert.image_from_rgbn(RGBN, _header())
    padded = np.zeros((6, 40), np.uint8)
    padded[:, :32] = np.frombuffer(msg.data, np.uint8).reshape(6, 32)
    msg.step, msg.data = 40, padded.tobytes()
    np.testing.assert_array_equal(convert.rgbn_from_image(msg), RGBN)


@pytest.mark.parametrize("colour", ["rgb8", "bgr8"])
def test_pair_round_trip(colour: str) -> None:
    rgb = RGBN[:, :, :3] if colour == "rgb8" else RGBN[:, :, 2::-1]
    out = convert.rgbn_from_pair(convert.image_from_array(rgb, colour, _header()),
                                 convert.image_from_array(RGBN[:, :, 3], "mono8", _header()))
    np.testing.assert_array_equal(out, RGBN)


def _bad(change: str) -> object:
    msg = convert.image_from_rgbn(RGBN, _header())
    if change == "encoding":
        msg.encoding = "rgb16"
    elif change == "mono":
        msg.encoding = "mono8"
    elif change == "step":
        msg.step = 8 * 3
        msg.data = bytes(8 * 3 * 6)
    elif change == "size":
        msg.data = bytes(10)
    elif change == "empty":
        msg.height, msg.width, msg.data = 0, 0, b""
    return msg


@pytest.mark.parametrize("change,kind,match", [
    ("encoding", "encoding", "encoding 'rgb16' not supported"),
    ("mono", "encoding", "encoding 'mono8' not supported"),
    ("step", "step", "step 24 < width 8 x 4 channels"),
    ("size", "size", "data has 10 bytes, expected step 32 x height 6"),
    ("empty", "empty", "empty image"),
])
def test_bad_images_are_rejected(change: str, kind: str, match: str) -> None:
    with pytest.raises(InputError, match=match) as info:
        convert.rgbn_from_image(_bad(change), "/cam")
    assert info.value.kind == kind  # type: ignore[attr-defined]
    assert "/cam" in str(info.value)


def test_pair_size_mismatch() -> None:
    rgb = convert.image_from_array(RGBN[:, :, :3], "rgb8", _header())
    nir = convert.image_from_array(RGBN[:3, :, 3], "mono8", _header())
    with pytest.raises(InputError, match="rgb is 8x6 but nir is 8x3"):
        convert.rgbn_from_pair(rgb, nir)


def test_labels_and_overlay_round_trip() -> None:
    labels = RNG.integers(0, 3, (6, 8), dtype=np.uint8)
    msg = convert.image_from_labels(labels, _header())
    assert (msg.encoding, msg.header.frame_id) == ("mono8", "cam")
    np.testing.assert_array_equal(convert.labels_from_image(msg), labels)
    ov = convert.image_from_overlay(RGBN[:, :, :3], _header())
    assert ov.encoding == "rgb8"
    np.testing.assert_array_equal(convert.array_from_image(ov, ["rgb8"]), RGBN[:, :, :3])
    with pytest.raises(InputError, match="overlay must be"):
        convert.image_from_overlay(RGBN, _header())


def test_camera_info_round_trip() -> None:
    cam = CameraModel(640, 480, 500.0, 510.0, 319.5, 239.0)
    assert convert.camera_model_from_info(convert.camera_info_from_model(cam, _header())) == cam
    bad = convert.camera_info_from_model(cam, _header())
    bad.k = [0.0] * 9
    with pytest.raises(InputError, match=r"camera_info @ \d+\.\d{9}: camera intrinsics must be finite"):
        convert.camera_model_from_info(bad)


def test_odometry_round_trip_and_nan() -> None:
    pose = Pose2D(3.25, 1.5, -0.5, 2.5, 0.4, 0.0, 0.1)
    back = convert.pose_from_odometry(convert.odometry_from_pose(pose))
    for a, b in zip((back.stamp, back.x, back.y, back.yaw, back.vx, back.wz),
                    (pose.stamp, pose.x, pose.y, pose.yaw, pose.vx, pose.wz), strict=True):
        assert a == pytest.approx(b, abs=1e-9)
    msg = convert.odometry_from_pose(pose)
    msg.pose.pose.position.x = math.nan
    with pytest.raises(InputError, match=r"/odom @ 3\.250000000: non-finite odometry") as info:
        convert.pose_from_odometry(msg, "/odom")
    assert info.value.kind == "odometry"  # type: ignore[attr-defined]
    msg = convert.odometry_from_pose(pose)
    msg.pose.pose.orientation.w = 0.0
    msg.pose.pose.orientation.z = 0.0
    with pytest.raises(InputError, match="zero quaternion"):
        convert.pose_from_odometry(msg)


def test_stamps() -> None:
    t = convert.sec_to_stamp(12.000000001)
    assert (t.sec, t.nanosec) == (12, 1)
    assert convert.stamp_to_sec(t) == pytest.approx(12.000000001)
    with pytest.raises(InputError, match="stamp must be finite"):
        convert.sec_to_stamp(math.nan)


def test_targets_to_pose_array_and_markers() -> None:
    from cropweed_ros.pipeline import WeedTarget

    targets = [WeedTarget(3, 1.0, 2.0, 1e-4, 0.9, False, 1.0, 2, 10.0, 5.0),
               WeedTarget(7, -1.0, 0.5, 4e-4, 0.6, True, 1.0, 1, 3.0, 4.0)]
    header = convert.make_header(1.0, "odom")
    pa = convert.pose_array_from_targets(targets, header)
    assert pa.header.frame_id == "odom"
    assert [(p.position.x, p.position.y) for p in pa.poses] == [(1.0, 2.0), (-1.0, 0.5)]
    ma = convert.marker_array_from_targets(targets, header)
    clear, s1, t1, s2, t2 = ma.markers
    assert clear.action == clear.DELETEALL
    assert s1.type == s1.SPHERE and s1.scale.x == pytest.approx(2 * math.sqrt(1e-4 / math.pi))
    assert s2.scale.x == pytest.approx(2 * s1.scale.x)
    assert (s1.color.g, s2.color.g) == (0.0, pytest.approx(0.65))  # near crop: orange
    assert t1.text.startswith("#3 1.0cm2 0.90") and "near crop" in t2.text


def test_diagnostics_round_trip() -> None:
    rep = convert.DiagnosticReport("seg", 1, "warn", "hw", (("a", "1"), ("b", "x")))
    msg = convert.diagnostic_array([rep], 5.0)
    assert convert.reports_from_diagnostic_array(msg) == [rep]
