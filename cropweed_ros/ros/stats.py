"""ROS-free book-keeping of the segmenter node: counters, latencies, rate, the diagnostics report.

Thread-safe: the subscription callbacks, the worker thread and the diagnostics timer all touch it.
"""
from __future__ import annotations

import threading
import time
from collections import Counter, deque
from dataclasses import dataclass

__all__ = ["NodeStats", "StatsSnapshot", "HealthConfig", "health", "OK", "WARN", "ERROR"]

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels


@dataclass(frozen=True)
class StatsSnapshot:
    """Totals since start-up plus rates and latencies over the recent window."""

    received: int
    processed: int
    dropped: dict[str, int]
    errors: dict[str, int]
    warnings: dict[str, int]
    rate_hz: float
    model_ms: float
    total_ms: float
    latency_ms: float  # receive -> published (queueing + processing)
    stamp_latency_ms: float  # header stamp -> published (meaningful with live clocks only)
    history_fill: float
    errors_in_period: int
    dropped_in_period: int
    # over the last ``window_s`` seconds (diagnostic_updater's sliding window), None before any report
    window_s: float = 0.0
    received_in_window: int = 0
    processed_in_window: int = 0
    errors_in_window: int = 0
    dropped_in_window: int = 0
    stale_in_window: int = 0
    queue_ms: float = 0.0  # receive -> the worker starts on the frame
    since_input_s: float = 0.0  # since the last image arrived (since start before the first)

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())

    @property
    def errors_total(self) -> int:
        return sum(self.errors.values())


class NodeStats:
    """Counts frames and failures by kind; averages latencies over the last ``window`` frames."""

    def __init__(self, window: int = 30, clock: object = time.monotonic) -> None:
        self._lock = threading.Lock()
        self._clock = clock
        self.received = 0
        self.processed = 0
        self.dropped: Counter[str] = Counter()
        self.errors: Counter[str] = Counter()
        self.warnings: Counter[str] = Counter()
        self._done: deque[float] = deque(maxlen=window)
        self._model: deque[float] = deque(maxlen=window)
        self._total: deque[float] = deque(maxlen=window)
        self._latency: deque[float] = deque(maxlen=window)
        self._stamp_latency: deque[float] = deque(maxlen=window)
        self._queue: deque[float] = deque(maxlen=window)
        self.history_fill = 0.0
        self._last_report = (0, 0)
        self.window_s = 10.0
        self._marks: deque[tuple[float, int, int, int, int, int]] = deque()  # (t, received, processed, ...)
        self._start = self.now()
        self._last_input = self._start

    def now(self) -> float:
        return float(self._clock())  # type: ignore[operator]

    def on_received(self) -> None:
        with self._lock:
            self.received += 1
            self._last_input = self.now()

    def set_received(self, n: int) -> None:
        """The number of input frames so far (the feeder counts them: rgbn images, rgb/nir pairs)."""
        with self._lock:
            if int(n) != self.received:
                self._last_input = self.now()
            self.received = int(n)

    def on_dropped(self, reason: str) -> None:
        with self._lock:
            self.dropped[reason] += 1

    def on_error(self, kind: str) -> None:
        with self._lock:
            self.errors[kind] += 1

    def on_warning(self, kind: str) -> None:
        with self._lock:
            self.warnings[kind] += 1

    def on_processed(self, model_ms: float, total_ms: float, latency_s: float, stamp_latency_s: float,
                     history_fill: float, queue_s: float = 0.0) -> None:
        with self._lock:
            self._queue.append(queue_s * 1e3)
            self.processed += 1
            self._done.append(self.now())
            self._model.append(model_ms)
            self._total.append(total_ms)
            self._latency.append(latency_s * 1e3)
            self._stamp_latency.append(stamp_latency_s * 1e3)
            self.history_fill = float(history_fill)

    def snapshot(self, *, new_period: bool = False) -> StatsSnapshot:
        """Current numbers; ``new_period`` starts a new diagnostics period (for *_in_period)."""
        def mean(d: deque[float]) -> float:
            return sum(d) / len(d) if d else 0.0

        with self._lock:
            done = list(self._done)
            rate = 0.0
            if len(done) >= 2 and done[-1] > done[0]:
                # frames per second over the window, but 0 once frames stop coming
                span = max(done[-1] - done[0], self.now() - done[-1])
                rate = (len(done) - 1) / span if span > 0 else 0.0
            errs, drops = sum(self.errors.values()), sum(self.dropped.values())
            last_errs, last_drops = self._last_report
            now = self.now()
            mark = (now, self.received, self.processed, errs, drops, self.warnings.get("stale", 0))
            # the window's base: the newest report mark at least window_s old, else the start
            while len(self._marks) > 1 and self._marks[1][0] <= now - self.window_s:
                self._marks.popleft()
            if self._marks and self._marks[0][0] <= now - self.window_s:
                base = self._marks[0]
            else:
                base = (self._start, 0, 0, 0, 0, 0)
            if new_period:
                self._last_report = (errs, drops)
                self._marks.append(mark)
            win = dict(zip(("received_in_window", "processed_in_window", "errors_in_window",
                            "dropped_in_window", "stale_in_window"),
                           (a - b for a, b in zip(mark[1:], base[1:], strict=True)), strict=True))
            return StatsSnapshot(self.received, self.processed, dict(self.dropped), dict(self.errors),
                                 dict(self.warnings), rate, mean(self._model), mean(self._total),
                                 mean(self._latency), mean(self._stamp_latency), self.history_fill,
                                 errs - last_errs, drops - last_drops, now - base[0],
                                 queue_ms=mean(self._queue), since_input_s=now - self._last_input, **win)


