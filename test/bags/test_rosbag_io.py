"""Bag writing/reading with rosbags: bag round trips, rclpy interop, errors (message round trips:
test/test_codec.py)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from cropweed_ros import codec
from cropweed_ros.bags.rosbag_io import (
    TYPESTORE,
    BagTopics,
    read_frames,
    read_odometry,
    write_bag,
)
from cropweed_ros.errors import BagError
from cropweed_ros.sim.config import preset
from cropweed_ros.sim.simulator import Simulator
from cropweed_ros.types import Frame, Pose2D

STAMP = 1462871945.078065135


@pytest.fixture(scope="module")
def sim() -> Simulator:
    cfg = preset("bonn2016", "realistic").with_overrides(
        **{"camera.width": 64, "camera.height": 48, "camera.fps": 4.0, "robot.odom_rate": 20.0})
    return Simulator(cfg, seed=2)


def _drive(sim: Simulator, n: int = 3) -> tuple[list[Frame], list[Pose2D]]:
    frames = list(sim.frames(n))
    return frames, sim.odometry(frames[-1].stamp + 0.2)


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
            if conn.msgtype == codec.IMAGE:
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
