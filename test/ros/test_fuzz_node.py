"""Offline equals node on bad input: a fuzz bag (cropweed_ros.bags.fuzz) through `cropweed process` and,
replayed in lockstep over DDS, through the segmenter gives the same masks and target data at the same
stamps, and the same rejections by kind; the node never dies."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("sensor_msgs")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402

from cropweed_ros import codec  # noqa: E402
from cropweed_ros.bags.fuzz import write_fuzz_bag  # noqa: E402
from cropweed_ros.bags.process import ProcessOptions, process_bag  # noqa: E402
from cropweed_ros.ros.launcher import resolve_executable  # noqa: E402
from cropweed_ros.ros.replay import BagReplayer  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from nodetools import Spinner, last_status, wait_for  # noqa: E402
from proc import NodeProcess  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


def _offline(bag: Path, out: Path, model: Path) -> tuple[dict[int, np.ndarray], dict[int, list], dict[str, int]]:
    report = process_bag(bag, out, ProcessOptions(model=model, progress=False))
    masks: dict[int, np.ndarray] = {}
    targets: dict[int, list] = {}
    with AnyReader([out], default_typestore=codec.TYPESTORE) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/segmenter/label_mask":
                masks[codec.stamp_ns(msg.header.stamp)] = codec.parse_mono(msg)
            elif conn.topic == "/segmenter/targets":
                targets[codec.stamp_ns(msg.header.stamp)] = codec.parse_targets(msg)
    return masks, targets, report.skipped


def test_fuzz_bag_offline_equals_node(fuzz_drive, tiny_model: Path, ros_env, tmp_path: Path,  # type: ignore[no-untyped-def]
                                      rclpy_context: object) -> None:
    frames, odometry = fuzz_drive
    fuzz = write_fuzz_bag(tmp_path / "fuzz", frames, odometry)
    off_masks, off_targets, off_skipped = _offline(fuzz.path, tmp_path / "out", tiny_model)
    assert sorted(off_masks) == list(fuzz.good_stamps) and off_skipped == fuzz.expected_counts()

    node = NodeProcess(resolve_executable("segmenter"), {"model_path": tiny_model, "policy": "lockstep",
                                                         "diagnostics_period": 0.2},
                       ros_env, tmp_path / "segmenter.log")
    try:
        node.wait_ready()
        probe = rclpy.create_node("fuzz_probe", context=rclpy_context)
        targets: dict[int, list] = {}
        diags: list[DiagnosticArray] = []
        probe.create_subscription(PointCloud2, "/segmenter/targets",
                                  lambda m: targets.__setitem__(codec.stamp_ns(m.header.stamp),
                                                                codec.parse_targets(m)), KEEP_ALL)
        probe.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 50)
        # a rejected image never gets a mask: the replay waits `timeout` for it and goes on
        stats = BagReplayer(probe, fuzz.path, lockstep=True, timeout=1.5, keep_masks=True)
        replay = stats.run()
        spin = Spinner(probe, rclpy_context)

        def counted() -> dict[str, str]:
            return last_status(diags)

        n = str(len(fuzz.good_stamps))
        wait_for(lambda: counted().get("frames processed") == n and len(targets) == len(fuzz.good_stamps),
                 timeout=20.0, what=f"the node to report {n} processed frames")
        spin.stop()
        errors = {k.removeprefix("errors."): int(v) for k, v in counted().items() if k.startswith("errors.")}
        without_pose = counted().get("pipeline.frames_without_pose")
        probe.destroy_node()
    finally:
        rc = node.stop()
    out = node.output()
    assert rc == 0 and "Traceback" not in out, out
    assert replay.images == len(fuzz.good_stamps) + sum(t == "/camera/rgbn/image_raw" and i is not None
                                                         for _, t, _, i in fuzz.bad), replay
    # message by message: the same frames masked, the same masks, the same targets
    assert sorted(stats.masks) == sorted(off_masks)
    for ns, msg in stats.masks.items():
        np.testing.assert_array_equal(codec.parse_mono(msg), off_masks[ns], err_msg=f"mask at {codec.fmt_ns(ns)}")
    assert targets == off_targets
    # the same rejections, by kind
    assert errors == off_skipped
    assert without_pose == "1"  # the restart's frame only: the future-stamped one moved no odometry
