"""``cropweed process`` on ROS 1 bags (Sugar Beets 2016 topics) and on broken bags and interrupted runs."""
from __future__ import annotations

import dataclasses
import json
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

from cropweed_ros import codec
from cropweed_ros.bags.process import ProcessOptions, find_bags, process_bag
from cropweed_ros.bags.rosbag_io import TYPESTORE, BagTopics, read_frames, write_bag
from cropweed_ros.cli import main
from cropweed_ros.commands.process import _device
from cropweed_ros.errors import BagError, ConfigError
from cropweed_ros.pipeline import Pipeline
from cropweed_ros.sim import Simulator, preset
from cropweed_ros.types import Frame, Pose2D

ROS1 = get_typestore(Stores.ROS1_NOETIC)
N = 5
LABELS = "/segmenter/label_mask"




@pytest.fixture(scope="module")
def drive() -> tuple[list[Frame], list[Pose2D]]:
    sim = Simulator(preset("bonn2016").with_overrides(**{"camera.width": 128, "camera.height": 96}), seed=1)
    frames = list(sim.frames(N))
    return frames, sim.odometry(frames[-1].stamp + 0.2)


@pytest.fixture(scope="module")
def ros2_bag(tmp_path_factory: pytest.TempPathFactory, drive: tuple[list[Frame], list[Pose2D]]) -> Path:
    """The drive as a ROS 2 MCAP bag with the 4-channel topic and the rgb8 + mono8 pair."""
    bag = tmp_path_factory.mktemp("ros2") / "drive"
    write_bag(bag, *drive, separate_channels=True)
    return bag


def _to_ros1(msg: Any, seq: int) -> Any:
    """A rosbags ROS 2 message -> the same message in the ROS 1 Noetic definitions (Header.seq, K, ...)."""
    cls = ROS1.types[msg.__msgtype__]
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name == "seq":
            kwargs[f.name] = seq
            continue
        value = getattr(msg, f.name) if hasattr(msg, f.name) else getattr(msg, f.name.lower())
        kwargs[f.name] = _to_ros1(value, seq) if hasattr(value, "__msgtype__") else value
    return cls(**kwargs)


def _ros1_bag(ros2: Path, out: Path, rgb_encoding: str = "bgr8") -> Path:
    """The Sugar Beets 2016 layout: /camera/jai/rgb/image (bgr8 or rgb8), /camera/jai/nir/image (mono8),
    /camera/jai/rgb/camera_info, /odom and the ground truth, converted from ``ros2``."""
    t = BagTopics()
    keep = {t.rgb, t.nir, t.rgb_camera_info, t.odometry, t.labels}
    with AnyReader([ros2], default_typestore=TYPESTORE) as reader, Ros1Writer(out) as writer:
        conns = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=ROS1)
                 for c in reader.connections if c.topic in keep}
        seqs: dict[str, int] = {}
        for conn, ns, raw in reader.messages([c for c in reader.connections if c.topic in keep]):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == t.rgb and rgb_encoding == "bgr8":
                rgb = codec.parse_image(msg, ["rgb8"])
                msg = codec.image_msg(rgb[..., ::-1], "bgr8", codec.stamp_ns(msg.header.stamp), msg.header.frame_id)
            seq = seqs[conn.topic] = seqs.get(conn.topic, -1) + 1
            writer.write(conns[conn.topic], ns, ROS1.serialize_ros1(_to_ros1(msg, seq), conn.msgtype))
    return out


