"""The segmenter node in-process: parameters, bad inputs, policies, diagnostics (rclpy, no subprocess)."""
from __future__ import annotations

import math
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("sensor_msgs")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import serialize_message as raw  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402

from cropweed_ros import codec  # noqa: E402
from cropweed_ros.model.inference import ModelRunner  # noqa: E402
from cropweed_ros.pipeline import Pipeline  # noqa: E402
from cropweed_ros.ros.convert import to_rclpy  # noqa: E402
from cropweed_ros.ros.node import SegmenterNode  # noqa: E402
from cropweed_ros.ros.params import PARAM_SPECS, SegmenterParams  # noqa: E402
from cropweed_ros.types import Frame  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from nodetools import CAMERA, frames, pose, wait_for  # noqa: E402

pytestmark = pytest.mark.ros


class GatedRunner(ModelRunner):
    """A runner whose ``step`` waits for ``gate`` (to keep the worker busy on purpose)."""

    gate: threading.Event

    def step(self, image, past_codes):  # type: ignore[no-untyped-def]
        assert self.gate.wait(10.0)
        return super().step(image, past_codes)


class Harness:
    """A SegmenterNode plus a probe node collecting its masks, spun in a background thread."""

    def __init__(self, ctx: object, runner: ModelRunner, **params: object) -> None:
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        self.node = SegmenterNode(runner, context=ctx, parameter_overrides=overrides)
        self.probe = rclpy.create_node("probe", context=ctx)
        self.masks: list[Image] = []
        qos = rclpy.qos.QoSProfile(depth=100)
        self.probe.create_subscription(Image, "/segmenter/label_mask", self.masks.append, qos)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        wait_for(lambda: self.node.pub_mask.get_subscription_count() > 0, what="probe subscription")

    def camera_info(self) -> None:
        self.node._on_camera_info(raw(to_rclpy(codec.camera_info_msg(CAMERA, codec.sec_to_ns(0.0), "cam"))))

    def image(self, img: np.ndarray, t: float, encoding: str = "rgba8") -> Image:
        msg = to_rclpy(codec.rgbn_msg(img, codec.sec_to_ns(t), "cam", encoding))
        self.node._on_rgbn(raw(msg))
        return msg

    def odom(self, t: float) -> None:
        self.node._on_odom(raw(to_rclpy(codec.odometry_msg(pose(t)))))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.probe.destroy_node()
        self.thread.join(5.0)


@pytest.fixture(scope="module")
def runner(tiny_model: Path) -> ModelRunner:
    return ModelRunner.from_artifact(tiny_model, expect_channels=4)


@pytest.fixture()
def harness_factory(rclpy_context: object) -> Iterator:
    made: list[Harness] = []

    def make(runner: ModelRunner, **params: object) -> Harness:
        made.append(Harness(rclpy_context, runner, **params))
        return made[-1]

    yield make
    for h in made:
        h.close()


def test_parameters_declared_with_descriptors(harness_factory, runner) -> None:
    node = harness_factory(runner).node
    defaults = SegmenterParams()
    for name, spec in PARAM_SPECS.items():
        assert node.get_parameter(name).value == getattr(defaults, name)
        d = node.describe_parameters([name])[0]
        assert d.description == spec.description and d.read_only == spec.read_only
        if spec.low is not None:
            rng = d.integer_range or d.floating_point_range
            assert (rng[0].from_value, rng[0].to_value) == pytest.approx((spec.low, spec.high)), name
    assert node.params == defaults


def test_set_parameters_validated(harness_factory, runner) -> None:
    h = harness_factory(runner)
    node = h.node
    res = node.set_parameters([Parameter("policy", value="lockstep")])
    assert not res[0].successful  # read-only
    res = node.set_parameters([Parameter("pair_tolerance", value=5.0)])
    assert not res[0].successful  # out of range
    res = node.set_parameters([Parameter("max_latency", value=math.nan)])
    assert not res[0].successful
    res = node.set_parameters([Parameter("min_target_area", value=1e-3),
                               Parameter("withhold_near_crop", value=False)])
    assert all(r.successful for r in res)
    assert node.params.min_target_area == 1e-3 and not node.params.withhold_near_crop
    h.camera_info()
    h.image(frames(1)[0], 1.0)
    wait_for(lambda: len(h.masks) == 1, what="mask")
    assert node.pipeline.cfg.min_weed_area_m2 == 1e-3 and not node.pipeline.cfg.withhold_near_crop


