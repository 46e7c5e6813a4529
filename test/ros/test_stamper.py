"""The stamper through the real middleware: segmenter and stamper as their own processes, oracle
targets (true weed positions of a simulated drive) published as the segmenter's target data, plus
odometry; every targeted weed is stamped exactly once and no crop is hit."""
from __future__ import annotations

import dataclasses
import os
import re
import sys
import threading
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("visualization_msgs")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from cropweed_ros import codec  # noqa: E402
from cropweed_ros.actuator.fieldscore import drive_for, oracle_batches, run_schedule, score_drive  # noqa: E402
from cropweed_ros.actuator.scheduler import Scheduler, SchedulerConfig, Trigger  # noqa: E402
from cropweed_ros.errors import BagError  # noqa: E402
from cropweed_ros.pipeline import WeedTarget  # noqa: E402
from cropweed_ros.ros.convert import to_rclpy  # noqa: E402
from cropweed_ros.ros.launcher import resolve_executable  # noqa: E402
from cropweed_ros.ros.stamper import (  # noqa: E402
    stamper_params_for,
    targets_from_data,
    trigger_from_message,
    trigger_message,
)
from cropweed_ros.sim.config import preset  # noqa: E402
from cropweed_ros.sim.simulator import Simulator  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from nodetools import wait_for  # noqa: E402
from proc import NodeProcess  # noqa: E402

KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
CFG = SchedulerConfig(tool_reach=0.3)
N_FRAMES = 8


def _weed_targets(batch) -> list[WeedTarget]:
    return [WeedTarget(t.id, t.x, t.y, 1e-4, 1.0, False, t.stamp, 1, 0.0, 0.0) for t in batch.targets]


def test_target_data_and_trigger_conversion() -> None:
    targets = [WeedTarget(3, 1.0, -0.2, 2e-4, 0.9, False, 5.0, 2, 10.0, 20.0),
               WeedTarget(4, 1.5, 0.1, 2e-4, 0.8, True, 5.0, 1, 30.0, 20.0)]
    msg = to_rclpy(codec.targets_msg(targets, codec.sec_to_ns(5.0), "odom"))  # nothing withheld
    parsed, near = targets_from_data(msg, "odom")
    assert [(t.id, t.x, t.y, t.near_crop) for t in parsed] == [(3, 1.0, -0.2, False), (4, 1.5, 0.1, True)]
    assert near == 1 and parsed[0].stamp == pytest.approx(5.0)
    both = [targets[0], dataclasses.replace(targets[1], withheld=True)]
    held = to_rclpy(codec.targets_msg(both, codec.sec_to_ns(5.0), "odom"))
    assert [t.id for t in targets_from_data(held, "odom")[0]] == [3]  # a withheld target is never scheduled
    records = codec.parse_targets(held)
    assert [(r.id, r.near_crop, r.withheld) for r in records] == [(3, False, False), (4, True, True)]
    with pytest.raises(codec.CodecError, match="frame 'map', expected 'odom'"):
        targets_from_data(to_rclpy(codec.targets_msg(targets, codec.sec_to_ns(5.0), "map")), "odom")
    trig = Trigger(3, 10.0, 10.1, 1.0, -0.2, -0.19, 9.98)
    assert trigger_from_message(trigger_message(trig)) == trig


@pytest.mark.ros
@pytest.mark.slow
def test_stamper_over_dds_stamps_every_weed_once(tiny_model: Path, ros_env, tmp_path: Path,
                                                 rclpy_context: object) -> None:
    sim = Simulator(preset("bonn2016", "arrangement").with_overrides(
        **{"camera.width": 128, "camera.height": 96}), seed=4)
    drive = drive_for(sim, N_FRAMES, CFG)
    batches = oracle_batches(drive, latency=0.0, tool_radius=CFG.tool_radius)
    targeted = {t.id for b in batches for t in b.targets}
    assert len(targeted) >= 8
    offline = run_schedule(batches, drive.odometry, Scheduler(CFG))

    seg = NodeProcess(resolve_executable("segmenter"), {"model_path": tiny_model, "policy": "lockstep"},
                      ros_env, tmp_path / "segmenter.log")
    stamper = NodeProcess(resolve_executable("stamper"), stamper_params_for(CFG, diagnostics_period=0.1), ros_env,
                          tmp_path / "stamper.log")
    try:
        seg.wait_ready(40.0)
        stamper.wait_ready(40.0)
        probe = rclpy.create_node("stamper_probe", context=rclpy_context)
        triggers: list[Trigger] = []
        diag: dict[str, str] = {}

        def on_diag(msg: DiagnosticArray) -> None:
            for r in codec.parse_diagnostic_array(msg):
                if r.name.startswith("stamper:"):
                    diag.clear()
                    diag.update(dict(r.values))

        probe.create_subscription(String, "/stamper/triggers", lambda m: triggers.append(trigger_from_message(m)),
                                  KEEP_ALL)
        probe.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
        pub_targets = probe.create_publisher(PointCloud2, "/segmenter/targets", KEEP_ALL)
        pub_odom = probe.create_publisher(Odometry, "/odom", KEEP_ALL)
        ex = SingleThreadedExecutor(context=rclpy_context)
        ex.add_node(probe)
        spinner = threading.Thread(target=ex.spin, daemon=True)
        spinner.start()
        wait_for(lambda: pub_targets.get_subscription_count() > 0 and pub_odom.get_subscription_count() > 1,
                 timeout=20.0, what="stamper (targets, odom) and segmenter (odom) subscriptions")
        # the stamper listens where the segmenter publishes: its targets topic has both publishers
        wait_for(lambda: probe.count_publishers("/segmenter/targets") == 2, timeout=10.0,
                 what="segmenter + probe publishing /segmenter/targets")
        # and it reads no visual marker
        assert probe.count_subscribers("/segmenter/markers") == 0

        pending = sorted(batches, key=lambda b: b.available)
        i = 0
        for pose in drive.odometry:
            while i < len(pending) and pending[i].available <= pose.stamp:
                pub_targets.publish(to_rclpy(codec.targets_msg(_weed_targets(pending[i]),
                                                               codec.sec_to_ns(pending[i].available), "odom")))
                i += 1
            pub_odom.publish(to_rclpy(codec.odometry_msg(pose)))
            time.sleep(0.002)  # keep targets and odometry in order across the two topics
        n_odom = str(len(drive.odometry))
        wait_for(lambda: diag.get("odometry") == n_odom and len(triggers) == int(diag.get("fired", -1)),
                 timeout=20.0, what=f"the stamper to take all {n_odom} odometry messages")
        ex.shutdown()
        spinner.join(5.0)
        probe.destroy_node()
    finally:
        rc_stamper, rc_seg = stamper.stop(), seg.stop()

    ids = [t.id for t in triggers]
    assert len(ids) == len(set(ids)), "a target fired twice"
    score, stamps = score_drive("dds", triggers, drive, CFG)
    covered: dict[int, int] = {}
    for s in stamps:
        for w in s.weeds:
            covered[w] = covered.get(w, 0) + 1
    assert all(covered.get(w) == 1 for w in targeted), {w: covered.get(w) for w in targeted}
    assert score.crops_hit == 0 and score.on_soil == 0
    # the node decides exactly what the library decides offline
    assert ids == [t.id for t in offline]
    for a, b in zip(triggers, offline, strict=True):
        assert a.fire_time == pytest.approx(b.fire_time, abs=1e-6)
    for rc, proc in ((rc_stamper, stamper), (rc_seg, seg)):
        assert rc == 0, proc.output()
        assert "Traceback" not in proc.output(), proc.output()


