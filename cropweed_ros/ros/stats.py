"""ROS-free book-keeping of the segmenter node: counters, latencies, rate, the diagnostics report.

Thread-safe: the subscription callbacks, the worker thread and the diagnostics timer all touch it.
"""
from __future__ import annotations

import threading
import time
from collections import Counter, deque
from dataclasses import dataclass

__all__ = ["NodeStats", "StatsSnapshot"]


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
        self.history_fill = 0.0
        self._last_report = (0, 0)

    def now(self) -> float:
        return float(self._clock())  # type: ignore[operator]

    def on_received(self) -> None:
        with self._lock:
            self.received += 1

    def set_received(self, n: int) -> None:
        """The number of input frames so far (the feeder counts them: rgbn images, rgb/nir pairs)."""
        with self._lock:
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
                     history_fill: float) -> None:
        with self._lock:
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
            if new_period:
                self._last_report = (errs, drops)
            return StatsSnapshot(self.received, self.processed, dict(self.dropped), dict(self.errors),
                                 dict(self.warnings), rate, mean(self._model), mean(self._total),
                                 mean(self._latency), mean(self._stamp_latency), self.history_fill,
                                 errs - last_errs, drops - last_drops)
