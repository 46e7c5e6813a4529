"""The replay tool: raw CDR publishing, stamp parsing, ROS 1 conversion, lockstep against an echo node."""
from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("sensor_msgs")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402

from cropweed_ros import codec  # noqa: E402
from cropweed_ros.bags.rosbag_io import TYPESTORE, write_bag  # noqa: E402
from cropweed_ros.errors import BagError  # noqa: E402
from cropweed_ros.ros.convert import to_rclpy  # noqa: E402
from cropweed_ros.ros.replay import BagReplayer, header_stamp_ns, message_class, ros2_bag  # noqa: E402
from cropweed_ros.types import Frame  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from nodetools import CAMERA, frames, pose  # noqa: E402

pytestmark = pytest.mark.ros
KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


def _bag(tmp_path: Path, n: int = 5) -> Path:
    imgs = frames(n)
    fr = [Frame(img, 10.0 + 0.5 * i, CAMERA) for i, img in enumerate(imgs)]
    odo = [pose(10.0 + 0.05 * k) for k in range(10 * n)]
    write_bag(tmp_path / "bag", fr, odo)
    return tmp_path / "bag"


def test_message_class_and_stamp_parsing() -> None:
    assert message_class("sensor_msgs/msg/Image") is Image
    with pytest.raises(BagError, match="no message class for nosuch_msgs/msg/Thing"):
        message_class("nosuch_msgs/msg/Thing")
    with pytest.raises(BagError, match="not a 'pkg/msg/Type'"):
        message_class("Image")
    from rosbags.typesys.stores.ros2_jazzy import builtin_interfaces__msg__Time as Time
    from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__Header as Header
    for t in (0.0, 12.5, 1462871945.370000001):
        ns = int(round(t * 1e9))
        hdr = Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="x")
        raw = TYPESTORE.serialize_cdr(hdr, "std_msgs/msg/Header")
        assert header_stamp_ns(bytes(raw)) == ns
        be = TYPESTORE.serialize_cdr(hdr, "std_msgs/msg/Header", little_endian=False)
        assert header_stamp_ns(bytes(be)) == ns
    with pytest.raises(BagError, match="too short"):
        header_stamp_ns(b"\x00\x01")


