"""The ``segmenter`` node: a thin rclpy adapter around :class:`~cropweed_ros.pipeline.Pipeline`.

Callbacks only read and check messages (:mod:`cropweed_ros.cdr`, :mod:`cropweed_ros.codec`) and hand frames to one worker thread,
which owns the pipeline (it is not thread-safe), feeds it the odometry received so far and
publishes the results with the input image's header. Policies: ``latest`` (live; one pending
frame, a newer frame replaces it and the replaced one is counted as dropped) and ``lockstep``
(replay; every frame in order, KEEP_ALL/RELIABLE inputs, nothing dropped). Bad input is logged
(throttled per kind), counted in /diagnostics, and the node goes on with the next message.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import (
    SetParametersResult,
)
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from .. import cdr, codec
from ..codec import CodecError, InputIssue
from ..errors import CropweedError, InputError, ModelLoadError
from ..model import default_model_path
from ..model.artifact import blob_model_note
from ..model.inference import InferenceOptions, ModelRunner, configure_threads
from ..outputs import OUTPUT_TOPICS, output_messages
from ..pipeline import FrameResult, Pipeline
from ..pipeline.feeder import Admitted, Event, FrameFeeder, Rejected
from ..pipeline.lockstep import odometry_ready
from ..types import Pose2D
from .entry import run_node
from .pairing import LatestMailbox, Mailbox, QueueMailbox
from .parameters import coerce, declare_dataclass
from .params import PARAM_SPECS, SegmenterParams, check_params, validate_value
from .stats import HealthConfig, NodeStats, health

__all__ = ["SegmenterNode", "main", "load_runner", "NODE_NAME", "frame_status_json"]

NODE_NAME = "segmenter"
LOG_THROTTLE_S = 2.0


@dataclass(frozen=True)
class _Job:
    """An admitted input frame waiting for the worker."""

    frame: Admitted
    received: float  # monotonic time of arrival

    @property
    def stamp(self) -> float:
        return self.frame.stamp


def load_runner(params: SegmenterParams) -> ModelRunner:
    """Load the model the parameters name ('' = the shipped default); ModelLoadError when unusable."""
    configure_threads(params.threads)
    try:
        path = Path(params.model_path) if params.model_path else default_model_path()
    except OSError as err:  # ament_index_python raises OSError when AMENT_PREFIX_PATH is unset
        raise ModelLoadError(f"shipped model not found ({err}); set the model_path parameter") from err
    options = InferenceOptions(backend=params.backend, precision=params.precision)  # type: ignore[arg-type]
    return ModelRunner.from_artifact(path, params.device, expect_channels=4, options=options)


def _trim_heap() -> None:
    """Give freed heap pages back to the OS (glibc ``malloc_trim``; a no-op elsewhere). The rmw
    buffer and the Python bytes of one oversized image grow the heap by twice its size, and glibc
    keeps freed pages below the top of the heap: measured over DDS with one 6000x4000 rgba8 image,
    the node stayed 210 MB larger untrimmed, 118 MB trimmed in the callback and at the next image,
    and +27 MB with the shipped Fast DDS profile too (whose readers free each payload once taken)."""
    try:
        import ctypes
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


def _name_os_thread(name: str) -> None:
    """Give the calling thread an OS-level name (Linux prctl PR_SET_NAME; a no-op elsewhere):
    Python 3.11's thread names stay inside Python."""
    try:
        import ctypes
        libc = ctypes.CDLL(None)
        libc.prctl(15, name.encode()[:15], 0, 0, 0)
    except (OSError, AttributeError):
        pass