def test_bad_parameter_override_is_a_config_error(rclpy_context, runner) -> None:
    from cropweed_ros.errors import ConfigError

    for bad in (Parameter("policy", value="fast"), Parameter("camera_height", value=-1.0),
                Parameter("threads", value="two")):
        with pytest.raises(ConfigError, match=bad.name):
            SegmenterNode(runner, context=rclpy_context, parameter_overrides=[bad]).destroy_node()


def test_masks_equal_offline_pipeline(harness_factory, runner) -> None:
    h = harness_factory(runner, policy="lockstep")
    imgs = frames(4)
    h.camera_info()
    for i, img in enumerate(imgs):
        t = 1.0 + 0.1 * i
        h.odom(t - 0.03)
        h.odom(t + 0.03)
        h.image(img, t)
    wait_for(lambda: len(h.masks) == 4, what="4 masks")
    offline = Pipeline(runner, SegmenterParams().pipeline_config())
    for i, (img, msg) in enumerate(zip(imgs, h.masks, strict=True)):
        t = 1.0 + 0.1 * i
        offline.add_odometry(pose(t - 0.03))
        offline.add_odometry(pose(t + 0.03))
        expected = offline.process(Frame(img, t, CAMERA)).labels
        assert msg.header.frame_id == "cam" and codec.stamp_ns(msg.header.stamp) / codec.NS == pytest.approx(t)
        np.testing.assert_array_equal(codec.parse_mono(msg), expected, err_msg=f"frame {i}")
    assert h.node.stats.snapshot().dropped == {}
    assert h.node.pipeline.counters.frames_without_pose == 0


def _bad_image(kind: str, good: Image) -> Image:
    if kind == "encoding":
        good.encoding = "rgb8"
    elif kind == "step":
        good.step = 10
    elif kind == "size":
        good.data = bytes(5)
    elif kind == "empty":
        good.height = good.width = 0
        good.data = b""
    return good


@pytest.mark.parametrize("kind", ["encoding", "step", "size", "empty", "odometry", "no_camera_info",
                                  "stamp_order", "duplicate", "channels_bgra_ok"])
def test_bad_input_is_counted_and_next_frame_served(harness_factory, runner, kind: str) -> None:
    h = harness_factory(runner)
    img = frames(1)[0]
    if kind != "no_camera_info":
        h.camera_info()
    if kind in ("encoding", "step", "size", "empty"):
        msg = to_rclpy(codec.rgbn_msg(img, codec.sec_to_ns(1.0), "cam"))
        h.node._on_rgbn(raw(_bad_image(kind, msg)))
    elif kind == "odometry":
        bad = to_rclpy(codec.odometry_msg(pose(1.0)))
        bad.pose.pose.position.y = math.inf
        h.node._on_odom(raw(bad))
    elif kind == "no_camera_info":
        h.image(img, 0.5)  # before any CameraInfo: skipped once the next one comes
        h.image(img, 1.0)  # kept until the CameraInfo comes
        h.camera_info()
        wait_for(lambda: len(h.masks) == 1, what="the mask of the frame that waited for CameraInfo")
        assert codec.stamp_ns(h.masks[0].header.stamp) / codec.NS == pytest.approx(1.0)
    elif kind == "stamp_order":
        h.image(img, 1.5)
        wait_for(lambda: len(h.masks) == 1, what="first mask")
        h.image(img, 1.2)  # older than the previous frame
    elif kind == "duplicate":
        h.image(img, 1.5)
        wait_for(lambda: len(h.masks) == 1, what="first mask")
        h.image(img, 1.5)  # the same stamp again: no second mask, no second set of targets
    elif kind == "channels_bgra_ok":
        h.image(img, 1.0, "bgra8")
        wait_for(lambda: len(h.masks) == 1, what="bgra8 mask")
    n = len(h.masks)
    h.image(img, 2.0)
    wait_for(lambda: len(h.masks) == n + 1, what="the next good frame's mask")
    wait_for(lambda: h.node.stats.processed == n + 1, what="stats")
    errors = h.node.stats.snapshot().errors
    if kind == "channels_bgra_ok":
        assert errors == {} and n == 1
    else:
        assert errors == {kind: 1}
    report = h.node.diagnostics_report()
    values = dict(report.values)
    if kind != "channels_bgra_ok":
        assert values[f"errors.{kind}"] == "1" and report.level == 1
    assert int(values["frames processed"]) == n + 1


