"""ROS-free helpers of ``scripts/bench_node.py``: process memory sampling, latency summaries, looped drives.

Resident memory is read from ``/proc/<pid>/status`` (``VmRSS``; Linux only, no psutil). A replay is
called *flat* when the resident memory at the end is within ``tolerance`` of the memory after the
warm-up frames.
"""
from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..types import CameraModel, Frame

__all__ = ["read_rss_mb", "read_thread_cpu_s", "thread_cpu_delta", "RssSample", "RssSampler", "LatencySummary",
           "summarise", "MemoryTrend", "memory_trend", "looped_frames"]


def read_rss_mb(pid: int, proc: Path = Path("/proc")) -> float:
    """Resident set size of process ``pid`` in MiB (``VmRSS`` of ``/proc/<pid>/status``)."""
    path = proc / str(pid) / "status"
    try:
        text = path.read_text()
    except OSError as err:
        raise InputError(f"{path}: cannot read the process status ({err})") from err
    for line in text.splitlines():
        if line.startswith("VmRSS:"):
            parts = line.split()
            if len(parts) >= 2 and parts[1].isdigit():
                return int(parts[1]) / 1024.0  # kB -> MiB
            break
    raise InputError(f"{path}: no VmRSS line (a zombie or kernel thread?)")


def read_thread_cpu_s(pid: int, proc: Path = Path("/proc")) -> dict[str, float]:
    """CPU seconds (user + system) per thread of process ``pid``, summed by thread name
    (``/proc/<pid>/task/*/stat``; the main thread carries the process's name)."""
    tick = os.sysconf("SC_CLK_TCK")
    out: dict[str, float] = {}
    try:
        tasks = list((proc / str(pid) / "task").iterdir())
    except OSError as err:
        raise InputError(f"{proc / str(pid)}: cannot list the threads ({err})") from err
    for task in tasks:
        try:
            text = (task / "stat").read_text()
        except OSError:  # the thread ended meanwhile
            continue
        name = text[text.index("(") + 1:text.rindex(")")]
        fields = text[text.rindex(")") + 2:].split()
        out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / tick  # utime, stime
    return out


def thread_cpu_delta(before: dict[str, float], after: dict[str, float]) -> dict[str, float]:
    """CPU seconds each thread name used between two :func:`read_thread_cpu_s` readings, largest first."""
    delta = {k: after[k] - before.get(k, 0.0) for k in after}
    return dict(sorted(((k, v) for k, v in delta.items() if v > 0), key=lambda kv: -kv[1]))


@dataclass(frozen=True)
class RssSample:
    """Resident memory of a process at one moment, with the frames done by then."""

    seconds: float  # since the sampler started
    frames: int
    rss_mb: float


class RssSampler:
    """Samples ``read_rss_mb(pid)`` every ``period`` s in a daemon thread; ``progress()`` gives frames done."""

    def __init__(self, pid: int, progress: Callable[[], int], period: float = 0.5) -> None:
        if not period > 0:
            raise InputError(f"sampling period must be > 0, got {period}")
        self.pid = pid
        self.period = period
        self.samples: list[RssSample] = []
        self._progress = progress
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"rss_{pid}", daemon=True)
        self._t0 = 0.0

    def _run(self) -> None:
        while True:
            try:
                rss = read_rss_mb(self.pid)
            except InputError:
                return  # the process is gone
            self.samples.append(RssSample(time.monotonic() - self._t0, int(self._progress()), rss))
            if self._stop.wait(self.period):
                return

    def start(self) -> RssSampler:
        self._t0 = time.monotonic()
        self._thread.start()
        return self

    def stop(self) -> list[RssSample]:
        self._stop.set()
        self._thread.join(5.0)
        return list(self.samples)


@dataclass(frozen=True)
class LatencySummary:
    """Mean, median and 95th percentile of a set of latencies (ms); NaN when empty."""

    n: int
    mean: float
    median: float
    p95: float

    def as_dict(self) -> dict[str, float]:
        return {"n": self.n, "mean": round(self.mean, 3), "median": round(self.median, 3),
                "p95": round(self.p95, 3)}


def summarise(values: Sequence[float]) -> LatencySummary:
    """Summary of ``values`` (non-finite values are ignored)."""
    v = np.asarray([x for x in values if math.isfinite(x)], dtype=np.float64)
    if v.size == 0:
        return LatencySummary(0, math.nan, math.nan, math.nan)
    return LatencySummary(int(v.size), float(v.mean()), float(np.median(v)), float(np.percentile(v, 95)))


@dataclass(frozen=True)
class MemoryTrend:
    """Resident memory over a replay: after warm-up, at the end, the maximum and the growth."""

    warmup_frames: int
    rss_warm_mb: float
    rss_end_mb: float
    rss_max_mb: float
    slope_mb_per_1000: float  # least-squares slope over the samples after warm-up
    growth: float             # (end - warm) / warm
    tolerance: float
    samples: int

    @property
    def flat(self) -> bool:
        return math.isfinite(self.growth) and self.growth < self.tolerance

    def as_dict(self) -> dict[str, object]:
        return {"warmup_frames": self.warmup_frames, "rss_warm_mb": round(self.rss_warm_mb, 1),
                "rss_end_mb": round(self.rss_end_mb, 1), "rss_max_mb": round(self.rss_max_mb, 1),
                "slope_mb_per_1000_frames": round(self.slope_mb_per_1000, 2),
                "growth": round(self.growth, 4), "tolerance": self.tolerance, "samples": self.samples,
                "verdict": "flat" if self.flat else "not flat"}


def memory_trend(samples: Sequence[RssSample], warmup_frames: int, tolerance: float = 0.05) -> MemoryTrend:
    """Trend of ``samples`` after ``warmup_frames``: warm = first sample at or after the warm-up,
    end = the last sample; InputError when no sample comes after the warm-up."""
    after = [s for s in samples if s.frames >= warmup_frames]
    if not after:
        done = max((s.frames for s in samples), default=0)
        raise InputError(f"no memory sample after the {warmup_frames}-frame warm-up "
                         f"({len(samples)} samples, {done} frames done)")
    warm, end = after[0], after[-1]
    slope = math.nan
    frames = np.array([s.frames for s in after], dtype=np.float64)
    if len(after) >= 2 and np.ptp(frames) > 0:
        slope = float(np.polyfit(frames, [s.rss_mb for s in after], 1)[0]) * 1000.0
    return MemoryTrend(warmup_frames, warm.rss_mb, end.rss_mb, max(s.rss_mb for s in samples), slope,
                       (end.rss_mb - warm.rss_mb) / warm.rss_mb, tolerance, len(samples))


def looped_frames(images: Sequence[np.ndarray], camera: CameraModel, stamp: Callable[[int], float],
                  count: int, frame_id: str = "camera_optical_frame") -> Iterator[Frame]:
    """``count`` frames whose images cycle through ``images`` while the stamps ``stamp(i)`` go on.

    The odometry of the whole drive is the caller's (for example the simulator's for ``count``
    frames), so time and poses stay continuous where the picture content repeats.
    """
    if not images:
        raise InputError("looped_frames needs at least one image")
    for i in range(count):
        yield Frame(images[i % len(images)], stamp(i), camera, frame_id=frame_id)