class SegmenterNode(Node):
    """Crop/weed segmentation of a 4-channel camera stream; see docs/node.md for the interface."""

    def __init__(self, runner: ModelRunner | None = None, **node_kwargs: Any) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.params = self._declare_parameters()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        p = self.params
        self.runner = runner if runner is not None else load_runner(p)
        self.pipeline = Pipeline(self.runner, p.pipeline_config())
        self.stats = NodeStats()
        self.stats.window_s = p.diagnostics_window
        self._last_seq: dict[str, int] = {}  # per input topic: the last DDS publication sequence number
        self._trim_pending = False  # an oversized image came: trim the heap once its buffer is freed
        self._loggers: dict[str, Any] = {}
        self._lockstep = p.policy == "lockstep"
        self._mailbox: Mailbox[_Job] = QueueMailbox() if self._lockstep else LatestMailbox()
        self.feeder = FrameFeeder(p.feeder_config())  # admission: the same rules as cropweed process
        self._odom_cond = threading.Condition()
        self._odom_pending: deque[Pose2D] = deque(maxlen=4096)
        self._odom_latest = -math.inf
        self._odom_absent = False  # lockstep: waited once and no odometry came
        self._odom_received = 0  # odometry messages that reached the callback (diagnostics)
        self._pending_cfg: SegmenterParams | None = None
        self._pipe_counters: dict[str, Any] = {}

        in_qos, out_qos = self._qos()
        # no QoS event handlers on the outputs: rclpy's default pair per publisher (incompatible QoS,
        # incompatible type) puts 12 more waitables into every executor wake-up (40-120 us of CPU per
        # callback, measured with the executor probe at git tag research-variants); a subscriber with an incompatible QoS still reports
        # it on its side, and the inputs keep theirs
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        types = {"labels": Image, "overlay": Image, "targets": PoseArray, "markers": MarkerArray,
                 "target_data": PointCloud2}
        self._outputs = {key: self.create_publisher(types[key], "~/" + name, out_qos, event_callbacks=quiet)
                         for key, name in OUTPUT_TOPICS.items()}
        self.pub_mask, self.pub_overlay = self._outputs["labels"], self._outputs["overlay"]
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10, event_callbacks=quiet)
        # one verdict per camera image (docs/node.md): a lockstep replay goes on at once after a rejection
        self.pub_status = self.create_publisher(String, "~/frame_status", out_qos, event_callbacks=quiet)
        # inputs arrive as CDR bytes (raw=True) read by cdr: no rclpy message objects, pixels not
        # copied. Two-argument callbacks: rclpy then passes the message info (DDS sequence numbers:
        # lost frames)
        if p.input_mode == "rgbn":
            self.create_subscription(Image, p.image_topic, lambda m, i: self._on_rgbn(m, i), in_qos, raw=True)  # type: ignore[arg-type,misc]
            self.create_subscription(CameraInfo, p.camera_info_topic, self._on_camera_info, in_qos, raw=True)
        else:
            self.create_subscription(Image, p.rgb_topic, lambda m, i: self._on_rgb(m, i), in_qos, raw=True)  # type: ignore[arg-type,misc]
            self.create_subscription(Image, p.nir_topic, lambda m, i: self._on_nir(m, i), in_qos, raw=True)  # type: ignore[arg-type,misc]
            self.create_subscription(CameraInfo, p.rgb_camera_info_topic, self._on_camera_info, in_qos, raw=True)
        odom_qos = in_qos if self._lockstep else QoSProfile(depth=100, reliability=in_qos.reliability)
        self.create_subscription(Odometry, p.odom_topic, self._on_odom, odom_qos, raw=True)
        # on the steady clock: with use_sim_time the ROS clock stops when a replay pauses or ends,
        # and /diagnostics must go on reporting (the frames still being processed, a stalled input)
        self.create_timer(p.diagnostics_period, self.publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))

        self._worker = threading.Thread(target=self._work, name="segmenter_worker", daemon=True)
        self._worker.start()
        meta = self.runner.meta
        note = blob_model_note(meta)
        if note:
            self.get_logger().warning(note)
        # logged by entry.run_node once the executor spins (a Ctrl-C after it is a clean stop)
        self.ready_message = (
            f"ready: policy {p.policy}, input {p.input_mode}, model {meta.network.in_channels}ch "
            f"seq {self.runner.seq_len} at {meta.ground_resolution_m * 1e3:.2f} mm/px, device {p.device}")

    # --- parameters -------------------------------------------------------------------------------

    def _declare_parameters(self) -> SegmenterParams:
        return check_params(SegmenterParams(**declare_dataclass(self, SegmenterParams, PARAM_SPECS)))

    def _on_set_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        changes: dict[str, Any] = {}
        for prm in params:
            value = prm.value
            if prm.name in changes or not hasattr(self.params, prm.name):
                return SetParametersResult(successful=False, reason=f"unknown parameter {prm.name!r}")
            value = coerce(getattr(self.params, prm.name), value)
            reason = validate_value(prm.name, value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            changes[prm.name] = value
        if not hasattr(self, "pipeline"):  # still declaring: nothing to apply yet
            return SetParametersResult(successful=True)
        self.params = dataclasses.replace(self.params, **changes)
        self.feeder.set_pair_tolerance(self.params.pair_tolerance)
        self._pending_cfg = self.params  # the worker applies it between frames
        return SetParametersResult(successful=True)

    def _qos(self) -> tuple[QoSProfile, QoSProfile]:
        p = self.params
        if self._lockstep:
            keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
            return keep_all, keep_all
        rel = ReliabilityPolicy.RELIABLE if p.qos_reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT
        return QoSProfile(depth=p.qos_depth, reliability=rel), QoSProfile(depth=10)

    # --- input callbacks ----------------------------------------------------------------------------

    def _fail(self, kind: str, message: str, *, error: bool = True) -> None:
        """Count and log (throttled per kind) one problem with the input or the processing."""
        (self.stats.on_error if error else self.stats.on_warning)(kind)
        logger = self._loggers.get(kind)
        if logger is None:
            logger = self._loggers[kind] = self.get_logger().get_child(kind)
        logger.warning(message, throttle_duration_sec=LOG_THROTTLE_S)

    def _read(self, reader: Callable[[bytes, str], Any], raw: bytes, topic: str) -> Any:
        """The message read from its CDR bytes, or None (counted and logged) when they do not decode."""
        try:
            return reader(raw, topic)
        except CodecError as err:
            self._fail(err.issue.value, str(err))
            if reader is cdr.read_image:
                self._frame_status(err.stamp_ns, topic, err.issue.value, str(err))
            return None

    def _on_camera_info(self, raw: bytes) -> None:
        msg = self._read(cdr.read_camera_info, raw, self.feeder.cfg.info_topic)
        if msg is not None:
            self._take(self.feeder.on_camera_info(msg))  # the first frame may have waited for it

    def _on_odom(self, raw: bytes) -> None:
        self._odom_received += 1
        msg = self._read(cdr.read_odometry, raw, self.feeder.cfg.odom_topic)
        if msg is None:
            return
        got = self.feeder.on_odometry(msg)
        if isinstance(got, Rejected):
            self._fail(got.issue.value, got.message)
            return
        with self._odom_cond:
            self._odom_pending.append(got)
            self._odom_latest = max(self._odom_latest, got.stamp)
            self._odom_cond.notify_all()

    def _on_rgbn(self, raw: bytes, info: Any = None) -> None:
        self._on_image(raw, info, self.params.image_topic, self.feeder.on_image)

    def _on_rgb(self, raw: bytes, info: Any = None) -> None:
        self._on_image(raw, info, self.params.rgb_topic, self.feeder.on_rgb)

    def _on_nir(self, raw: bytes, info: Any = None) -> None:
        self._on_image(raw, info, self.params.nir_topic, self.feeder.on_nir)

    def _on_image(self, raw: bytes, info: Any, topic: str, feed: Callable[[Any], Sequence[Event]]) -> None:
        if self._trim_pending:  # the oversized message of an earlier call is freed by now
            self._trim_pending = False
            _trim_heap()
        self._count_lost(topic, info)
        msg = self._read(cdr.read_image, raw, topic)
        if msg is not None:
            self._take(feed(msg))
        if len(raw) > 4 * self.params.max_image_pixels + 4096:  # larger than any frame admitted
            del msg
            _trim_heap()  # rmw's serialised buffer
            self._trim_pending = True  # and ``raw`` itself, which rclpy frees after this call

    def _count_lost(self, topic: str, info: Any) -> None:
        """Frames the middleware dropped before the callback (a full subscription queue at a fast
        replay, a lossy link): gaps in the publisher's sequence numbers, counted as dropped.lost.
        One publisher per image topic is assumed (a second one's numbers interleave)."""
        seq = info.get("publication_sequence_number") if isinstance(info, dict) else None
        if not isinstance(seq, int) or seq <= 0:
            return
        last = self._last_seq.get(topic)
        self._last_seq[topic] = seq
        if last is not None and seq > last + 1:
            for _ in range(seq - last - 1):
                self.stats.on_dropped("lost")
            self._fail("lost", f"{topic}: {seq - last - 1} message(s) lost before the node (publisher "
                               f"sequence {last} -> {seq}); subscription queue full?", error=False)

    def _take(self, events: Sequence[Event]) -> None:
        """Count what the feeder rejected; hand admitted frames to the worker."""
        self.stats.set_received(self.feeder.frames_in)
        for ev in events:
            if isinstance(ev, Rejected):
                if ev.topic in (self.params.image_topic, self.params.rgb_topic, self.params.nir_topic):
                    self._frame_status(ev.stamp_ns, ev.topic, ev.issue.value, ev.message)
                if ev.issue is InputIssue.UNPAIRED:
                    self.stats.on_dropped("unpaired")
                    self._fail("unpaired", ev.message, error=False)
                else:
                    self._fail(ev.issue.value, ev.message)
                continue
            if ev.restart:
                self._fail("time_backwards", f"{ev.topic}: time went back to {ev.stamp:.6f} s (bag loop?); "
                                             "history reset", error=False)
            dropped = self._mailbox.put(_Job(ev, time.monotonic()))
            # hand the GIL over now: otherwise the executor's next callbacks (the odometry and
            # CameraInfo that come with the image) keep it and the woken worker waits for the 5 ms
            # switch interval: 3.8 ms from arrival to processing without this, 0.1-0.5 ms with it
            time.sleep(0)
            if dropped is not None:
                self.stats.on_dropped("busy")
                self._frame_status(dropped.frame.stamp_ns, dropped.frame.topic, "busy",
                                   "dropped: a newer frame came while it waited (policy latest)")

    # --- worker -------------------------------------------------------------------------------------

    def _work(self) -> None:
        _name_os_thread("cw_worker")  # so that top -H, py-spy and bench_node tell it from the executor
        while not self._mailbox.closed:
            job = self._mailbox.get(timeout=0.2)
            if job is None:
                continue
            try:
                self._process(job)
            except CropweedError as err:
                self._fail(type(err).__name__, f"frame at {job.stamp:.6f} s: {err}")
                self._frame_status(job.frame.stamp_ns, job.frame.topic, type(err).__name__, str(err))
            except Exception as err:  # the node must survive anything a frame can trigger
                self._fail("internal", f"frame at {job.stamp:.6f} s: unexpected {type(err).__name__}: {err}")
                self._frame_status(job.frame.stamp_ns, job.frame.topic, "internal", f"{type(err).__name__}: {err}")

    def _feed_odometry(self, stamp: float) -> None:
        with self._odom_cond:
            # lockstep: the odometry right after the stamp is on its way (the replay sends it before
            # waiting for this mask); a stream without any odometry is waited for only once
            if self._lockstep and (self._odom_latest > -math.inf or not self._odom_absent):
                got = self._odom_cond.wait_for(
                    lambda: odometry_ready(self._odom_latest, stamp) or self._mailbox.closed, self.params.odom_wait)
                self._odom_absent = not got and self._odom_latest == -math.inf
            poses = list(self._odom_pending)
            self._odom_pending.clear()
        for pose in poses:
            try:
                event = self.pipeline.add_odometry(pose)
            except InputError as err:
                self._fail("odometry", str(err))
                continue
            if event is not None:
                self._fail(f"odom_{event.kind}", event.detail, error=False)

    def _apply_pending_config(self) -> None:
        p, self._pending_cfg = self._pending_cfg, None
        if p is not None:
            self.pipeline.cfg = dataclasses.replace(
                self.pipeline.cfg, min_weed_area_m2=p.min_target_area, safety_distance_m=p.safety_distance,
                withhold_near_crop=p.withhold_near_crop, max_latency_s=p.max_latency)

    def _process(self, job: _Job) -> FrameResult:
        started = time.monotonic()
        self._apply_pending_config()
        frame = job.frame.frame()
        now = None if self._lockstep else self.get_clock().now().nanoseconds * 1e-9
        # the odometry is fed (in lockstep: waited for) when the pipeline needs the pose, which for
        # most models is after the model ran: the odometry after the stamp arrives meanwhile
        result = self.pipeline.process(frame, now, before_pose=lambda: self._feed_odometry(job.stamp))
        self._publish(job, result)
        for w in result.warnings:
            self._fail(w.kind.value, w.message, error=False)
        done_wall = time.monotonic()
        stamp_latency = self.get_clock().now().nanoseconds * 1e-9 - job.stamp
        need = max(self.runner.seq_len - 1, 1)
        self.stats.on_processed(result.model_ms, result.total_ms, done_wall - job.received, stamp_latency,
                                result.history_fill / need, started - job.received)
        self._pipe_counters = self.pipeline.counters.as_dict()
        # last: anything above that raises gets the failure verdict in _work instead, never two
        self._frame_status(job.frame.stamp_ns, job.frame.topic, "", "", result)
        return result

    def _publish(self, job: _Job, result: FrameResult) -> None:
        """Every output built by the codec (the bytes ``cropweed process`` writes), stamped with the
        input's own stamp to the nanosecond."""
        f = job.frame
        overlay = self.params.publish_overlay and self.pub_overlay.get_subscription_count() > 0
        for key, msg in output_messages(result, f.image, f.stamp_ns, f.frame_id, self.params.odom_frame,
                                        overlay=overlay):
            self._outputs[key].publish(codec.serialize(msg))

    def _frame_status(self, stamp_ns: int | None, topic: str, reason: str, message: str,
                      result: FrameResult | None = None) -> None:
        """``~/frame_status``: the verdict on one camera image, as JSON (docs/node.md)."""
        self.pub_status.publish(String(data=frame_status_json(stamp_ns, topic, reason, message, result)))

    # --- diagnostics --------------------------------------------------------------------------------

    def diagnostics_report(self) -> codec.DiagnosticReport:
        snap = self.stats.snapshot(new_period=True)
        values: list[tuple[str, str]] = [
            ("frames received", str(snap.received)),
            ("frames processed", str(snap.processed)),
            ("frames dropped", str(snap.dropped_total)),
            ("odometry received", str(self._odom_received)),
            ("errors", str(snap.errors_total)),
            ("rate (Hz)", f"{snap.rate_hz:.2f}"),
            ("model latency (ms)", f"{snap.model_ms:.1f}"),
            ("pipeline latency (ms)", f"{snap.total_ms:.1f}"),
            ("end-to-end latency (ms)", f"{snap.latency_ms:.1f}"),
            ("queue wait (ms)", f"{snap.queue_ms:.1f}"),
            ("stamp-to-publish latency (ms)", f"{snap.stamp_latency_ms:.1f}" if abs(snap.stamp_latency_ms) < 3.6e6
             else "n/a: stamps are not on the node's clock (a replay? use_sim_time:=true with /clock)"),
            ("history fill", f"{snap.history_fill:.2f}"),
            ("queue", str(len(self._mailbox))),  # type: ignore[arg-type]
            ("policy", self.params.policy),
        ]
        values += [(f"dropped.{k}", str(v)) for k, v in sorted(snap.dropped.items())]
        values += [(f"errors.{k}", str(v)) for k, v in sorted(snap.errors.items())]
        values += [(f"warnings.{k}", str(v)) for k, v in sorted(snap.warnings.items())]
        values += [(f"pipeline.{k}", str(v)) for k, v in dict(self._pipe_counters).items()]
        level, message = health(snap, HealthConfig(window_s=self.params.diagnostics_window,
                                                   min_rate_hz=self.params.min_rate, lockstep=self._lockstep,
                                                   stall_timeout_s=self.params.stall_timeout_s))
        return codec.DiagnosticReport(f"{self.get_name()}: segmentation", level, message,
                                      self.get_fully_qualified_name(), tuple(values))

    def publish_diagnostics(self) -> None:
        self.pub_diag.publish(codec.serialize(codec.diagnostic_array_msg([self.diagnostics_report()],
                                                                         self.get_clock().now().nanoseconds)))

    def destroy_node(self) -> None:
        self._mailbox.close()
        with self._odom_cond:
            self._odom_cond.notify_all()
        if self._worker.is_alive():
            self._worker.join(timeout=5.0)
        super().destroy_node()


def frame_status_json(stamp_ns: int | None, topic: str, reason: str, message: str,
                      result: FrameResult | None = None) -> str:
    """One image's verdict: ``accepted`` (a mask was published) with its target counts, and the
    reason a frame got no mask (``rejected``: the input issue) or a mask without targets
    (``stale``, ``no_pose``); ``stamp_ns`` is null when the header could not be read."""
    doc: dict[str, Any] = {"stamp_ns": stamp_ns, "topic": topic, "accepted": result is not None,
                           "reason": reason, "message": message, "targets": 0, "withheld": 0}
    if result is not None:
        doc.update(targets=len(result.targets), withheld=len(result.withheld_targets))
        if result.warnings:
            doc.update(reason=result.warnings[0].kind.value, message=result.warnings[0].message)
        else:
            doc.update(reason="ok")
    return json.dumps(doc)


def _arg_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=NODE_NAME,
        description="Crop/weed segmentation node (ROS 2). Parameters are ROS parameters: "
                    "--ros-args -p model_path:=FILE -p policy:=lockstep, or --params-file "
                    "config/segmenter.yaml. Parameters and defaults: " + ", ".join(
                        f"{f.name}={getattr(SegmenterParams(), f.name)!r}"
                        for f in dataclasses.fields(SegmenterParams)))
    return parser


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run cropweed_ros segmenter``; returns the exit status."""
    return run_node(NODE_NAME, SegmenterNode, _arg_parser(), sys.argv if args is None else args)


if __name__ == "__main__":
    sys.exit(main())
