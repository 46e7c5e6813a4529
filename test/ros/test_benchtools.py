"""The node benchmark's ROS-free helpers (scripts/bench_node.py)."""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from cropweed_ros.errors import InputError
from cropweed_ros.ros.benchtools import (
    RssSample,
    looped_frames,
    memory_trend,
    read_rss_mb,
    read_thread_cpu_s,
    summarise,
    thread_cpu_delta,
)
from cropweed_ros.types import CameraModel


def test_read_rss_of_this_process() -> None:
    assert 1.0 < read_rss_mb(os.getpid()) < 64_000


def test_read_rss_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="cannot read"):
        read_rss_mb(123, proc=tmp_path)
    (tmp_path / "7").mkdir()
    (tmp_path / "7" / "status").write_text("Name: zombie\n")
    with pytest.raises(InputError, match="no VmRSS"):
        read_rss_mb(7, proc=tmp_path)


def test_thread_cpu_by_name(tmp_path: Path) -> None:
    task = tmp_path / "9" / "task"
    tick = os.sysconf("SC_CLK_TCK")
    for tid, name, ut, st in [(9, "segmenter", 3 * tick, tick), (10, "cw_worker", 8 * tick, 0), (11, "dds (x) rx", tick, 0)]:
        (task / str(tid)).mkdir(parents=True)
        rest = " ".join(["S"] + ["0"] * 10 + [str(ut), str(st)] + ["0"] * 5)
        (task / str(tid) / "stat").write_text(f"{tid} ({name}) {rest}\n")
    before = read_thread_cpu_s(9, proc=tmp_path)
    assert before == {"segmenter": 4.0, "cw_worker": 8.0, "dds (x) rx": 1.0}  # a name with ") " in it too
    after = {**before, "cw_worker": 10.5, "new": 0.5}
    assert list(thread_cpu_delta(before, after).items()) == [("cw_worker", 2.5), ("new", 0.5)]
    assert read_thread_cpu_s(os.getpid())  # this process: at least its main thread
    with pytest.raises(InputError, match="cannot list the threads"):
        read_thread_cpu_s(123, proc=tmp_path)


def test_summarise() -> None:
    s = summarise([1.0, 2.0, 3.0, float("nan")])
    assert (s.n, s.mean, s.median) == (3, 2.0, 2.0)
    assert math.isnan(summarise([]).mean)


@pytest.mark.parametrize("growth, flat", [(0.0, True), (0.2, False)])
def test_memory_trend(growth: float, flat: bool) -> None:
    samples = [RssSample(i * 0.5, i * 10, 400.0 * (1 + growth * i / 99)) for i in range(100)]
    trend = memory_trend(samples, warmup_frames=0)
    assert trend.flat is flat
    assert trend.as_dict()["verdict"] == ("flat" if flat else "not flat")


def test_memory_trend_needs_samples_after_warmup() -> None:
    with pytest.raises(InputError, match="no memory sample after the 100-frame warm-up"):
        memory_trend([RssSample(0.0, 5, 300.0)], warmup_frames=100)


def test_looped_frames_cycle_images_with_increasing_stamps() -> None:
    cam = CameraModel(8, 6, 10.0, 10.0, 4.0, 3.0)
    imgs = [np.full((6, 8, 4), v, np.uint8) for v in (1, 2)]
    frames = list(looped_frames(imgs, cam, lambda i: 100.0 + 0.5 * i, 5))
    assert [int(f.image[0, 0, 0]) for f in frames] == [1, 2, 1, 2, 1]
    assert [f.stamp for f in frames] == [100.0, 100.5, 101.0, 101.5, 102.0]
    with pytest.raises(InputError, match="at least one image"):
        list(looped_frames([], cam, float, 1))
