"""`cropweed process` on a fuzz bag: every bad message skipped and counted by kind with its topic
and stamp, every good frame processed, outputs at the good frames' exact stamps; --strict stops."""
from __future__ import annotations

import re
from pathlib import Path

import pytest
import torch
from rosbags.highlevel import AnyReader

from cropweed_ros import codec
from cropweed_ros.bags.fuzz import BAD_CASES, write_fuzz_bag
from cropweed_ros.bags.process import ProcessOptions, process_bag
from cropweed_ros.codec import InputIssue
from cropweed_ros.errors import BagError
from cropweed_ros.model.artifact import ModelMetadata, export_model
from cropweed_ros.model.network import NetworkConfig, SequentialFCN


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    cfg = NetworkConfig(encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2)
    torch.manual_seed(0)
    return export_model(SequentialFCN(cfg), ModelMetadata(network=cfg, input_width=64, input_height=48,
                                                          ground_resolution_m=0.004),
                        tmp_path_factory.mktemp("m") / "tiny.pt")


def test_fuzz_bag_offline(tmp_path: Path, model: Path, fuzz_drive) -> None:  # type: ignore[no-untyped-def]
    frames, odometry = fuzz_drive
    fuzz = write_fuzz_bag(tmp_path / "fuzz", frames, odometry)
    assert len(fuzz.bad) == len(BAD_CASES)
    report = process_bag(fuzz.path, tmp_path / "out", ProcessOptions(model=model, progress=False))
    assert report.skipped == fuzz.expected_counts()
    assert report.frames == len(fuzz.good_stamps)  # nothing good was lost
    assert report.counters["frames_without_pose"] == 1  # the restart's frame, 500 s back; no good one
    for case, topic, ns, issue in fuzz.bad:  # each listed with its kind, topic and stamp
        if issue is not None:
            assert any(line.startswith(f"{issue.value}: {topic} @ {codec.fmt_ns(ns)}") for line in report.issues), \
                (case, report.issues)
    with AnyReader([tmp_path / "out"], default_typestore=codec.TYPESTORE) as reader:
        by_topic: dict[str, list[int]] = {}
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            head = msg.markers[0].header if conn.topic.endswith("markers") else msg.header
            by_topic.setdefault(conn.topic, []).append(codec.stamp_ns(head.stamp))
    # one mask and one set of targets per good frame, at its exact stamp; none for a bad one
    in_order = sorted(fuzz.good_stamps)
    for topic, stamps in by_topic.items():
        assert sorted(stamps) == in_order, topic


def _targets(bag: Path, out: Path, model: Path) -> dict[int, list]:
    process_bag(bag, out, ProcessOptions(model=model, progress=False))
    with AnyReader([out], default_typestore=codec.TYPESTORE) as reader:
        return {codec.stamp_ns(m.header.stamp): codec.parse_targets(m)
                for m in (reader.deserialize(raw, conn.msgtype) for conn, _, raw in reader.messages()
                          if conn.topic == "/segmenter/targets")}


def test_a_future_stamp_costs_the_frames_after_it_nothing(tmp_path: Path, model: Path,  # type: ignore[no-untyped-def]
                                                          fuzz_drive) -> None:
    """One image 1000 s in the future: rejected (stamp_jump); every good frame keeps the targets the
    clean bag gives it (the odometry is not moved past them, no restart follows)."""
    frames, odometry = fuzz_drive
    frames = frames[:30]
    clean = write_fuzz_bag(tmp_path / "clean", frames, odometry, cases=())
    fuzz = write_fuzz_bag(tmp_path / "fuzz", frames, odometry, spacing=5, cases=(("future", InputIssue.STAMP_JUMP),))
    got, want = _targets(fuzz.path, tmp_path / "out", model), _targets(clean.path, tmp_path / "out_clean", model)
    assert sorted(got) == sorted(want) == list(clean.good_stamps)
    assert sum(map(len, want.values())) > 0
    assert got == want


def test_fuzz_bag_strict(tmp_path: Path, model: Path, fuzz_drive) -> None:  # type: ignore[no-untyped-def]
    frames, odometry = fuzz_drive
    fuzz = write_fuzz_bag(tmp_path / "fuzz", frames, odometry)
    first = min((ns, topic) for _, topic, ns, issue in fuzz.bad if topic == "/odom")  # odometry is read first
    with pytest.raises(BagError, match=re.escape(f"{first[1]} @ {codec.fmt_ns(first[0])}") + ".*--strict"):
        process_bag(fuzz.path, tmp_path / "out", ProcessOptions(model=model, progress=False, strict=True))
    assert not (tmp_path / "out").exists()