def _masks(bag: Path) -> list[np.ndarray]:
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        conns = [c for c in reader.connections if c.topic == LABELS]
        return [codec.parse_mono(reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages(conns)]


# ----------------------------------------------------------------------------------------- ROS 1
@pytest.mark.parametrize("encoding", ["rgb8", "bgr8"])
def test_ros1_bag_reads_like_the_ros2_bag(tmp_path: Path, ros2_bag: Path, encoding: str,
                                          drive: tuple[list[Frame], list[Pose2D]]) -> None:
    bag = _ros1_bag(ros2_bag, tmp_path / "beets.bag", rgb_encoding=encoding)
    with AnyReader([bag]) as reader:  # really a ROS 1 bag with the upper-case CameraInfo fields
        assert reader.is2 is False
        info = next(c for c in reader.connections if c.msgtype == "sensor_msgs/msg/CameraInfo")
        assert "float64[9] K" in info.msgdef.data
        rgb = next(c for c in reader.connections if c.topic == BagTopics().rgb)
        assert reader.deserialize(next(reader.messages([rgb]))[2], rgb.msgtype).encoding == encoding
    got = list(read_frames(bag))
    want = list(read_frames(ros2_bag, source="separate"))
    assert len(got) == len(want) == N
    for a, b, sim in zip(got, want, drive[0], strict=True):
        np.testing.assert_array_equal(a.image, b.image)
        np.testing.assert_array_equal(a.image, sim.image)
        np.testing.assert_array_equal(a.labels, b.labels)
        assert (a.stamp, a.camera, a.pose) == (b.stamp, b.camera, b.pose)
        assert a.pose is not None


def test_process_ros1_bag_equals_ros2_mcap(tmp_path: Path, model: Path, ros2_bag: Path,
                                           capsys: pytest.CaptureFixture) -> None:
    bag = _ros1_bag(ros2_bag, tmp_path / "beets.bag")
    out1, out2 = tmp_path / "out_ros1", tmp_path / "out_ros2"
    assert main(["process", str(bag), "--out", str(out1), "--model", str(model), "--no-progress",
                 "--json", str(tmp_path / "r.json")]) == 0
    assert f"{N} frames" in capsys.readouterr().out
    rep2 = process_bag(ros2_bag, out2, ProcessOptions(model=model, source="separate", progress=False))
    m1, m2 = _masks(out1), _masks(out2)
    assert len(m1) == len(m2) == N
    for a, b in zip(m1, m2, strict=True):
        np.testing.assert_array_equal(a, b)
    rep1 = json.loads((tmp_path / "r.json").read_text())["reports"][0]
    assert rep1["frames"] == rep2.frames == N and rep1["keyframes"] == rep2.keyframes
    assert rep2.metric is not None and rep1["metric"] == rep2.metric.to_dict()


def test_folder_of_ros1_bags(tmp_path: Path, ros2_bag: Path) -> None:
    src = tmp_path / "sugarbeets"
    src.mkdir()
    for name in ("b.bag", "a.bag"):
        _ros1_bag(ros2_bag, src / name)
    (src / ".a.bag.tmp-1").mkdir()  # hidden entries (e.g. another run's staging) are skipped
    (src / "notes.txt").write_text("x")
    assert [b.name for b in find_bags([src])] == ["a.bag", "b.bag"]


# ---------------------------------------------------------------------------------- broken bags
def _no_output(tmp: Path, out: Path) -> None:
    assert not out.exists()
    assert not [p for p in tmp.rglob(".*") if ".tmp-" in p.name]


def _cli_error(capsys: pytest.CaptureFixture, argv: list[str], match: str) -> str:
    assert main(argv) == 1
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cropweed process: error: "), err
    assert "Traceback" not in err and match in lines[0]
    return lines[0]


def test_truncated_mcap(tmp_path: Path, model: Path, ros2_bag: Path, capsys: pytest.CaptureFixture) -> None:
    bag = tmp_path / "cut"
    shutil.copytree(ros2_bag, bag)
    (mcap,) = bag.glob("*.mcap")
    with mcap.open("r+b") as fh:
        fh.truncate(mcap.stat().st_size // 2)
    out = tmp_path / "out"
    with pytest.raises(BagError, match=r"cut: cannot open bag: .*truncated.*mcap recover"):
        process_bag(bag, out, ProcessOptions(model=model, progress=False))
    _no_output(tmp_path, out)
    _cli_error(capsys, ["process", str(bag), "--out", str(out), "--model", str(model), "--no-progress"],
               "truncated")
    _no_output(tmp_path, out)


def test_garbage_and_empty(tmp_path: Path, model: Path, capsys: pytest.CaptureFixture) -> None:
    rng = np.random.default_rng(0)
    opts = ProcessOptions(model=model, progress=False)
    out = tmp_path / "out"
    for name in ("junk.mcap", "junk.bag"):
        (tmp_path / name).write_bytes(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
        with pytest.raises(BagError, match=rf"{name}: cannot open bag: .*not a ROS 1 \.bag"):
            process_bag(tmp_path / name, out, opts)
        _cli_error(capsys, ["process", str(tmp_path / name), "--out", str(out), "--model", str(model)],
                   "cannot open bag")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="empty: cannot open bag: not a bag, .*metadata.yaml"):
        process_bag(tmp_path / "empty", out, opts)
    with pytest.raises(BagError, match="missing: cannot open bag: no such file or directory"):
        list(read_frames(tmp_path / "missing"))
    _cli_error(capsys, ["process", str(tmp_path / "empty"), "--out", str(out), "--model", str(model)],
               "neither a bag")
    _no_output(tmp_path, out)


def test_corrupt_message_names_topic_and_time(tmp_path: Path, model: Path,
                                              drive: tuple[list[Frame], list[Pose2D]],
                                              capsys: pytest.CaptureFixture) -> None:
    """A cut-off image message in the middle of a valid bag: the error names its topic and stamp."""
    frames, _ = drive
    bag = tmp_path / "broken"
    writer = Ros2Writer(bag, version=9)
    writer.open()
    topic, msgtype = "/camera/rgbn/image_raw", "sensor_msgs/msg/Image"
    conn = writer.add_connection(topic, msgtype, typestore=TYPESTORE)
    info = writer.add_connection("/camera/rgbn/camera_info", "sensor_msgs/msg/CameraInfo", typestore=TYPESTORE)
    for i, f in enumerate(frames):
        ns = int(round(f.stamp * 1e9))
        raw = codec.serialize(codec.rgbn_msg(f.image, ns, "camera"))
        writer.write(conn, ns, raw[:40] if i == 3 else raw)
        writer.write(info, ns, codec.serialize(codec.camera_info_msg(f.camera, ns, "camera")))
    writer.close()
    where = rf"{topic} @ {frames[3].stamp:.9f}".replace(".", r"\.")
    with pytest.raises(BagError, match=rf"broken: {where}: cannot deserialise .*corrupt message"):
        list(read_frames(bag))
    out = tmp_path / "out"
    # cropweed process: the bad message is skipped, counted and listed; every good frame is processed
    report = process_bag(bag, out, ProcessOptions(model=model, progress=False))
    assert report.frames == len(frames) - 1 and report.skipped == {"deserialise": 1}
    assert len(report.issues) == 1 and re.search(where, report.issues[0]), report.issues
    assert "skipped 1 bad input message(s): deserialise 1" in report.summary()
    shutil.rmtree(out)
    # --strict fails the bag at it, naming topic and stamp, and leaves nothing
    with pytest.raises(BagError, match=where):
        process_bag(bag, out, ProcessOptions(model=model, progress=False, strict=True))
    _no_output(tmp_path, out)
    line = _cli_error(capsys, ["process", str(bag), "--out", str(out), "--model", str(model),
                               "--no-progress", "--strict"], f"{topic} @ {frames[3].stamp:.9f}")
    assert "broken" in line
    _no_output(tmp_path, out)


def test_ros1_camera_info_without_k_is_rejected() -> None:
    msg = ROS1.types["sensor_msgs/msg/CameraInfo"]
    hdr = ROS1.types["std_msgs/msg/Header"](seq=0, stamp=codec.header(codec.sec_to_ns(1.5), "").stamp, frame_id="c")
    roi = ROS1.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                          do_rectify=False)
    good = msg(header=hdr, height=96, width=128, distortion_model="plumb_bob", D=np.zeros(5),
               K=np.array([100.0, 0, 63.5, 0, 101.0, 47.5, 0, 0, 1]), R=np.eye(3).ravel(), P=np.zeros(12),
               binning_x=0, binning_y=0, roi=roi)
    cam = codec.parse_camera_info(good)
    assert (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy) == (128, 96, 100.0, 101.0, 63.5, 47.5)
    with pytest.raises(codec.CodecError, match=r"camera_info @ 1\.500000000: expected a 9-element K, got 0"):
        codec.parse_camera_info(dataclasses.replace(good, K=np.zeros(0)))


# ---------------------------------------------------------------------------------- interrupted
def test_interrupted_run_leaves_nothing(tmp_path: Path, model: Path, ros2_bag: Path,
                                        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    real = Pipeline.process
    calls = [0]

    def process(self: Pipeline, frame: Frame) -> Any:
        calls[0] += 1
        if calls[0] % 3 == 0:
            raise KeyboardInterrupt
        return real(self, frame)

    monkeypatch.setattr(Pipeline, "process", process)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        process_bag(ros2_bag, out, ProcessOptions(model=model, progress=False))
    assert calls[0] == 3
    _no_output(tmp_path, out)
    # several bags through the CLI: staged in a hidden folder, which goes too
    src = tmp_path / "bags"
    for name in ("a", "b"):
        shutil.copytree(ros2_bag, src / name)
    calls[0] = 0
    assert main(["process", str(src), "--out", str(out), "--model", str(model), "--no-progress"]) == 130
    assert "interrupted" in capsys.readouterr().err
    _no_output(tmp_path, out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bags"]


def test_cuda_under_torchrun_means_the_local_rank(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("LOCAL_RANK", raising=False)
    assert _device("cuda") == "cuda"
    monkeypatch.setenv("LOCAL_RANK", "3")
    assert (_device("cuda"), _device("cuda:1"), _device("cpu")) == ("cuda:3", "cuda:1", "cpu")
    monkeypatch.setenv("LOCAL_RANK", "x")
    with pytest.raises(ConfigError, match="LOCAL_RANK"):
        _device("cuda")


def test_storage_failure_mid_read_names_the_last_good_message() -> None:
    """rosbags raising while iterating (a damaged chunk) -> BagError with the last message read."""
    import struct
    from types import SimpleNamespace

    from cropweed_ros.bags.rosbag_io import _messages
    conn = SimpleNamespace(topic="/odom", msgtype="nav_msgs/msg/Odometry")

    def messages(connections: list[Any]) -> Any:
        yield conn, 1_500_000_000, b"ok"
        raise struct.error("unpack requires a buffer of 8 bytes\nat offset 12")

    reader = SimpleNamespace(connections=[conn], messages=messages, deserialize=lambda raw, t: raw)
    it = _messages(reader, Path("drive"), ["/odom"])  # type: ignore[arg-type]
    assert next(it) == ("/odom", 1.5, b"ok")
    with pytest.raises(BagError, match=r"^drive: cannot read past /odom @ 1\.500000000 \(corrupt or truncated "
                                       r"bag\): error: unpack requires a buffer of 8 bytes at offset 12$"):
        next(it)
