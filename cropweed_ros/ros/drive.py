"""The demo's drive through the real node: the ``segmenter`` started as its own process, a bag
replayed into it in lockstep over Fast DDS, and what it published collected here."""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2

from .. import codec
from ..bags.process import TargetTally
from .launcher import NodeProcess, loopback_env, resolve_executable, use_shipped_dds_profile
from .replay import BagReplayer, spin_for

__all__ = ["NodeDrive", "drive_through_node"]


@dataclass(frozen=True)
class NodeDrive:
    """What came back from the node: masks by image stamp (ns), published target ids -> odom
    (x, y), the distinct ids published and withheld, the replay's seconds and the node's figures."""

    masks: dict[int, np.ndarray]
    targets: dict[int, tuple[float, float]]
    tally: TargetTally
    seconds: float
    details: dict[str, Any]


def drive_through_node(bag: Path, model: Path, log: Path, timeout: float) -> NodeDrive:
    """Start the real segmenter process (its output in ``log``) and replay ``bag`` into it in
    lockstep over Fast DDS; what came back."""
    env = loopback_env()
    use_shipped_dds_profile()  # this process replays the camera images
    exe = resolve_executable("segmenter")
    print(f"  starting the node: {exe.describe()}")
    print(f"  DDS on loopback, domain {env['ROS_DOMAIN_ID']}")
    proc = NodeProcess(exe, {"model_path": str(model), "policy": "lockstep"}, env, log)
    ctx = rclpy.context.Context()
    try:
        proc.wait_ready(timeout)
        rclpy.init(context=ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
        node = rclpy.create_node("cropweed_demo", context=ctx)
        keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        lock = threading.Lock()
        targets: dict[int, tuple[float, float]] = {}
        tally = TargetTally()
        diags: list[dict[str, str]] = []

        def on_targets(msg: Any) -> None:  # the target data (the markers are for RViz)
            with lock:
                got = codec.parse_targets(msg)
                tally.add(got)  # withheld ones are counted apart, never as published
                targets.update({t.id: (t.x, t.y) for t in got if not t.withheld})

        def on_diag(msg: Any) -> None:
            for rep in codec.parse_diagnostic_array(msg):
                if rep.name.endswith("segmentation"):
                    with lock:
                        diags.append(dict(rep.values))

        targets_sub = node.create_subscription(PointCloud2, "/segmenter/targets", on_targets, keep_all)
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, keep_all)
        end = time.monotonic() + timeout  # the replayer waits for its own topics only
        while targets_sub.get_publisher_count() == 0 and time.monotonic() < end:
            time.sleep(0.05)
        replayer = BagReplayer(node, bag, lockstep=True, keep_masks=True, timeout=timeout, progress=True)
        t0 = time.perf_counter()
        stats = replayer.run()
        seconds = time.perf_counter() - t0
        masks = {k: codec.parse_mono(m) for k, m in replayer.masks.items()}
        spin_for(node, ctx, 1.5)  # one more /diagnostics period, for the summary
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        rc = proc.stop()
    with lock:
        per_period = [d for d in diags if float(d.get("rate (Hz)", "0")) > 0]
    details: dict[str, Any] = {"executable": exe.describe(), "replay": stats.summary(), "node_exit_code": rc}
    for key in ("model latency (ms)", "pipeline latency (ms)", "end-to-end latency (ms)"):
        vals = [float(d[key]) for d in per_period if key in d]
        if vals:
            details[key] = round(float(np.mean(vals)), 1)
    if diags:
        details["frames processed"] = int(diags[-1].get("frames processed", "0"))
        details["errors"] = int(diags[-1].get("errors", "0"))
    with lock:
        return NodeDrive(masks, dict(targets), tally, seconds, details)
