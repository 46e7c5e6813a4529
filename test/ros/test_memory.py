"""The segmenter process over DDS: memory after a rejected oversized image (a subprocess and rclpy)."""
from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("sensor_msgs")

from nodetools import CAMERA, frames, wait_for  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402

from cropweed_ros import codec  # noqa: E402
from cropweed_ros.ros.convert import to_rclpy  # noqa: E402


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise AssertionError(f"no VmRSS for {pid}")


def test_huge_image_over_dds_leaves_memory_where_it_was(tmp_path: Path, ros_env, tiny_model, rclpy_context) -> None:
    """The segmenter process, fed over DDS: a 6000x4000 rgba8 frame (96 MB) is rejected as
    too_large before conversion, the frames after it are served, and the node's resident memory is
    back within 50 MB of where it was before (with the shipped Fast DDS profile's reader policy and
    the heap trims; without them it stayed 210 MB larger)."""
    from builtin_interfaces.msg import Time
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import CameraInfo
    from std_msgs.msg import Header

    from cropweed_ros.ros.launcher import NodeProcess, resolve_executable
    node = NodeProcess(resolve_executable("segmenter"), {"model_path": tiny_model}, ros_env, tmp_path / "node.log")
    pub = rclpy.create_node("huge_image_feeder", context=rclpy_context)
    try:
        node.wait_ready(60)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        images = pub.create_publisher(Image, codec.IMAGE_TOPIC, qos)
        infos = pub.create_publisher(CameraInfo, codec.CAMERA_INFO_TOPIC, qos)
        statuses: list[str] = []
        from std_msgs.msg import String
        ex = SingleThreadedExecutor(context=rclpy_context)
        ex.add_node(pub)
        pub.create_subscription(String, "/segmenter/frame_status", lambda m: statuses.append(m.data), qos)
        img = frames(1)[0]
        t = [1.0]
        wait_for(lambda: images.get_subscription_count() > 0 and infos.get_subscription_count() > 0
                 and pub.count_publishers("/segmenter/frame_status") > 0, 20.0, "the segmenter's endpoints")

        def good(n: int) -> None:
            for _ in range(n):
                stamp = codec.sec_to_ns(t[0])
                t[0] += 1.0
                infos.publish(to_rclpy(codec.camera_info_msg(CAMERA, stamp, "cam")))
                images.publish(to_rclpy(codec.rgbn_msg(img, stamp, "cam")))
                end = time.monotonic() + 10
                while len(statuses) < round(t[0] - 1.0) and time.monotonic() < end:  # one verdict per image
                    ex.spin_once(timeout_sec=0.05)

        good(10)
        before = _rss_mb(node.proc.pid)
        huge = Image(header=Header(stamp=Time(sec=int(t[0])), frame_id="cam"), height=4000, width=6000,
                     encoding="rgba8", step=24000)
        huge.data = bytes(6000 * 4000 * 4)
        t[0] += 1.0
        images.publish(huge)
        del huge
        good(10)
        after = _rss_mb(node.proc.pid)
    finally:
        pub.destroy_node()
        node.stop()
    verdicts = [json.loads(s) for s in statuses]
    assert [v["reason"] for v in verdicts if not v["accepted"]] == ["too_large"], verdicts
    assert sum(v["accepted"] for v in verdicts) == 20, verdicts
    assert after - before < 50, (before, after)
