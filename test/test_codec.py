"""The message codec without rclpy: round trips (build -> parse -> equal) and every rejection branch."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cropweed_ros import codec
from cropweed_ros.codec import CodecError, DiagnosticReport, InputIssue
from cropweed_ros.types import CameraModel, Pose2D, WeedTarget

RNG = np.random.default_rng(0)
RGBN = RNG.integers(0, 256, (6, 8, 4), dtype=np.uint8)
NS = 12_500_000_001  # 12.500000001 s
TOPIC = "/cam"


def _cdr(msg: object) -> object:
    """Through its CDR bytes, as a bag or a subscription delivers it."""
    name = msg.__msgtype__  # type: ignore[attr-defined]
    return codec.TYPESTORE.deserialize_cdr(codec.serialize(msg), name)


@pytest.mark.parametrize("encoding", sorted(codec.FOUR_CHANNEL_ENCODINGS))
def test_rgbn_round_trip(encoding: str) -> None:
    msg = _cdr(codec.rgbn_msg(RGBN, NS, "cam", encoding))
    assert msg.encoding == encoding and msg.step == 8 * 4  # type: ignore[attr-defined]
    np.testing.assert_array_equal(codec.parse_rgbn(msg), RGBN)
    assert codec.stamp_ns(msg.header.stamp) == NS  # type: ignore[attr-defined]


def test_bgra_channel_order() -> None:
    out = codec.parse_rgbn(codec.image_msg(RGBN, "bgra8", NS, "cam"))  # data bytes are B, G, R, A
    np.testing.assert_array_equal(out[:, :, 0], RGBN[:, :, 2])
    np.testing.assert_array_equal(out[:, :, 3], RGBN[:, :, 3])


def test_padded_step_is_accepted() -> None:
    msg = codec.rgbn_msg(RGBN, NS, "cam")
    padded = np.zeros((6, 40), np.uint8)
    padded[:, :32] = np.asarray(msg.data).reshape(6, 32)
    np.testing.assert_array_equal(codec.parse_rgbn(dataclasses.replace(msg, step=40, data=padded.reshape(-1))),
                                  RGBN)


@pytest.mark.parametrize("colour", ["rgb8", "bgr8"])
def test_pair_round_trip(colour: str) -> None:
    rgb = RGBN[:, :, :3] if colour == "rgb8" else RGBN[:, :, 2::-1]
    out = codec.parse_pair(_cdr(codec.image_msg(rgb, colour, NS, "cam")),
                           _cdr(codec.mono_msg(RGBN[:, :, 3], NS, "cam")))
    np.testing.assert_array_equal(out, RGBN)


def _bad(change: str) -> object:
    msg = codec.rgbn_msg(RGBN, NS, "cam")
    changes = {"encoding": {"encoding": "rgb16"}, "mono": {"encoding": "mono8"},
               "step": {"step": 8 * 3, "data": np.zeros(8 * 3 * 6, np.uint8)},
               "size": {"data": np.zeros(10, np.uint8)},
               "empty": {"height": 0, "width": 0, "data": np.zeros(0, np.uint8)}}[change]
    return dataclasses.replace(msg, **changes)


@pytest.mark.parametrize("change,issue,match", [
    ("encoding", InputIssue.ENCODING, "encoding 'rgb16' not supported"),
    ("mono", InputIssue.ENCODING, "encoding 'mono8' not supported"),
    ("step", InputIssue.STEP, "step 24 < width 8 x 4 channels"),
    ("size", InputIssue.SIZE, "data has 10 bytes, expected step 32 x height 6"),
    ("empty", InputIssue.EMPTY, "empty image"),
])
def test_bad_images_are_rejected(change: str, issue: InputIssue, match: str) -> None:
    with pytest.raises(CodecError, match=match) as info:
        codec.parse_rgbn(_bad(change), TOPIC)
    assert info.value.issue is issue and info.value.topic == TOPIC
    assert f"{TOPIC} @ 12.500000001" in str(info.value)


def test_too_large_and_bad_stamp() -> None:
    with pytest.raises(CodecError, match="more than the maximum 47") as info:
        codec.parse_rgbn(codec.rgbn_msg(RGBN, NS, "cam"), max_pixels=47)
    assert info.value.issue is InputIssue.TOO_LARGE
    msg = codec.rgbn_msg(RGBN, NS, "cam")
    msg.header.stamp.nanosec = 2_000_000_000
    with pytest.raises(CodecError, match="not a valid time") as info:
        codec.parse_rgbn(msg)
    assert info.value.issue is InputIssue.STAMP
    with pytest.raises(CodecError, match="stamp must be >= 0"):
        codec.header(-1, "cam")
    with pytest.raises(CodecError, match="stamp must be finite"):
        codec.sec_to_ns(math.nan)


def test_pair_size_mismatch() -> None:
    rgb = codec.image_msg(RGBN[:, :, :3], "rgb8", NS, "cam")
    nir = codec.mono_msg(RGBN[:3, :, 3], NS, "cam")
    with pytest.raises(CodecError, match="rgb is 8x6 but nir is 8x3"):
        codec.parse_pair(rgb, nir)


def test_labels_and_overlay_round_trip() -> None:
    labels = RNG.integers(0, 3, (6, 8), dtype=np.uint8)
    msg = _cdr(codec.mono_msg(labels, NS, "cam"))
    assert (msg.encoding, msg.header.frame_id) == ("mono8", "cam")  # type: ignore[attr-defined]
    np.testing.assert_array_equal(codec.parse_mono(msg), labels)
    ov = codec.image_msg(RGBN[:, :, :3], "rgb8", NS, "cam")
    np.testing.assert_array_equal(codec.parse_image(ov, ["rgb8"])[:, :, :3], RGBN[:, :, :3])
    with pytest.raises(CodecError, match="cannot write a 4-channel array as 'rgb8'"):
        codec.image_msg(RGBN, "rgb8", NS, "cam")
    with pytest.raises(CodecError, match="a mono image must be"):
        codec.mono_msg(RGBN, NS, "cam")


def test_camera_info_round_trip() -> None:
    cam = CameraModel(640, 480, 500.0, 510.0, 319.5, 239.0)
    assert codec.parse_camera_info(_cdr(codec.camera_info_msg(cam, NS, "cam"))) == cam
    bad = dataclasses.replace(codec.camera_info_msg(cam, NS, "cam"), k=np.zeros(9))
    with pytest.raises(CodecError, match=r"camera_info @ 12\.500000001: camera intrinsics must be finite"):
        codec.parse_camera_info(bad)
    short = dataclasses.replace(bad, k=np.zeros(4))
    with pytest.raises(CodecError, match="expected a 9-element K, got 4"):
        codec.parse_camera_info(short)


def test_odometry_round_trip_and_bad_values() -> None:
    pose = Pose2D(3.25, 1.5, -0.5, 2.5, 0.4, 0.0, 0.1)
    back = codec.parse_odometry(_cdr(codec.odometry_msg(pose)))
    for a, b in zip((back.stamp, back.x, back.y, back.yaw, back.vx, back.wz),
                    (pose.stamp, pose.x, pose.y, pose.yaw, pose.vx, pose.wz), strict=True):
        assert a == pytest.approx(b, abs=1e-9)
    msg = codec.odometry_msg(pose)
    msg.pose.pose.position.x = math.nan
    with pytest.raises(CodecError, match=r"/odom @ 3\.250000000: non-finite odometry") as info:
        codec.parse_odometry(msg, "/odom")
    assert info.value.issue is InputIssue.ODOMETRY
    msg = codec.odometry_msg(pose)
    msg.pose.pose.orientation.w = msg.pose.pose.orientation.z = 0.0
    with pytest.raises(CodecError, match="zero quaternion"):
        codec.parse_odometry(msg)


def test_stamps() -> None:
    assert codec.sec_to_ns(12.000000001) == 12_000_000_001
    assert codec.fmt_ns(12_000_000_001) == "12.000000001" and codec.fmt_ns(-5) == "-0.000000005"


# area and confidence travel as float32: values a float32 holds exactly round-trip exactly
TARGETS = (WeedTarget(3, 1.0, 2.0, 2.0 ** -13, 0.875, False, NS / codec.NS, 2, u=10.0, v=5.0),
           WeedTarget(7, -1.0, 0.5, 2.0 ** -11, 0.625, True, NS / codec.NS, 1, u=3.0, v=4.0, withheld=True))


def test_targets_round_trip() -> None:
    msg = _cdr(codec.targets_msg(TARGETS, NS, "odom"))
    back = codec.parse_targets(msg)
    assert back == list(TARGETS)
    assert all(math.isnan(t.u) and math.isnan(t.v) for t in back)  # not carried
    assert [f.name for f in msg.fields] == [n for n, _ in codec.TARGET_FIELDS]  # type: ignore[attr-defined]
    assert codec.parse_targets(codec.targets_msg((), NS, "odom")) == []


def test_targets_without_a_field_or_short_data() -> None:
    msg = codec.targets_msg(TARGETS, NS, "odom")
    with pytest.raises(CodecError, match=r"without target fields \['withheld'\]"):
        codec.parse_targets(dataclasses.replace(msg, fields=[f for f in msg.fields if f.name != "withheld"]))
    with pytest.raises(CodecError, match="bytes for 2 targets") as info:
        codec.parse_targets(dataclasses.replace(msg, data=msg.data[:10]))
    assert info.value.issue is InputIssue.SIZE


def test_pose_array_and_markers() -> None:
    pa = _cdr(codec.pose_array_msg(TARGETS, NS, "odom"))
    assert pa.header.frame_id == "odom"  # type: ignore[attr-defined]
    assert [(p.position.x, p.position.y) for p in pa.poses] == [(1.0, 2.0), (-1.0, 0.5)]  # type: ignore[attr-defined]
    clear, s1, t1, s2, t2 = codec.marker_array_msg(TARGETS, NS, "odom").markers
    assert clear.action == 3 and (s1.id, t1.id, s2.id, t2.id) == (6, 7, 14, 15)  # DELETEALL; 2 id, 2 id + 1
    assert s1.scale.x == pytest.approx(2 * math.sqrt(2.0 ** -13 / math.pi))
    assert s2.scale.x == pytest.approx(2 * s1.scale.x)
    assert (s1.color.g, s2.color.g) == (0.0, pytest.approx(0.65))  # near crop: orange
    assert t1.text.startswith("#3 1.2cm2 0.88") and "near crop" in t2.text


def test_diagnostics_round_trip() -> None:
    rep = DiagnosticReport("seg", 1, "warn", "hw", (("a", "1"), ("b", "x")))
    assert codec.parse_diagnostic_array(_cdr(codec.diagnostic_array_msg([rep], NS))) == [rep]
