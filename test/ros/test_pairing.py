"""ROS-free helpers of the node: stamp pairing, mailboxes, statistics."""
from __future__ import annotations

import threading

import pytest

from cropweed_ros.ros.pairing import LatestMailbox, QueueMailbox, StampPairer
from cropweed_ros.ros.stats import NodeStats


def test_pairer_matches_within_tolerance_and_discards_older() -> None:
    gone: list[tuple[str, float]] = []
    p: StampPairer[str, str] = StampPairer(0.01, on_discard=lambda s, t: gone.append((s, t)))
    assert p.add_a(1.0, "rgb1") is None
    assert p.add_a(2.0, "rgb2") is None
    assert p.add_b(2.005, "nir2") == ("rgb2", "nir2")
    assert gone == [("a", 1.0)]  # can no longer pair
    assert p.add_b(3.0, "nir3") is None
    assert p.add_a(3.02, "rgb3") is None  # outside the tolerance
    assert p.add_a(3.001, "rgb3b") == ("rgb3b", "nir3")


def test_pairer_depth_bounds_unpaired() -> None:
    gone: list[tuple[str, float]] = []
    p: StampPairer[int, int] = StampPairer(0.0, depth=2, on_discard=lambda s, t: gone.append((s, t)))
    for i in range(4):
        p.add_a(float(i), i)
    assert gone == [("a", 0.0), ("a", 1.0)]


def test_latest_mailbox_keeps_newest() -> None:
    box: LatestMailbox[int] = LatestMailbox()
    assert box.put(1) is None
    assert box.put(2) == 1  # dropped
    assert box.get(0.1) == 2
    assert box.get(0.01) is None
    box.close()
    assert box.get() is None


def test_queue_mailbox_keeps_all_in_order() -> None:
    box: QueueMailbox[int] = QueueMailbox()
    for i in range(3):
        assert box.put(i) is None
    assert [box.get(0.1) for _ in range(3)] == [0, 1, 2]
    t = threading.Timer(0.05, box.put, args=(7,))
    t.start()
    assert box.get(5.0) == 7


def test_stats_counts_and_rate() -> None:
    clock = iter([float(i) for i in range(100)])
    s = NodeStats(clock=lambda: next(clock))
    s.on_received()
    s.on_error("encoding")
    s.on_dropped("busy")
    for _ in range(3):
        s.on_processed(5.0, 7.0, 0.01, 0.02, 0.5, queue_s=0.003)
    snap = s.snapshot(new_period=True)
    assert (snap.received, snap.processed, snap.errors, snap.dropped_total) == (1, 3, {"encoding": 1}, 1)
    assert snap.model_ms == 5.0 and snap.latency_ms == 10.0 and snap.history_fill == 0.5
    assert snap.queue_ms == pytest.approx(3.0)
    assert 0 < snap.rate_hz <= 1.0
    assert snap.errors_in_period == 1
    assert s.snapshot().errors_in_period == 0