def test_node_parameters_in_process(rclpy_context: object) -> None:
    from rclpy.parameter import Parameter

    from cropweed_ros.errors import ConfigError
    from cropweed_ros.ros.stamper import StamperNode

    node = StamperNode(context=rclpy_context, parameter_overrides=[Parameter("tool_offset_x", value=0.5)])
    try:
        assert node.scheduler.cfg.tool_offset_x == 0.5
        desc = node.describe_parameter("tool_radius")
        assert (desc.floating_point_range[0].from_value, desc.floating_point_range[0].to_value) == (0.001, 0.5)
        assert node.describe_parameter("targets_topic").read_only
        ok = node.set_parameters([Parameter("actuation_delay", value=0.2)])[0]
        assert ok.successful and node.scheduler.cfg.actuation_delay == 0.2
        bad = node.set_parameters([Parameter("tool_radius", value=0.9)])[0]
        assert not bad.successful and node.scheduler.cfg.tool_radius == 0.015
        report = dict(node.diagnostics_report().values)
        assert report["fired"] == "0" and report["odometry"] == "0"
    finally:
        node.destroy_node()
    with pytest.raises(ConfigError, match="tool_radius"):
        StamperNode(context=rclpy_context, parameter_overrides=[Parameter("tool_radius", value=0.0)])
    with pytest.raises(ConfigError, match=r"tool_radus \(did you mean tool_radius\?\)"):
        StamperNode(context=rclpy_context, parameter_overrides=[Parameter("tool_radus", value=0.02)])


def test_fieldtest_via_node_gets_every_pose(tiny_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`cropweed fieldtest --via-node`: a lockstep replay through real segmenter and stamper processes.
    Every odometry message reaches the stamper, the segmenter has a pose for its frames (else the
    run fails: without the shipped DDS profile in the replaying process, frames lost their pose and
    the drive scored no stamps at all), and the node logs outlive the temporary bag folder."""
    from cropweed_ros.commands.fieldtest import field_test

    for var in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE"):
        monkeypatch.setenv(var, os.environ.get(var, ""))  # run_nodes_on_bag sets them; restored after
    # 512x384 RGB+NIR frames (786 KB) do not fit Fast DDS's default 512 KiB shared-memory segment
    sim = Simulator(preset("bonn2016", "arrangement"), seed=4)
    try:
        score, _, drive = field_test("dds", sim, N_FRAMES, CFG, model=tiny_model, via_node=True,
                                     logs=tmp_path / "logs", node_timeout=30.0)
    except BagError as err:
        # known, not ours to fix: in about 1 run of 8 on the 2-core CI VM, Fast DDS stops delivering the
        # segmenter's target messages to the stamper after the first (the stamper's executor runs on,
        # odometry arrives). The run then fails loudly, as it should; one more try tells that apart
        # from a regression, which fails every time
        if not re.search(r"saw (\d+) of \1 odometry messages and \d+ of \d+ target messages, and the segmenter "
                         r"reported (\d+) of \2 frames", str(err)):
            raise
        score, _, drive = field_test("dds", sim, N_FRAMES, CFG, model=tiny_model, via_node=True,
                                     logs=tmp_path / "logs", node_timeout=30.0)
    assert score.counters["odometry"] == len(drive.odometry)
    assert score.counters["target messages"] == N_FRAMES
    for log in ("segmenter.log", "stamper.log"):
        text = (tmp_path / "logs" / log).read_text()
        assert "ready" in text and "Traceback" not in text, text
