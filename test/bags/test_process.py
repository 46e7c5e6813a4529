"""``cropweed process``: a tiny bag through the real pipeline into a new bag, read back with rosbags."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from cropweed_ros import codec
from cropweed_ros.bags.process import (
    ProcessOptions,
    find_bags,
    merge_metrics,
    process_bag,
)
from cropweed_ros.bags.rosbag_io import TYPESTORE, write_bag
from cropweed_ros.cli import main
from cropweed_ros.errors import BagError
from cropweed_ros.model.inference import ModelRunner
from cropweed_ros.pipeline import Pipeline, PipelineConfig, WeedTarget
from cropweed_ros.types import CameraModel, ClassId, Frame, Pose2D

CAMERA = CameraModel(128, 96, 106.25, 106.25, 63.5, 47.5)  # 8 mm/px at 0.85 m
SPEED, FPS, N = 0.4, 2.0, 6  # 0.2 m per frame: a keyframe every 4th frame




def _frames(seed: int) -> list[Frame]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(N):
        t = 100.0 + i / FPS
        labels = np.zeros((96, 128), np.uint8)
        labels[20:40, 30:50] = ClassId.CROP
        labels[60:70, 80:90] = ClassId.WEED
        img = rng.integers(0, 256, (96, 128, 4), dtype=np.uint8)
        out.append(Frame(img, t, CAMERA, Pose2D(t, SPEED * (t - 100.0), 0.0, 0.0, vx=SPEED), labels))
    return out


def _odometry() -> list[Pose2D]:
    ts = 99.9 + np.arange(0, N / FPS + 0.2, 0.05)
    return [Pose2D(float(t), SPEED * (float(t) - 100.0), 0.0, 0.0, vx=SPEED) for t in ts]


def _bag(tmp: Path, name: str, seed: int = 0) -> Path:
    write_bag(tmp / name, _frames(seed), _odometry())
    return tmp / name


def _read(bag: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


def test_process_one_bag_equals_the_pipeline(tmp_path: Path, model: Path, capsys: pytest.CaptureFixture) -> None:
    bag = _bag(tmp_path, "drive")
    out = tmp_path / "out.mcap"
    assert main(["process", str(bag), "--out", str(out), "--model", str(model), "--no-progress",
                 "--json", str(tmp_path / "report.json")]) == 0
    printed = capsys.readouterr().out
    assert "6 frames" in printed and "frames/s" in printed and "avg. F1" in printed
    msgs = _read(out)
    assert sorted(msgs) == ["/segmenter/label_mask", "/segmenter/markers", "/segmenter/targets",
                            "/segmenter/weed_targets"]
    assert all(len(v) == N for v in msgs.values())
    # output stamps are the input's, to the nanosecond (no float round trip)
    stamps_in = [codec.stamp_ns(m.header.stamp) for m in _read(bag)["/camera/rgbn/image_raw"]]
    for topic in msgs:
        heads = [m.markers[0].header if topic.endswith("markers") else m.header for m in msgs[topic]]
        assert [codec.stamp_ns(h.stamp) for h in heads] == stamps_in, topic
    # the same frames through the pipeline directly (poses from the same odometry)
    pipe = Pipeline(ModelRunner.from_artifact(model), PipelineConfig())
    pipe_ids: list[int] = []
    for pose in _odometry():
        pipe.add_odometry(pose)
    for frame, mask, poses in zip(_frames(0), msgs["/segmenter/label_mask"], msgs["/segmenter/weed_targets"],
                                  strict=True):
        res = pipe.process(Frame(frame.image, frame.stamp, frame.camera))
        assert mask.encoding == "mono8"
        np.testing.assert_array_equal(codec.parse_mono(mask), res.labels)
        assert poses.header.frame_id == "odom"
        assert [(p.position.x, p.position.y) for p in poses.poses] == [(t.x, t.y) for t in res.targets]
        data = codec.parse_targets(msgs["/segmenter/targets"][len(pipe_ids)])
        pipe_ids.append(1)
        # the targets, then the near-crop ones withheld, flagged
        want = [(t.id, t.x, t.y, t.near_crop, False) for t in res.targets]
        want += [(t.id, t.x, t.y, t.near_crop, True) for t in res.withheld_targets]
        assert [(d.id, d.x, d.y, d.near_crop, d.withheld) for d in data] == want
    report = json.loads((tmp_path / "report.json").read_text())["reports"][0]
    assert report["frames"] == N and report["keyframes"] == 2 and report["metric"]["n_images"] == N
    assert not list(tmp_path.glob(".*tmp*"))


def test_failed_run_leaves_no_output(tmp_path: Path, model: Path) -> None:
    bag = tmp_path / "rgb_only"
    frames = [Frame(np.ascontiguousarray(f.image[:, :, :3]), f.stamp, f.camera) for f in _frames(0)]
    write_bag(bag, frames, _odometry())
    out = tmp_path / "out"
    with pytest.raises(BagError, match="rgb_only"):
        process_bag(bag, out, ProcessOptions(model=model, progress=False))
    assert not out.exists() and not list(tmp_path.glob(".*tmp*"))
    assert main(["process", str(bag), "--out", str(out), "--model", str(model), "--no-progress"]) == 1
    assert not out.exists()


def test_existing_output_is_refused(tmp_path: Path, model: Path) -> None:
    bag = _bag(tmp_path, "drive")
    (tmp_path / "out").mkdir()
    with pytest.raises(BagError, match="exists already"):
        process_bag(bag, tmp_path / "out", ProcessOptions(model=model, progress=False))


def test_folder_of_bags_in_parallel_and_torchrun_split(tmp_path: Path, model: Path,
                                                       capsys: pytest.CaptureFixture,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    src = tmp_path / "bags"
    src.mkdir()
    for i in range(2):
        _bag(src, f"b{i}", seed=i)
    assert [b.name for b in find_bags([src])] == ["b0", "b1"]
    out = tmp_path / "out"
    assert main(["process", str(src), "--out", str(out), "--model", str(model), "--no-progress",
                 "--jobs", "2"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["b0", "b1"]
    table = capsys.readouterr().out
    assert "b0" in table and "b1" in table and "all" in table
    # each bag's line names where its output is now, not the staging folder it was written in
    summaries = [ln for ln in table.splitlines() if " -> " in ln]
    assert sorted(ln.rsplit(" -> ", 1)[1] for ln in summaries) == [str(out / "b0"), str(out / "b1")], summaries
    assert all("weed targets (distinct ids) published to stamp" in ln and "ms/frame" in ln for ln in summaries)
    monkeypatch.setenv("RANK", "1")
    monkeypatch.setenv("WORLD_SIZE", "2")
    out2 = tmp_path / "out2"
    assert main(["process", str(src), "--out", str(out2), "--model", str(model), "--no-progress",
                 "--no-eval"]) == 0
    assert [p.name for p in out2.iterdir()] == ["b1"]


def test_merge_metrics_sums_counts(tmp_path: Path) -> None:
    from cropweed_ros.eval.metric import ObjectMetric
    gt = np.zeros((20, 20), np.uint8)
    gt[2:10, 2:10] = ClassId.WEED
    a, b, both = ObjectMetric(0.0), ObjectMetric(0.0), ObjectMetric(0.0)
    a.update(gt, gt, 0.01)
    b.update(np.zeros_like(gt), gt, 0.01)
    both.update(gt, gt, 0.01)
    both.update(np.zeros_like(gt), gt, 0.01)
    assert merge_metrics([a.result(), b.result()]) == both.result()


def test_target_messages() -> None:
    t = WeedTarget(3, 1.0, 2.0, 1e-4, 0.9, True, 5.0, 2, 10.0, 20.0)
    pa = codec.pose_array_msg([t], codec.sec_to_ns(5.0))
    assert pa.header.frame_id == "odom" and pa.poses[0].position.x == 1.0
    ma = codec.marker_array_msg([t], codec.sec_to_ns(5.0))
    kinds = [(m.ns, m.id, m.action) for m in ma.markers]
    assert kinds == [("weeds", 0, 3), ("weeds", 6, 0), ("weeds_text", 7, 0)]
    assert "near crop" in ma.markers[2].text
    for msg, name in ((pa, "geometry_msgs/msg/PoseArray"), (ma, "visualization_msgs/msg/MarkerArray")):
        raw = TYPESTORE.serialize_cdr(msg, name)
        assert TYPESTORE.deserialize_cdr(raw, name) is not None


def test_find_bags_errors(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no such bag"):
        find_bags([tmp_path / "missing"])
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(BagError, match="not a bag"):
        find_bags([tmp_path / "notes.txt"])
    with pytest.raises(BagError, match="neither a bag"):
        find_bags([tmp_path])
    bag = _bag(tmp_path, "drive")
    with pytest.raises(BagError, match="named"):
        find_bags([bag, bag])


def test_pipeline_config_from_yaml_and_flags(tmp_path: Path) -> None:
    import argparse

    from cropweed_ros.commands.process import _pipeline_config, add_arguments
    from cropweed_ros.errors import ConfigError
    (tmp_path / "p.yaml").write_text("mount: {height: 0.5, x: 0.2}\nsafety_distance_m: 0.05\n")
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(["b", "--out", "o", "--config", str(tmp_path / "p.yaml"), "--camera-yaw", "0.1"])
    cfg = _pipeline_config(args)
    assert (cfg.mount.height, cfg.mount.x, cfg.mount.yaw, cfg.safety_distance_m) == (0.5, 0.2, 0.1, 0.05)
    (tmp_path / "bad.yaml").write_text("safety: 1\n")
    with pytest.raises(ConfigError, match="unknown key"):
        _pipeline_config(parser.parse_args(["b", "--out", "o", "--config", str(tmp_path / "bad.yaml")]))


def test_bonirob_sample_to_bag_then_process(tmp_path: Path, model: Path, capsys: pytest.CaptureFixture) -> None:
    bag = tmp_path / "sample"
    assert main(["bag", "from-bonirob", "--sample", "--out", str(bag), "--no-progress"]) == 0
    assert "wrote 6 frames" in capsys.readouterr().out
    assert main(["bag", "info", str(bag)]) == 0
    assert "/camera/rgbn/image_raw" in capsys.readouterr().out
    assert main(["bag", "info", str(tmp_path / "nope")]) == 1
    assert capsys.readouterr().err.strip() == f"cropweed bag: error: {tmp_path / 'nope'}: no such bag"
    assert main(["bag", "from-bonirob", "--sample", "--out", str(bag)]) == 1  # exists: refused
    out = tmp_path / "out"
    assert main(["process", str(bag), "--out", str(out), "--model", str(model), "--no-progress",
                 "--overlay"]) == 0
    msgs = _read(out)
    assert len(msgs["/segmenter/label_mask"]) == 6 and len(msgs["/segmenter/overlay"]) == 6
    assert msgs["/segmenter/overlay"][0].encoding == "rgb8"


def test_bag_info_reads_the_mcap_summary_and_agrees_with_a_full_read(tmp_path: Path) -> None:
    from cropweed_ros.commands.bag import _info, _mcap_rows
    bag = tmp_path / "sample"
    assert main(["bag", "from-bonirob", "--sample", "--out", str(bag), "--no-progress"]) == 0
    fast = _mcap_rows(bag)
    assert fast is not None
    rows, span = fast
    from rosbags.highlevel import AnyReader
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        full = sorted((c.topic, c.msgtype, c.msgcount) for c in reader.connections)
    assert rows == full and span > 0
    assert "from the MCAP summary" in _info(bag)
    assert _mcap_rows(tmp_path / "missing") is None