@dataclass(frozen=True)
class HealthConfig:
    """What the diagnostics level means (in the spirit of diagnostic_updater's FrequencyStatus and
    TimeStampStatus): judged over the last ``window_s`` seconds and since start."""

    window_s: float = 10.0
    min_rate_hz: float = 0.0       # WARN below this processed rate (0: not checked)
    error_ratio: float = 0.5       # ERROR when more than this share of the window's inputs is bad
    lockstep: bool = False         # in lockstep a drop is an ERROR (nothing may be dropped)
    stall_timeout_s: float = 0.0   # WARN when no image has come for this long (0: not checked)


def health(snap: StatsSnapshot, cfg: HealthConfig) -> tuple[int, str]:
    """(level, message) of the node from a snapshot: OK, WARN or ERROR with the reason, the window's
    figures and the totals since start."""
    total = f"since start {snap.processed} processed, {snap.errors_total} bad, {snap.dropped_total} dropped"
    w = f"{snap.window_s:.0f} s"
    if snap.received == 0:
        return (ERROR if snap.errors_total else WARN), f"no images received yet; {total}"
    bad_share = snap.errors_in_window / max(snap.received_in_window, 1)
    if snap.received_in_window > 0 and snap.processed_in_window == 0 and snap.window_s >= cfg.window_s:
        return ERROR, f"{snap.received_in_window} frames received in the last {w} but none processed; {total}"
    if snap.errors_in_window >= 3 and bad_share > cfg.error_ratio:
        return ERROR, (f"{snap.errors_in_window} bad inputs for {snap.received_in_window} frames in the last {w} "
                       f"({bad_share:.0%}); {total}")
    if cfg.lockstep and snap.dropped_in_window:
        return ERROR, f"{snap.dropped_in_window} frames dropped in lockstep in the last {w}; {total}"
    reasons = []
    if snap.errors_in_window:
        reasons.append(f"{snap.errors_in_window} bad input(s) in the last {w}")
    if snap.dropped_in_window:
        reasons.append(f"{snap.dropped_in_window} frame(s) dropped in the last {w}")
    if snap.stale_in_window:
        reasons.append(f"{snap.stale_in_window} frame(s) too old for targets in the last {w}")
    if cfg.min_rate_hz > 0 and snap.window_s >= cfg.window_s and snap.rate_hz < cfg.min_rate_hz:
        reasons.append(f"rate {snap.rate_hz:.1f} Hz below the minimum {cfg.min_rate_hz:g} Hz")
    if cfg.stall_timeout_s > 0 and snap.since_input_s > cfg.stall_timeout_s:
        reasons.insert(0, f"no image for {snap.since_input_s:.1f} s (stall_timeout_s {cfg.stall_timeout_s:g})")
    if reasons:
        return WARN, "; ".join(reasons) + f"; {total}"
    return OK, f"ok, {snap.rate_hz:.1f} Hz; {total}"