def test_bytes_that_do_not_decode_are_counted_and_next_frame_served(harness_factory, runner) -> None:
    h = harness_factory(runner)
    h.camera_info()
    h.node._on_rgbn(b"\x00\x01\x00\x00\x05")  # a truncated CDR message
    h.node._on_odom(b"not cdr")
    h.node._on_camera_info(b"")
    h.image(frames(1)[0], 2.0)
    wait_for(lambda: len(h.masks) == 1 and h.node.stats.processed == 1, what="the good frame's mask")
    assert h.node.stats.snapshot().errors == {"deserialise": 3}


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="Linux /proc only")
def test_worker_thread_is_named_for_top_and_profilers(harness_factory, runner) -> None:
    harness_factory(runner)
    wait_for(lambda: "cw_worker" in {p.read_text().strip() for p in Path("/proc/self/task").glob("*/comm")},
             what="a thread named cw_worker")


def test_latest_policy_drops_older_pending_frame(harness_factory, tiny_model) -> None:
    gated = GatedRunner.from_artifact(tiny_model, expect_channels=4)
    gated.gate = threading.Event()
    h = harness_factory(gated, policy="latest")
    h.camera_info()
    imgs = frames(3)
    h.image(imgs[0], 1.0)
    wait_for(lambda: len(h.node._mailbox) == 0, what="worker to take frame 1")
    h.image(imgs[1], 1.1)
    h.image(imgs[2], 1.2)  # replaces 1.1, which is dropped
    gated.gate.set()
    wait_for(lambda: len(h.masks) == 2 and h.node.stats.processed == 2, what="2 masks")
    assert [codec.stamp_ns(m.header.stamp) / codec.NS for m in h.masks] == pytest.approx([1.0, 1.2])
    snap = h.node.stats.snapshot()
    assert snap.dropped == {"busy": 1} and snap.received == 3 and snap.processed == 2


def test_separate_mode_pairs_by_stamp(harness_factory, runner) -> None:
    h = harness_factory(runner, input_mode="separate", pair_tolerance=0.01)
    h.camera_info()
    img = frames(1)[0]

    def pair(t_rgb: float, t_nir: float) -> None:
        h.node._on_rgb(raw(to_rclpy(codec.image_msg(img[:, :, 2::-1], "bgr8", codec.sec_to_ns(t_rgb), "cam"))))
        h.node._on_nir(raw(to_rclpy(codec.image_msg(img[:, :, 3], "mono8", codec.sec_to_ns(t_nir), "cam"))))

    pair(1.0, 1.004)
    wait_for(lambda: len(h.masks) == 1, what="paired mask")
    pair(2.0, 2.5)  # too far apart: no frame yet
    pair(3.0, 3.0)  # pairs; the stale unpaired ones are dropped
    wait_for(lambda: len(h.masks) == 2, what="second paired mask")
    snap = h.node.stats.snapshot()
    assert snap.dropped.get("unpaired", 0) == 2
    offline = Pipeline(runner, SegmenterParams().pipeline_config())
    expected = offline.process(Frame(img, 1.0, CAMERA)).labels
    np.testing.assert_array_equal(codec.parse_mono(h.masks[0]), expected)


def test_overlay_only_while_subscribed(harness_factory, runner) -> None:
    h = harness_factory(runner)
    h.camera_info()
    img = frames(1)[0]
    overlays: list[Image] = []
    h.image(img, 1.0)
    wait_for(lambda: len(h.masks) == 1, what="mask")
    sub = h.probe.create_subscription(Image, "/segmenter/overlay", overlays.append, 10)
    wait_for(lambda: h.node.pub_overlay.get_subscription_count() == 1, what="overlay subscriber")
    h.image(img, 2.0)
    wait_for(lambda: len(overlays) == 1, what="overlay")
    assert overlays[0].encoding == "rgb8" and (overlays[0].width, overlays[0].height) == (64, 48)
    h.probe.destroy_subscription(sub)


