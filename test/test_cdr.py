"""The raw CDR readers give the codec what the full deserialiser gives it (ROS-free: rosbags bytes)."""
from __future__ import annotations

import numpy as np
import pytest

from cropweed_ros import cdr, codec
from cropweed_ros.codec import TYPESTORE, CodecError, InputIssue
from cropweed_ros.types import CameraModel, Pose2D

FRAME_IDS = ["", "c", "cam", "camera", "jai_camera_rgb_optical"]  # every string-end alignment


def _bytes(msg: object, little: bool = True) -> bytes:
    return bytes(TYPESTORE.serialize_cdr(msg, msg.__msgtype__, little_endian=little))  # type: ignore[attr-defined]


def _deser(raw: bytes, typename: str) -> object:
    return TYPESTORE.deserialize_cdr(raw, typename)


@pytest.mark.parametrize("little", [True, False])
@pytest.mark.parametrize("frame_id", FRAME_IDS)
def test_image_reads_like_the_full_deserialiser(frame_id: str, little: bool) -> None:
    rgbn = np.random.default_rng(len(frame_id)).integers(0, 256, (7, 5, 4), dtype=np.uint8)
    raw = _bytes(codec.rgbn_msg(rgbn, 1_462_871_945_078_000_001, frame_id, "bgra8"), little)
    view = cdr.read_image(raw)
    full = _deser(raw, codec.IMAGE)
    assert view.header.frame_id == frame_id
    assert codec.stamp_ns(view.header.stamp) == codec.stamp_ns(full.header.stamp) == 1_462_871_945_078_000_001
    np.testing.assert_array_equal(codec.parse_rgbn(view), rgbn)
    np.testing.assert_array_equal(codec.parse_rgbn(view), codec.parse_rgbn(full))
    assert view.data.base is not None and not view.data.flags.writeable  # a view of the bytes


@pytest.mark.parametrize("little", [True, False])
@pytest.mark.parametrize("frame_id", FRAME_IDS)
def test_camera_info_and_odometry_read_like_the_full_deserialiser(frame_id: str, little: bool) -> None:
    cam = CameraModel(1296, 966, 2150.5, 2149.0, 640.2, 480.7)
    info = codec.camera_info_msg(cam, 5, frame_id)
    info.d = np.arange(len(frame_id) % 8, dtype=np.float64)  # 0..7 coefficients: both alignments of K
    raw = _bytes(info, little)
    view = cdr.read_camera_info(raw)
    assert codec.parse_camera_info(view) == codec.parse_camera_info(_deser(raw, codec.CAMERA_INFO)) == cam
    assert view.d == tuple(info.d) and view.header.frame_id == frame_id
    pose = Pose2D(12.25, 3.5, -1.25, 0.75, 0.4, 0.01, -0.2)
    raw = _bytes(codec.odometry_msg(pose, frame_id or "odom", "base_link" + frame_id), little)
    view_o = cdr.read_odometry(raw)
    assert codec.parse_odometry(view_o) == codec.parse_odometry(_deser(raw, codec.ODOMETRY))
    assert view_o.child_frame_id == "base_link" + frame_id


@pytest.mark.parametrize("reader", [cdr.read_image, cdr.read_camera_info, cdr.read_odometry])
def test_bytes_that_do_not_decode_raise_deserialise(reader) -> None:  # type: ignore[no-untyped-def]
    good = {cdr.read_image: _bytes(codec.mono_msg(np.zeros((3, 4), np.uint8), 1, "cam")),
            cdr.read_camera_info: _bytes(codec.camera_info_msg(CameraModel(4, 3, 5.0, 5.0, 2.0, 1.5), 1, "c")),
            cdr.read_odometry: _bytes(codec.odometry_msg(Pose2D(1.0, 0.0, 0.0, 0.0)))}[reader]
    reader(good)
    cut = len(good) - 1 if reader is not cdr.read_camera_info else 40  # CameraInfo is read up to K only
    for bad in (b"", b"\x00\x01", b"\x07\x01\x00\x00" + good[4:], good[:cut]):
        with pytest.raises(CodecError, match="cannot read the .* message") as err:
            reader(bad, "/topic")
        assert err.value.issue is InputIssue.DESERIALISE and err.value.topic == "/topic"


def test_a_string_length_past_the_end_is_refused() -> None:
    raw = bytearray(_bytes(codec.mono_msg(np.zeros((3, 4), np.uint8), 1, "cam")))
    raw[12:16] = (10**6).to_bytes(4, "little")  # frame_id's length
    with pytest.raises(CodecError, match="bad string length"):
        cdr.read_image(bytes(raw))
