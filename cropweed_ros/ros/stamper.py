"""The ``stamper`` node: weed targets + odometry -> one stamp trigger per weed (a reference scheduler).

A thin rclpy adapter around :class:`~cropweed_ros.actuator.scheduler.Scheduler`. It subscribes to
the segmenter's ``~/targets`` (target data: id, position in the odometry frame, near-crop and
withheld flags per target, :func:`cropweed_ros.codec.targets_msg`; no visual marker is read) and to
``/odom``; every odometry message is one planning
step at its stamp. Each stamp is published once on ``~/triggers`` as ``std_msgs/String`` holding
JSON ``{"id", "fire_time", "impact_time", "x", "y", "lateral", "planned_at"}`` (seconds on the
odometry clock, metres: target in odom, stamp's lateral position in base_link). Counters go to
``/diagnostics``. See docs/actuator.md.

:func:`run_nodes_on_bag` runs segmenter + stamper processes over DDS on a replayed bag (used by
``cropweed fieldtest --via-node``).
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import (
    SetParametersResult,
)
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from .. import codec
from ..actuator.params import STAMPER_SPECS, StamperParams, check_stamper_params, validate_stamper_value
from ..actuator.scheduler import Scheduler, SchedulerConfig, Target, Trigger
from ..errors import BagError, ConfigError, CropweedError, InputError
from ..types import CameraMount
from .entry import run_node
from .launcher import NodeProcess, loopback_env, resolve_executable, use_shipped_dds_profile
from .parameters import coerce, declare_dataclass

__all__ = ["StamperNode", "main", "NODE_NAME", "targets_from_data", "trigger_message",
           "trigger_from_message", "run_nodes_on_bag"]

NODE_NAME = "stamper"
LOG_THROTTLE_S = 2.0


def targets_from_data(msg: Any, odom_frame: str, topic: str = "targets") -> tuple[list[Target], int]:
    """The segmenter's ``~/targets`` -> scheduler targets and the number flagged near a crop.

    Targets the segmenter withheld (``withheld``: near a crop, never to be treated) are left out
    here whatever ``skip_near_crop`` says; data in another frame than ``odom_frame`` raises
    ConversionError."""
    if str(msg.header.frame_id) != odom_frame:
        raise codec.CodecError(codec.InputIssue.ENCODING, f"{topic}: targets are in frame "
                                      f"{msg.header.frame_id!r}, expected {odom_frame!r}", topic)
    stamp = codec.stamp_ns(msg.header.stamp, topic) / codec.NS
    out = [Target(r.id, r.x, r.y, stamp, r.near_crop) for r in codec.parse_targets(msg, topic) if not r.withheld]
    return out, sum(t.near_crop for t in out)


def trigger_message(trigger: Trigger) -> String:
    return String(data=trigger.to_json())


def trigger_from_message(msg: String) -> Trigger:
    return Trigger.from_json(msg.data)


class StamperNode(Node):
    """Schedules one stamp per weed target; see the module docstring."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params = self._declare_parameters()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        p = self.params
        self.scheduler = Scheduler(p.scheduler_config())
        self.targets_received = 0
        self.near_crop_skipped = 0
        self.errors: dict[str, int] = {}
        self._loggers: dict[str, Any] = {}
        self._lock = threading.Lock()
        qos = QoSProfile(depth=p.qos_depth, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_trigger = self.create_publisher(
            String, p.trigger_topic, QoSProfile(history=HistoryPolicy.KEEP_ALL,
                                                reliability=ReliabilityPolicy.RELIABLE))
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(PointCloud2, p.targets_topic, self._on_targets, qos)
        self.create_subscription(Odometry, p.odom_topic, self._on_odom, qos)
        # on the steady clock: with use_sim_time the ROS clock stops when a replay pauses or ends,
        # and /diagnostics must go on reporting (the frames still being processed, a stalled input)
        self.create_timer(p.diagnostics_period, self.publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))
        c = self.scheduler.cfg
        # logged by entry.run_node once the executor spins (a Ctrl-C after it is a clean stop)
        self.ready_message = (
            f"ready: targets {p.targets_topic}, odometry {p.odom_topic}, triggers "
            f"{self.pub_trigger.topic_name}; tool {c.tool_offset_x:.3f} m behind the camera, "
            f"{c.tool_offset_y:+.3f} m left, radius {c.tool_radius:.3f} m, reach +-{c.tool_reach:.3f} m, "
            f"delay {c.actuation_delay:.3f} s")

    # --- parameters -------------------------------------------------------------------------------
    def _declare_parameters(self) -> StamperParams:
        return check_stamper_params(StamperParams(**declare_dataclass(self, StamperParams, STAMPER_SPECS)))

    def _on_set_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        changes: dict[str, Any] = {}
        for prm in params:
            value = prm.value
            value = coerce(getattr(StamperParams(), prm.name, None), value)
            reason = validate_stamper_value(prm.name, value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            changes[prm.name] = value
        if not hasattr(self, "scheduler"):  # still declaring
            return SetParametersResult(successful=True)
        new = dataclasses.replace(self.params, **changes)
        try:
            cfg = new.scheduler_config()
        except ConfigError as err:
            return SetParametersResult(successful=False, reason=str(err))
        with self._lock:
            self.params = new
            self.scheduler.cfg = cfg
        return SetParametersResult(successful=True)

    # --- callbacks ----------------------------------------------------------------------------------
    def _fail(self, kind: str, message: str) -> None:
        self.errors[kind] = self.errors.get(kind, 0) + 1
        logger = self._loggers.get(kind)
        if logger is None:
            logger = self._loggers[kind] = self.get_logger().get_child(kind)
        logger.warning(message, throttle_duration_sec=LOG_THROTTLE_S)

    def _on_targets(self, msg: PointCloud2) -> None:
        self.targets_received += 1
        try:
            targets, near = targets_from_data(msg, self.params.odom_frame, self.params.targets_topic)
            if self.params.skip_near_crop:
                self.near_crop_skipped += near
                targets = [t for t in targets if not t.near_crop]
            with self._lock:
                self.scheduler.update_targets(targets)
        except codec.CodecError as err:
            self._fail(err.kind, str(err))
        except CropweedError as err:
            self._fail(type(err).__name__, f"{self.params.targets_topic}: {err}")

    def _on_odom(self, msg: Odometry) -> None:
        try:
            pose = codec.parse_odometry(msg, self.params.odom_topic)
            with self._lock:
                resets = self.scheduler.counters.resets
                triggers = self.scheduler.add_odometry(pose)
                if self.scheduler.counters.resets != resets:
                    self._fail("odom_reset", f"{self.params.odom_topic}: odometry discontinuity at "
                                             f"{pose.stamp:.3f} s; pending targets forgotten")
        except codec.CodecError as err:
            self._fail(err.kind, str(err))
            return
        except InputError as err:
            self._fail("odometry", f"{self.params.odom_topic}: {err}")
            return
        for t in triggers:
            self.pub_trigger.publish(trigger_message(t))

    # --- diagnostics --------------------------------------------------------------------------------
    def diagnostics_report(self) -> codec.DiagnosticReport:
        with self._lock:
            counts = self.scheduler.counters.as_dict()
            pending = self.scheduler.pending
        values = [(k, str(v)) for k, v in counts.items()]
        values += [("pending", str(pending)), ("target messages", str(self.targets_received)),
                   ("near crop skipped", str(self.near_crop_skipped))]
        values += [(f"errors.{k}", str(v)) for k, v in sorted(self.errors.items())]
        if self.errors:
            level, message = 1, f"{sum(self.errors.values())} bad input(s)"
        elif counts["odometry"] == 0:
            level, message = 1, "no odometry received yet"
        else:
            level, message = 0, f"ok, {counts['fired']} stamps"
        return codec.DiagnosticReport(f"{self.get_name()}: stamp scheduler", level, message,
                                      self.get_fully_qualified_name(), tuple(values))

    def publish_diagnostics(self) -> None:
        self.pub_diag.publish(codec.serialize(codec.diagnostic_array_msg([self.diagnostics_report()],
                                                                         self.get_clock().now().nanoseconds)))


def _arg_parser() -> argparse.ArgumentParser:
    return argparse.ArgumentParser(
        prog=NODE_NAME,
        description="Reference stamp scheduler (ROS 2): weed targets + odometry -> one trigger per weed. "
                    "Parameters are ROS parameters (--ros-args -p tool_offset_x:=0.4). Parameters and "
                    "defaults: " + ", ".join(f"{f.name}={getattr(StamperParams(), f.name)!r}"
                                             for f in dataclasses.fields(StamperParams)))


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run cropweed_ros stamper``; returns the exit status."""
    return run_node(NODE_NAME, StamperNode, _arg_parser(), sys.argv if args is None else args)


# --- running the nodes on a bag ----------------------------------------------------------------------
def stamper_params_for(cfg: SchedulerConfig, **extra: Any) -> dict[str, object]:
    """ROS parameter overrides that make a stamper process use ``cfg``."""
    out: dict[str, object] = {f.name: float(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    out.update(extra)
    return out


def run_nodes_on_bag(bag: Path, model: Path, cfg: SchedulerConfig, workdir: Path, *,
                     mount: CameraMount | None = None, timeout: float = 120.0
                     ) -> tuple[list[Trigger], dict[str, int]]:
    """Replay ``bag`` in lockstep through real ``segmenter`` and ``stamper`` processes (DDS on
    loopback, a domain of this process's own) and collect the stamper's triggers and counters."""
    from rosbags.highlevel import AnyReader

    from .replay import BagReplayer

    mount = mount or CameraMount()
    with AnyReader([bag]) as reader:
        n_odom = sum(c.msgcount for c in reader.connections if c.topic == "/odom")
    domain = 100 + os.getpid() % 100
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    use_shipped_dds_profile()  # the replay below publishes the camera images from this process
    env = loopback_env(domain_id=domain)
    env.setdefault("OMP_NUM_THREADS", "1")
    seg = NodeProcess(resolve_executable("segmenter"),
                      {"model_path": model, "policy": "lockstep", "camera_height": mount.height,
                       "camera_x": mount.x, "camera_y": mount.y, "camera_yaw": mount.yaw,
                       "publish_overlay": False, "diagnostics_period": 0.2}, env, workdir / "segmenter.log")
    stamper = NodeProcess(resolve_executable(NODE_NAME), stamper_params_for(cfg, diagnostics_period=0.2), env,
                          workdir / "stamper.log")
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=domain)
    triggers: list[Trigger] = []
    counts: dict[str, str] = {}
    seg_counts: dict[str, str] = {}
    cond = threading.Condition()
    try:
        seg.wait_ready(60.0)
        stamper.wait_ready(60.0)
        probe = rclpy.create_node("fieldtest_probe", context=ctx)

        def on_trigger(msg: String) -> None:
            with cond:
                triggers.append(trigger_from_message(msg))

        def on_diag(msg: DiagnosticArray) -> None:
            for r in codec.parse_diagnostic_array(msg):
                mine = counts if r.name.startswith(f"{NODE_NAME}:") else \
                    seg_counts if r.name.startswith("segmenter:") else None
                if mine is not None:
                    with cond:
                        mine.clear()
                        mine.update(dict(r.values))
                        cond.notify_all()

        keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        probe.create_subscription(String, f"/{NODE_NAME}/triggers", on_trigger, keep_all)
        probe.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
        # both nodes' /odom subscriptions matched before the first message: the graph may show the
        # stamper a moment after the segmenter, and a replay started then loses its first odometry
        stats = BagReplayer(probe, bag, lockstep=True, timeout=30.0, expect_subscribers={"/odom": 2},
                            settle=0.5).run()
        if stats.timeouts:
            raise BagError(f"{bag}: {stats.timeouts} of {stats.images} images got no mask from the segmenter")
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(probe)
        spinner = threading.Thread(target=ex.spin, daemon=True)
        spinner.start()
        end = time.monotonic() + timeout
        with cond:
            done = cond.wait_for(lambda: counts.get("odometry") == str(n_odom)
                                 and counts.get("target messages") == str(stats.images)
                                 and len(triggers) >= int(counts.get("fired", "0"))
                                 and seg_counts.get("frames processed") == str(stats.images),
                                 max(end - time.monotonic(), 0.0))
            seg_now = dict(seg_counts)
        ex.shutdown()
        spinner.join(5.0)
        if not done:
            raise BagError(f"{bag}: the stamper saw {counts.get('odometry', 0)} of {n_odom} odometry messages "
                           f"and {counts.get('target messages', 0)} of {stats.images} target messages, "
                           f"and the segmenter reported {seg_now.get('frames processed', 0)} of {stats.images} frames "
                           f"within {timeout} s; see {stamper.log}")
        blind = int(seg_now.get("pipeline.frames_without_pose", "0"))
        if blind > 1:  # the first frame may come before the odometry starts; more means none arrived
            raise BagError(f"{bag}: the segmenter had no odometry pose for {blind} of {stats.images} frames, "
                           f"so it published no targets for them ({seg_now.get('odometry received', '?')} of {n_odom} "
                           f"odometry messages reached it); "
                           f"see {seg.log}")
        probe.destroy_node()
    finally:
        stamper.stop()
        seg.stop()
        rclpy.try_shutdown(context=ctx)
    ints = {k: int(v) for k, v in counts.items() if v.lstrip("-").isdigit()}
    return triggers, ints


if __name__ == "__main__":
    sys.exit(main())
