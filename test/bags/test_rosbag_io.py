"""Bag writing/reading with rosbags: converter round trips, bag round trips, rclpy interop, errors."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from cropweed_ros.bags.rosbag_io import (
    IMAGE,
    TYPESTORE,
    BagTopics,
    camera_info_to_msg,
    image_to_msg,
    msg_to_camera_model,
    msg_to_image,
    odometry_msg_to_pose,
    pose_to_odometry_msg,
    read_frames,
    read_odometry,
    write_bag,
)
from cropweed_ros.errors import BagError
from cropweed_ros.sim.config import preset
from cropweed_ros.sim.simulator import Simulator
from cropweed_ros.types import CameraModel, Frame, Pose2D

STAMP = 1462871945.078065135


def _cdr(msg, msgtype: str = IMAGE):
    return TYPESTORE.deserialize_cdr(TYPESTORE.serialize_cdr(msg, msgtype), msgtype)


@pytest.fixture(scope="module")
def sim() -> Simulator:
    cfg = preset("bonn2016", "realistic").with_overrides(
        **{"camera.width": 64, "camera.height": 48, "camera.fps": 4.0, "robot.odom_rate": 20.0})
    return Simulator(cfg, seed=2)


def _drive(sim: Simulator, n: int = 3) -> tuple[list[Frame], list[Pose2D]]:
    frames = list(sim.frames(n))
    return frames, sim.odometry(frames[-1].stamp + 0.2)


@pytest.mark.parametrize("channels,encoding", [(4, "rgba8"), (4, "bgra8"), (3, "rgb8"), (3, "bgr8"),
                                               (1, "mono8")])
def test_image_round_trip(channels: int, encoding: str) -> None:
    rng = np.random.default_rng(0)
    shape = (5, 7) if channels == 1 else (5, 7, channels)
    img = rng.integers(0, 256, shape, dtype=np.uint8)
    msg = _cdr(image_to_msg(img, STAMP, "cam", encoding))
    assert msg.encoding == encoding and msg.step == 7 * channels
    assert msg.header.stamp.sec == 1462871945 and msg.header.frame_id == "cam"
    np.testing.assert_array_equal(msg_to_image(msg), img)


def test_8uc4_is_rgbn_and_padded_rows() -> None:
    img = np.arange(2 * 3 * 4, dtype=np.uint8).reshape(2, 3, 4)
    msg = image_to_msg(img, STAMP, "cam", "rgba8")
    msg.encoding = "8UC4"
    np.testing.assert_array_equal(msg_to_image(msg), img)
    padded = np.zeros((2, 16), np.uint8)
    padded[:, :12] = img.reshape(2, 12)
    msg.data, msg.step = padded.reshape(-1), 16
    np.testing.assert_array_equal(msg_to_image(msg), img)


def test_unknown_encoding_names_topic_and_stamp() -> None:
    msg = image_to_msg(np.zeros((2, 2), np.uint8), STAMP, "cam")
    msg.encoding = "yuv422"
    with pytest.raises(BagError, match=r"/cam/x @ 1462871945\.078.*'yuv422'"):
        msg_to_image(msg, "/cam/x")
    with pytest.raises(BagError, match="cannot write 3 channel"):
        image_to_msg(np.zeros((2, 2, 3), np.uint8), STAMP, "cam", "mono8")


def test_camera_info_and_odometry_round_trip() -> None:
    cam = CameraModel(512, 384, 849.4, 854.7, 256.2, 190.8)
    info = _cdr(camera_info_to_msg(cam, STAMP, "cam"), "sensor_msgs/msg/CameraInfo")
    assert msg_to_camera_model(info) == cam
    assert info.distortion_model == "plumb_bob" and len(info.p) == 12
    pose = Pose2D(STAMP, -302.27, 439.8, -2.3448, 0.266, -0.0027, 0.0004)
    back = odometry_msg_to_pose(_cdr(pose_to_odometry_msg(pose), "nav_msgs/msg/Odometry"))
    assert back.stamp == pytest.approx(STAMP, abs=1e-6)
    for name in ("x", "y", "yaw", "vx", "vy", "wz"):
        assert getattr(back, name) == pytest.approx(getattr(pose, name), abs=1e-9)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_round_trip(tmp_path: Path, sim: Simulator, storage: str) -> None:
    frames, odom = _drive(sim)
    summary = write_bag(tmp_path / "bag", frames, odom, storage=storage)  # type: ignore[arg-type]
    counts = dict(summary.counts)
    t = BagTopics()
    assert summary.frames == 3 and summary.odometry == len(odom) == counts[t.odometry]
    assert counts[t.image] == counts[t.camera_info] == counts[t.labels] == 3 and t.rgb not in counts
    got = list(read_frames(tmp_path / "bag"))
    assert len(got) == 3
    for a, b in zip(frames, got, strict=True):
        np.testing.assert_array_equal(a.image, b.image)
        np.testing.assert_array_equal(a.labels, b.labels)
        assert b.stamp == pytest.approx(a.stamp, abs=1e-6) and b.camera == a.camera
        assert b.pose is not None and a.pose is not None
        assert b.pose.x == pytest.approx(a.pose.x, abs=1e-6) and b.pose.yaw == pytest.approx(a.pose.yaw, abs=1e-6)
    poses = read_odometry(tmp_path / "bag")
    assert np.allclose(np.diff([p.stamp for p in poses]), 1 / 20)
    # realistic rates: camera at fps, stamps shared by image, camera_info and labels
    assert np.allclose(np.diff([f.stamp for f in got]), 1 / 4)


def test_separate_channels(tmp_path: Path, sim: Simulator) -> None:
    frames, odom = _drive(sim, 2)
    summary = write_bag(tmp_path / "bag", frames, odom, separate_channels=True)
    t = BagTopics()
    assert dict(summary.counts)[t.rgb] == dict(summary.counts)[t.nir] == 2
    got = list(read_frames(tmp_path / "bag", source="separate", with_labels=False))
    for a, b in zip(frames, got, strict=True):
        np.testing.assert_array_equal(a.image, b.image)
        assert b.labels is None
    with AnyReader([tmp_path / "bag"], default_typestore=TYPESTORE) as reader:
        encs = {}
        for conn, _, raw in reader.messages():
            if conn.msgtype == IMAGE:
                encs[conn.topic] = reader.deserialize(raw, conn.msgtype).encoding
    assert encs == {t.image: "rgba8", t.rgb: "rgb8", t.nir: "mono8", t.labels: "mono8"}


def test_bag_deserialises_with_rclpy(tmp_path: Path, sim: Simulator) -> None:
    serialization = pytest.importorskip("rclpy.serialization")
    sensor_msgs = pytest.importorskip("sensor_msgs.msg")
    nav_msgs = pytest.importorskip("nav_msgs.msg")
    frames, odom = _drive(sim, 1)
    write_bag(tmp_path / "bag", frames, odom)
    seen = set()
    with AnyReader([tmp_path / "bag"]) as reader:
        for conn, _, raw in reader.messages():
            if conn.topic == BagTopics().image:
                msg = serialization.deserialize_message(bytes(raw), sensor_msgs.Image)
                assert (msg.width, msg.height, msg.encoding) == (64, 48, "rgba8")
                img = np.frombuffer(bytes(msg.data), np.uint8).reshape(48, 64, 4)
                np.testing.assert_array_equal(img, frames[0].image)
                seen.add("image")
            elif conn.topic == BagTopics().camera_info:
                msg = serialization.deserialize_message(bytes(raw), sensor_msgs.CameraInfo)
                assert msg.k[0] == pytest.approx(frames[0].camera.fx)
                seen.add("info")
            elif conn.topic == BagTopics().odometry:
                msg = serialization.deserialize_message(bytes(raw), nav_msgs.Odometry)
                assert msg.header.frame_id == "odom" and msg.child_frame_id == "base_link"
                seen.add("odom")
    assert seen == {"image", "info", "odom"}


def test_frame_without_odometry_has_no_pose(tmp_path: Path, sim: Simulator) -> None:
    frames, _ = _drive(sim, 1)
    write_bag(tmp_path / "bag", frames, [])
    (frame,) = read_frames(tmp_path / "bag")
    assert frame.pose is None and math.isfinite(frame.stamp)


def test_errors(tmp_path: Path, sim: Simulator) -> None:
    with pytest.raises(BagError, match="nothing_here: cannot open bag"):
        list(read_frames(tmp_path / "nothing_here"))
    frames, odom = _drive(sim, 1)
    write_bag(tmp_path / "bag", frames, odom)
    with pytest.raises(BagError, match="cannot create bag"):
        write_bag(tmp_path / "bag", frames, odom)
    with pytest.raises(BagError, match=r"no image topic \['/camera/jai/rgb/image'"):
        list(read_frames(tmp_path / "bag", source="separate"))
    with pytest.raises(BagError, match="unknown bag storage"):
        write_bag(tmp_path / "bag2", frames, odom, storage="rosbag1")  # type: ignore[arg-type]
