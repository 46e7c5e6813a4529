"""Through the real middleware: the segmenter as its own process, a simulator bag replayed in lockstep
over Fast DDS (loopback, own domain, SHM profile); masks equal offline Pipeline inference."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("sensor_msgs")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseArray  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402

from cropweed_ros import codec  # noqa: E402
from cropweed_ros.bags.rosbag_io import read_frames, read_odometry, write_bag  # noqa: E402
from cropweed_ros.errors import ModelLoadError  # noqa: E402
from cropweed_ros.model import default_model_path  # noqa: E402
from cropweed_ros.model.inference import ModelRunner  # noqa: E402
from cropweed_ros.pipeline import Pipeline  # noqa: E402
from cropweed_ros.pipeline.lockstep import lockstep  # noqa: E402
from cropweed_ros.ros.convert import to_rclpy  # noqa: E402
from cropweed_ros.ros.launcher import resolve_executable  # noqa: E402
from cropweed_ros.ros.params import SegmenterParams  # noqa: E402
from cropweed_ros.ros.replay import BagReplayer  # noqa: E402
from cropweed_ros.sim.config import preset  # noqa: E402
from cropweed_ros.sim.simulator import SIM_EXTRAS_KEY, Simulator  # noqa: E402
from cropweed_ros.types import ClassId  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from nodetools import Spinner, last_status, wait_for  # noqa: E402
from proc import NodeProcess  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
N_FRAMES = 8


def _shipped_model() -> Path | None:
    try:
        return default_model_path()
    except (ModelLoadError, OSError):  # OSError: ament_index_python without AMENT_PREFIX_PATH
        return None


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:
    """A small realistic simulator bag (128x96 at ~4 mm/px) and the ground-truth weeds it shows."""
    cfg = preset("bonn2016", "realistic").with_overrides(**{"camera.width": 128, "camera.height": 96})
    sim = Simulator(cfg, seed=3)
    frames = list(sim.frames(N_FRAMES))
    odometry = sim.odometry(sim.stamp(N_FRAMES - 1) + 0.5)
    path = tmp_path_factory.mktemp("sim") / "drive"
    write_bag(path, frames, odometry)
    weeds = {p.id: p for f in frames for p in f.extras[SIM_EXTRAS_KEY].plants if p.cls == ClassId.WEED}
    return path, list(weeds.values())


def _offline_masks(bag: Path, model: Path, params: SegmenterParams) -> dict[int, np.ndarray]:
    """What `cropweed process` computes (odometry fed up to the first pose at/after each stamp)."""
    pipe = Pipeline(ModelRunner.from_artifact(model, expect_channels=4), params.pipeline_config())
    return {int(round(frame.stamp * 1e9)): res.labels
            for frame, res in lockstep(read_frames(bag, with_labels=False), read_odometry(bag), pipe)}


def test_lockstep_replay_through_dds(sim_bag, tiny_model: Path, ros_env, tmp_path: Path,
                                     rclpy_context: object) -> None:
    bag, weeds = sim_bag
    shipped = _shipped_model()
    model = shipped or tiny_model
    exe = resolve_executable("segmenter")
    print(f"segmenter: {exe.describe()}; model {model}")
    params = {"model_path": model, "policy": "lockstep", "diagnostics_period": 0.2}
    node = NodeProcess(exe, params, ros_env, tmp_path / "segmenter.log")
    try:
        node.wait_ready()
        probe = rclpy.create_node("it_probe", context=rclpy_context)
        targets: dict[int, PoseArray] = {}
        diags: list[DiagnosticArray] = []
        probe.create_subscription(PoseArray, "/segmenter/weed_targets",
                                  lambda m: targets.__setitem__(
                                      m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m), KEEP_ALL)
        probe.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 50)
        replayer = BagReplayer(probe, bag, lockstep=True, timeout=20.0, keep_masks=True)
        stats = replayer.run()
        assert (stats.images, stats.masks, stats.timeouts) == (N_FRAMES, N_FRAMES, 0), node.output()

        offline = _offline_masks(bag, Path(model), SegmenterParams(model_path=str(model)))
        assert sorted(replayer.masks) == sorted(offline)
        for stamp, msg in replayer.masks.items():
            assert (msg.encoding, msg.width, msg.height) == ("mono8", 128, 96)
            np.testing.assert_array_equal(codec.parse_mono(msg), offline[stamp],
                                          err_msg=f"mask at {stamp} ns")

        # bad input to the running node: counted, and the next good frame is still served
        spin = Spinner(probe, rclpy_context)
        pub = probe.create_publisher(Image, "/camera/rgbn/image_raw", KEEP_ALL)
        wait_for(lambda: pub.get_subscription_count() > 0, what="segmenter subscription")
        frames = list(read_frames(bag, with_labels=False))
        first, last = frames[0], frames[-1]
        # just after the drive: an image far beyond the odometry's time is rejected (stamp_jump)
        t_bad, t_good = last.stamp + 0.2, last.stamp + 0.4
        bad = to_rclpy(codec.rgbn_msg(first.image, codec.sec_to_ns(t_bad), "cam"))
        bad.encoding = "rgb8"
        pub.publish(bad)
        pub.publish(to_rclpy(codec.rgbn_msg(first.image, codec.sec_to_ns(t_good), "cam")))
        good_ns = int(round(t_good * 1e9))
        wait_for(lambda: good_ns in replayer.masks, timeout=20.0, what="mask of the good frame")

        def counted() -> dict[str, str]:
            return last_status(diags)

        wait_for(lambda: counted().get("errors.encoding") == "1"
                 and counted().get("frames processed") == str(N_FRAMES + 1), timeout=10.0,
                 what="diagnostics counting the bad and the good frame")
        assert counted()["frames dropped"] == "0"
        spin.stop()

        if shipped is not None:  # a trained model: targets lie near the simulator's weeds
            pts = [(p.position.x, p.position.y) for m in targets.values() for p in m.poses]
            assert pts, "a trained model found no weed targets"
            gt = np.array([(w.x, w.y) for w in weeds])
            dist = [float(np.min(np.hypot(gt[:, 0] - x, gt[:, 1] - y))) for x, y in pts]
            assert np.median(dist) < 0.03, dist
        probe.destroy_node()
    finally:
        rc = node.stop()
    out = node.output()
    assert rc == 0, out
    assert "Traceback" not in out, out


@pytest.mark.parametrize("content", [None, b"not a model"])
def test_missing_or_corrupt_model_exits_non_zero(content: bytes | None, ros_env, tmp_path: Path) -> None:
    path = tmp_path / "model.pt"
    if content is not None:
        path.write_bytes(content)
    exe = resolve_executable("segmenter")
    out = subprocess.run([*exe.argv, "--ros-args", "-p", f"model_path:={path}"], env=ros_env,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1, out.stderr
    assert f"segmenter: fatal: {path}: " in out.stderr
    assert ("no such model file" if content is None else "not a TorchScript archive") in out.stderr
    assert "Traceback" not in out.stderr + out.stdout


def test_params_file_resolves_outside_the_repository(ros_env, tmp_path: Path) -> None:
    """``--params-file config/segmenter.yaml`` from another directory finds the package's copy; a
    missing file and unparsable ROS arguments give one ``fatal`` line, not a traceback."""
    exe = resolve_executable("segmenter")
    missing = tmp_path / "none.pt"
    out = subprocess.run([*exe.argv, "--ros-args", "--params-file", "config/segmenter.yaml",
                          "-p", f"model_path:={missing}"], env=ros_env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1, out.stderr
    assert "params file config/segmenter.yaml is not in" in out.stderr
    assert f"segmenter: fatal: {missing}: no such model file" in out.stderr  # got past the params file
    for args, rc, text in ((["--params-file", "nope.yaml"], 1, "params file 'nope.yaml' not found"),
                           (["-p"], 2, "bad ROS arguments")):
        out = subprocess.run([*exe.argv, "--ros-args", *args], env=ros_env, cwd=tmp_path,
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == rc, out.stderr
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("segmenter: fatal: ") and text in lines[0], out.stderr


@pytest.mark.parametrize("sim_time", [True, False])
def test_replay_clock_and_use_sim_time(sim_bag, tiny_model: Path, ros_env, tmp_path: Path,
                                       rclpy_context: object, sim_time: bool) -> None:
    """`cropweed replay` publishes the bag time on /clock: a node with use_sim_time:=true ages frames
    against it, so a fast replay (policy latest) is not stale and gives targets; without it every
    frame of a 2016 bag is "stale" against the 2026 wall clock (the control)."""
    bag, _ = sim_bag
    # max_latency well above what a busy machine adds: at rate 5 the default 0.5 s of bag time is
    # 0.1 s of wall time, and one frame that reached the worker that late made the
    # sim-time case flaky (CI, once). The control is ten years old either way.
    params = {"model_path": tiny_model, "policy": "latest", "diagnostics_period": 0.2,
              "use_sim_time": sim_time, "max_latency": 5.0}
    node = NodeProcess(resolve_executable("segmenter"), params, ros_env, tmp_path / "segmenter.log")
    try:
        node.wait_ready()
        probe = rclpy.create_node("clock_probe", context=rclpy_context)
        diags: list[DiagnosticArray] = []
        probe.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 50)
        replayer = BagReplayer(probe, bag, rate=5.0, keep_masks=True)
        replayer.run()
        spin = Spinner(probe, rclpy_context)

        def counted() -> dict[str, str]:
            return last_status(diags)

        wait_for(lambda: int(counted().get("frames processed", "0")) > 0
                 and int(counted().get("frames processed", "0")) + int(counted().get("frames dropped", "0"))
                 == N_FRAMES, timeout=20.0, what=f"diagnostics of the replayed frames ({counted()})")
        values = counted()
        spin.stop()
        probe.destroy_node()
    finally:
        rc = node.stop()
    assert rc == 0, node.output()
    processed, stale = int(values["frames processed"]), int(values["pipeline.stale_frames"])
    if sim_time:
        assert stale == 0, values
        assert "n/a" not in values["stamp-to-publish latency (ms)"], values
    else:
        assert stale == processed, values
        assert values["stamp-to-publish latency (ms)"].startswith("n/a"), values


def test_frames_lost_before_the_node_are_counted(sim_bag, tiny_model: Path, ros_env, tmp_path: Path,
                                                 rclpy_context: object) -> None:
    """A burst into a depth-1 subscription: the middleware drops frames the node never sees; the
    gaps in the publisher's sequence numbers count them (dropped.lost), so received + lost = sent."""
    bag, _ = sim_bag
    params = {"model_path": tiny_model, "policy": "latest", "qos_depth": 1, "diagnostics_period": 0.2}
    node = NodeProcess(resolve_executable("segmenter"), params, ros_env, tmp_path / "segmenter.log")
    try:
        node.wait_ready()
        probe = rclpy.create_node("lost_probe", context=rclpy_context)
        diags: list[DiagnosticArray] = []
        probe.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 50)
        spin = Spinner(probe, rclpy_context)
        pub = probe.create_publisher(Image, "/camera/rgbn/image_raw", KEEP_ALL)
        wait_for(lambda: pub.get_subscription_count() > 0, what="segmenter subscription")
        info = probe.create_publisher(CameraInfo, "/camera/rgbn/camera_info", KEEP_ALL)
        wait_for(lambda: info.get_subscription_count() > 0, what="segmenter camera_info subscription")
        first = next(iter(read_frames(bag, with_labels=False)))
        info.publish(to_rclpy(codec.camera_info_msg(first.camera, codec.sec_to_ns(first.stamp), "cam")))

        def counted() -> dict[str, str]:
            return last_status(diags)

        # one frame first: the node has seen the publisher's first sequence number (frames sent
        # before a subscriber matched are not "lost", and cannot be told apart)
        pub.publish(to_rclpy(codec.rgbn_msg(first.image, codec.sec_to_ns(first.stamp), "cam")))
        wait_for(lambda: counted().get("frames received") == "1", timeout=20.0, what="the first frame")
        sent = 41
        for k in range(1, sent):
            pub.publish(to_rclpy(codec.rgbn_msg(first.image, codec.sec_to_ns(first.stamp + 0.1 * k), "cam")))
        import time
        time.sleep(1.0)
        pub.publish(to_rclpy(codec.rgbn_msg(first.image, codec.sec_to_ns(first.stamp + 10.0), "cam")))
        sent += 1  # the last one reveals a gap at the end of the burst

        wait_for(lambda: int(counted().get("frames received", "0")) + int(counted().get("dropped.lost", "0"))
                 == sent, timeout=20.0, what=f"received + lost == {sent} ({counted()})")
        values = counted()
        spin.stop()
        probe.destroy_node()
    finally:
        rc = node.stop()
    assert rc == 0, node.output()
    assert int(values.get("dropped.lost", "0")) > 0, values  # the burst did overflow the queue


def test_sigint_right_after_ready_is_a_clean_stop(tiny_model: Path, ros_env, tmp_path: Path) -> None:
    """`ready:` is logged once the executor holds the node, so Ctrl-C at once after it exits 0
    (it used to land in the constructor now and then: exit 130 under load)."""
    import signal
    import time
    exe = resolve_executable("segmenter")
    for k in range(3):
        node = NodeProcess(exe, {"model_path": tiny_model}, ros_env, tmp_path / f"seg{k}.log")
        while "ready:" not in node.output():  # no sleep between the line and the signal
            assert node.proc.poll() is None, node.output()
            time.sleep(0.001)
        node.proc.send_signal(signal.SIGINT)
        rc = node.stop()
        assert rc == 0, node.output()
        assert "Traceback" not in node.output()