def test_ros1_bag_is_converted(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts1 = get_typestore(Stores.ROS1_NOETIC)
    Img, Hdr, Time = (ts1.types[k] for k in ("sensor_msgs/msg/Image", "std_msgs/msg/Header",
                                              "builtin_interfaces/msg/Time"))
    path = tmp_path / "old.bag"
    with Writer(path) as w:
        conn = w.add_connection("/camera/rgbn/image_raw", "sensor_msgs/msg/Image", typestore=ts1)
        msg = Img(header=Hdr(seq=3, stamp=Time(sec=5, nanosec=7), frame_id="cam"), height=2, width=2,
                  encoding="rgba8", is_bigendian=0, step=8, data=np.arange(16, dtype=np.uint8))
        w.write(conn, 5_000_000_007, ts1.serialize_ros1(msg, "sensor_msgs/msg/Image"))
    with ros2_bag(path) as converted:
        from rosbags.highlevel import AnyReader
        with AnyReader([converted]) as reader:
            (conn2, _, raw), = list(reader.messages())
            assert header_stamp_ns(bytes(raw)) == 5_000_000_007
            from rclpy.serialization import deserialize_message
            out = deserialize_message(bytes(raw), Image)
    assert out.encoding == "rgba8" and list(out.data) == list(range(16))


class EchoSegmenter:
    """Stands in for the segmenter: answers every image with a mask of the same stamp."""

    def __init__(self, ctx: object) -> None:
        self.node = rclpy.create_node("segmenter", context=ctx)
        self.pub = self.node.create_publisher(Image, "~/label_mask", KEEP_ALL)
        self.seen: list[float] = []
        self.odom: list[float] = []
        self.node.create_subscription(Image, "/camera/rgbn/image_raw", self._on_image, KEEP_ALL)
        from nav_msgs.msg import Odometry
        self.node.create_subscription(Odometry, "/odom", lambda m: self.odom.append(
            codec.stamp_ns(m.header.stamp) / codec.NS), KEEP_ALL)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_image(self, msg: Image) -> None:
        self.seen.append(codec.stamp_ns(msg.header.stamp) / codec.NS)
        # lockstep: the odometry past this image must already be here or on its way
        self.pub.publish(to_rclpy(codec.mono_msg(np.zeros((2, 2), np.uint8), codec.stamp_ns(msg.header.stamp),
                                                 msg.header.frame_id)))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.thread.join(5.0)


def test_lockstep_replay_waits_for_every_mask(tmp_path: Path, rclpy_context: object) -> None:
    bag = _bag(tmp_path)
    echo = EchoSegmenter(rclpy_context)
    try:
        node = rclpy.create_node("replay", context=rclpy_context)
        rep = BagReplayer(node, bag, lockstep=True, timeout=10.0, keep_masks=True)
        stats = rep.run()
        node.destroy_node()
    finally:
        echo.close()
    assert (stats.images, stats.masks, stats.timeouts) == (5, 5, 0)
    assert echo.seen == pytest.approx([10.0 + 0.5 * i for i in range(5)])
    assert len(rep.masks) == 5
    assert stats.published == 5 * 2 + 50  # image + camera_info per frame (no labels), odometry


def test_lockstep_without_segmenter_stops_at_once(tmp_path: Path, rclpy_context: object) -> None:
    """No node on the image topic: one error with a hint after the subscriber wait, not a timeout per
    image (10 s each by default: most of an hour for a 300-frame bag)."""
    bag = _bag(tmp_path, 2)
    node = rclpy.create_node("replay", context=rclpy_context)
    t0 = time.monotonic()
    with pytest.raises(BagError, match=r"lockstep: nobody subscribes to /camera/rgbn/image_raw after 0.3 s; "
                                       r"is the segmenter running with policy:=lockstep"):
        BagReplayer(node, bag, lockstep=True, timeout=5.0, wait_subscribers=0.3).run()
    assert time.monotonic() - t0 < 5.0
    node.destroy_node()


def test_lockstep_counts_the_masks_that_do_not_come(tmp_path: Path, rclpy_context: object) -> None:
    """A segmenter that listens and has a mask publisher but does not answer: each image times out
    and the replay goes on (a slow node is not a missing one)."""
    bag = _bag(tmp_path, 2)
    mute = rclpy.create_node("segmenter", context=rclpy_context)
    mute.create_publisher(Image, "~/label_mask", KEEP_ALL)
    mute.create_subscription(Image, "/camera/rgbn/image_raw", lambda m: None, KEEP_ALL)
    node = rclpy.create_node("replay", context=rclpy_context)
    try:
        stats = BagReplayer(node, bag, lockstep=True, timeout=0.2, wait_subscribers=10.0).run()
    finally:
        node.destroy_node()
        mute.destroy_node()
    assert (stats.images, stats.masks, stats.timeouts) == (2, 0, 2)


def test_rate_replay_delivers_with_keep_all_subscriber(tmp_path: Path, rclpy_context: object) -> None:
    bag = _bag(tmp_path, 3)
    sub_node = rclpy.create_node("listener", context=rclpy_context)
    got: list[Image] = []
    sub_node.create_subscription(Image, "/camera/rgbn/image_raw", got.append, KEEP_ALL)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(sub_node)
    th = threading.Thread(target=ex.spin, daemon=True)
    th.start()
    try:
        node = rclpy.create_node("replay", context=rclpy_context)
        stats = BagReplayer(node, bag, rate=20.0).run()
        node.destroy_node()
        from nodetools import wait_for
        wait_for(lambda: len(got) == 3, what="3 images")
    finally:
        ex.shutdown()
        sub_node.destroy_node()
        th.join(5.0)
    assert stats.published == 3 * 2 + 30 and stats.seconds >= (1.0 / 20.0)
    np.testing.assert_array_equal(codec.parse_rgbn(got[1]), frames(3)[1])


def test_cli_registered() -> None:
    from cropweed_ros.cli import COMMANDS
    assert COMMANDS["replay"][0] == "cropweed_ros.commands.replay"


class VerdictSegmenter(EchoSegmenter):
    """Answers on ~/frame_status as the segmenter does: image 1 rejected by stamp, image 3 rejected
    with an unreadable stamp (null), the others a mask that is too old for targets."""

    def __init__(self, ctx: object) -> None:
        from std_msgs.msg import String
        self.status = None
        super().__init__(ctx)
        self.status = self.node.create_publisher(String, "~/frame_status", KEEP_ALL)

    def _on_image(self, msg: Image) -> None:
        from std_msgs.msg import String

        from cropweed_ros.ros.node import frame_status_json
        n = len(self.seen)
        self.seen.append(codec.stamp_ns(msg.header.stamp) / codec.NS)
        stamp = codec.stamp_ns(msg.header.stamp)
        assert self.status is not None
        if n in (1, 3):
            self.status.publish(String(data=frame_status_json(stamp if n == 1 else None, "/camera/rgbn/image_raw",
                                                              "camera_mismatch", "image size != CameraInfo size")))
            return
        self.pub.publish(to_rclpy(codec.mono_msg(np.zeros((2, 2), np.uint8), stamp, msg.header.frame_id)))
        doc = json.loads(frame_status_json(stamp, "/camera/rgbn/image_raw", "", "", None))
        doc.update(accepted=True, reason="stale", message="frame is 335001266.000 s old (max_latency_s 0.5): "
                                                          "mask only, no targets")
        self.status.publish(String(data=json.dumps(doc)))


def test_lockstep_goes_on_at_once_after_a_rejection_and_warns_of_masks_without_targets(
        tmp_path: Path, rclpy_context: object) -> None:
    bag = _bag(tmp_path)
    fake = VerdictSegmenter(rclpy_context)
    try:
        node = rclpy.create_node("replay", context=rclpy_context)
        t0 = time.monotonic()
        stats = BagReplayer(node, bag, lockstep=True, timeout=10.0).run()
        seconds = time.monotonic() - t0
        node.destroy_node()
    finally:
        fake.close()
    assert (stats.images, stats.masks, stats.rejected, stats.timeouts) == (5, 3, 2, 0)
    assert stats.without_targets == 3 and "3 masks without targets" in stats.summary()
    assert seconds < 8.0  # two rejected images waited 10 s each before the verdict


def test_the_replay_command_plays_a_bag_to_a_subscriber(tmp_path: Path, ros_env, rclpy_context: object) -> None:
    """`cropweed replay BAG` in its own process: the lockstep replay gets a mask for every image from
    an echoing segmenter here and prints its summary."""
    import subprocess
    bag = _bag(tmp_path)
    echo = EchoSegmenter(rclpy_context)
    try:
        out = subprocess.run([sys.executable, "-m", "cropweed_ros.cli", "replay", str(bag), "--lockstep",
                              "--no-progress", "--settle", "0.2"], env=ros_env, capture_output=True, text=True,
                             timeout=120)
    finally:
        echo.close()
    assert out.returncode == 0, out.stdout + out.stderr
    assert "cropweed replay: " in out.stdout and "5 images" in out.stdout, out.stdout
    assert len(echo.seen) == 5