def test_diagnostics_published(harness_factory, runner) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    h = harness_factory(runner, diagnostics_period=0.1)
    got: list[DiagnosticArray] = []
    h.probe.create_subscription(DiagnosticArray, "/diagnostics", got.append, 10)
    h.camera_info()
    h.image(frames(1)[0], 1.0)
    wait_for(lambda: any(dict(codec.parse_diagnostic_array(m)[0].values)["frames processed"] == "1"
                         for m in got), what="diagnostics with one processed frame")
    values = dict(codec.parse_diagnostic_array(got[-1])[0].values)
    for key in ("rate (Hz)", "model latency (ms)", "end-to-end latency (ms)", "queue wait (ms)", "frames received",
                "frames dropped", "history fill"):
        assert key in values


def test_stalled_input_turns_diagnostics_warn(harness_factory, runner) -> None:
    h = harness_factory(runner, stall_timeout_s=0.5)
    h.camera_info()
    h.image(frames(1)[0], 1.0)
    wait_for(lambda: h.node.stats.processed == 1, what="one processed frame")
    assert h.node.diagnostics_report().level == 0  # the frame came just now
    wait_for(lambda: h.node.diagnostics_report().level == 1, timeout=5.0, what="WARN on the stalled input")
    assert "no image for" in h.node.diagnostics_report().message
    h.image(frames(2)[1], 2.0)  # input again: OK
    assert h.node.diagnostics_report().level == 0


def test_unknown_parameter_is_a_config_error(tmp_path: Path, rclpy_context, runner) -> None:
    """A misspelt parameter stops the node with its name and the likely one, given with -p or in a
    params file: ignored, it would leave the camera height at its default without a word."""
    from cropweed_ros.errors import ConfigError

    with pytest.raises(ConfigError, match=r"unknown parameter camera_heigth \(did you mean camera_height\?\)"):
        SegmenterNode(runner, context=rclpy_context,
                      parameter_overrides=[Parameter("camera_heigth", value=0.9)]).destroy_node()
    typo = tmp_path / "typo.yaml"
    typo.write_text("segmenter:\n  ros__parameters:\n    camera_heigth: 0.5\n    polcy: lockstep\n")
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, args=["segmenter", "--ros-args", "--params-file", str(typo)])
    try:
        with pytest.raises(ConfigError, match=r"unknown parameters camera_heigth .*, polcy \(did you mean policy\?\)"):
            SegmenterNode(runner, context=ctx).destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_params_file_is_applied(tmp_path: Path, runner) -> None:
    """config/segmenter.yaml loads through rcl (its '/**/segmenter' key matches the node)."""
    repo = Path(__file__).resolve().parents[2]
    text = (repo / "config" / "segmenter.yaml").read_text()
    changed = tmp_path / "seg.yaml"
    changed.write_text(text.replace('policy: "latest"', 'policy: "lockstep"').replace(
        "camera_height: 0.85", "camera_height: 0.5"))
    for path, expected in ((repo / "config" / "segmenter.yaml", SegmenterParams()),
                           (changed, SegmenterParams(policy="lockstep", camera_height=0.5))):
        ctx = rclpy.context.Context()
        rclpy.init(context=ctx, args=["segmenter", "--ros-args", "--params-file", str(path)])
        try:
            node = SegmenterNode(runner, context=ctx)
            assert node.params == expected
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)


def test_lockstep_waits_for_odometry_after_the_image(harness_factory, runner) -> None:
    h = harness_factory(runner, policy="lockstep", odom_wait=5.0)
    h.camera_info()
    h.image(frames(1)[0], 1.0)  # arrives before any odometry: the worker waits for it
    timer = threading.Timer(0.1, lambda: (h.odom(0.97), h.odom(1.03)))
    timer.start()
    wait_for(lambda: h.node.stats.processed == 1, what="processed frame")
    timer.join()
    assert h.node.pipeline.counters.frames_without_pose == 0


def test_lockstep_without_odometry_waits_only_once(harness_factory, runner) -> None:
    h = harness_factory(runner, policy="lockstep", odom_wait=0.3)
    h.camera_info()
    for i, img in enumerate(frames(3)):
        h.image(img, 1.0 + i)
    wait_for(lambda: h.node.stats.processed == 3, timeout=5.0, what="3 frames")
    assert h.node.pipeline.counters.frames_without_pose == 3
    assert h.node._odom_absent

