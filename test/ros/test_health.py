"""Diagnostics levels that mean something: judged over a sliding window and since start (ROS-free)."""
from __future__ import annotations

from cropweed_ros.ros.stats import ERROR, OK, WARN, HealthConfig, NodeStats, health


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _run(stats: NodeStats, clock: _Clock, seconds: int, *, good: int = 10, bad: int = 0,
         processed: int | None = None) -> None:
    """``seconds`` one-second periods of ``good`` + ``bad`` frames, reported every second."""
    for _ in range(seconds):
        for _ in range(good + bad):
            stats.on_received()
        for _ in range(bad):
            stats.on_error("encoding")
        for _ in range(good if processed is None else processed):
            clock.t += 0.01
            stats.on_processed(5.0, 6.0, 0.01, 0.02, 1.0)
        clock.t = float(int(clock.t) + 1)
        stats.snapshot(new_period=True)


def test_levels_over_the_window_and_since_start() -> None:
    clock = _Clock()
    s = NodeStats(clock=clock)
    cfg = HealthConfig(window_s=10.0)
    assert health(s.snapshot(), cfg)[0] == WARN  # nothing received yet
    _run(s, clock, 12)
    level, msg = health(s.snapshot(), cfg)
    assert level == OK and msg.startswith("ok, ") and "since start 120 processed" in msg
    _run(s, clock, 3, bad=1)  # a few bad inputs: WARN, counted over the window, not the last period only
    level, msg = health(s.snapshot(), cfg)
    assert level == WARN and "3 bad input(s) in the last" in msg and "3 bad" in msg
    _run(s, clock, 11)  # they leave the window: OK again, the total stays
    level, msg = health(s.snapshot(), cfg)
    assert level == OK and "3 bad" in msg
    _run(s, clock, 11, good=2, bad=8)  # most of the input is bad: ERROR
    level, msg = health(s.snapshot(), cfg)
    assert level == ERROR and "bad inputs for" in msg
    _run(s, clock, 11, good=10, processed=0)  # frames come in, nothing comes out: ERROR
    assert health(s.snapshot(), cfg)[0] == ERROR


def test_rate_and_lockstep_drops() -> None:
    clock = _Clock()
    s = NodeStats(clock=clock)
    _run(s, clock, 12, good=2)
    assert health(s.snapshot(), HealthConfig(min_rate_hz=5.0))[0] == WARN
    assert health(s.snapshot(), HealthConfig(min_rate_hz=1.0))[0] == OK
    s.on_dropped("busy")
    s.snapshot(new_period=True)
    assert health(s.snapshot(), HealthConfig())[0] == WARN
    assert health(s.snapshot(), HealthConfig(lockstep=True))[0] == ERROR


def test_a_stalled_input_warns_after_stall_timeout() -> None:
    clock = _Clock()
    s = NodeStats(clock=clock)
    cfg = HealthConfig(stall_timeout_s=3.0)
    _run(s, clock, 12)
    assert health(s.snapshot(), cfg)[0] == OK
    clock.t += 1.5  # quiet (2.5 s since the last image), but not for long
    assert health(s.snapshot(), cfg)[0] == OK
    clock.t += 1.0
    level, msg = health(s.snapshot(), cfg)
    assert level == WARN and msg.startswith("no image for 3.5 s (stall_timeout_s 3)") and "since start 120" in msg
    assert health(s.snapshot(), HealthConfig())[0] == OK  # 0: not checked
    s.set_received(s.received + 1)  # an image again
    assert health(s.snapshot(), cfg)[0] == OK
