"""The ROS-free stamp scheduler: exactly once, late targets, stop/reverse, delay compensation."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cropweed_ros.actuator.scheduler import Scheduler, SchedulerConfig, Target, TargetStatus, Trigger
from cropweed_ros.errors import ConfigError, InputError
from cropweed_ros.types import Pose2D

RATE = 20.0  # odometry Hz
CFG = SchedulerConfig(tool_offset_x=0.4, tool_offset_y=0.0, tool_radius=0.015, tool_reach=0.2,
                      actuation_delay=0.1, lookahead=0.06)


def drive(sched: Scheduler, x_of_t, t0: float, t1: float, twist: bool = True) -> list[tuple[Trigger, Pose2D]]:
    """Feed poses x(t) (straight along odom x) from t0 to t1 at RATE; returns (trigger, pose)."""
    out = []
    n0, n1 = round(t0 * RATE), round(t1 * RATE)
    for n in range(n0, n1 + 1):
        t = n / RATE
        x = x_of_t(t)
        v = (x_of_t(t + 1e-4) - x_of_t(t - 1e-4)) / 2e-4 if twist else 0.0
        pose = Pose2D(t, x, 0.0, 0.0, v, 0.0, 0.0)
        out += [(trig, pose) for trig in sched.add_odometry(pose)]
    return out


def const(v: float, x0: float = 0.0):
    return lambda t: x0 + v * t


def test_fires_exactly_once_with_delay_compensation() -> None:
    s = Scheduler(CFG)
    drive(s, const(0.3), 0.0, 0.5)
    s.update_targets([Target(7, 1.0, 0.05, 0.5)])
    fired = drive(s, const(0.3), 0.55, 10.0)
    assert len(fired) == 1
    trig, pose = fired[0]
    # tool centre (0.4 m behind base_link) over x = 1.0 at t = 1.4 / 0.3
    assert trig.impact_time == pytest.approx(1.4 / 0.3, abs=1e-9)
    assert trig.fire_time == pytest.approx(1.4 / 0.3 - 0.1, abs=1e-9)
    assert pose.stamp <= trig.fire_time < pose.stamp + CFG.lookahead
    assert trig.planned_at == pose.stamp
    assert (trig.id, trig.x, trig.y, trig.lateral) == (7, 1.0, 0.05, pytest.approx(0.05))
    # the same id again, refined or not, never fires a second time
    s.update_targets([Target(7, 1.002, 0.05, 5.0)])
    assert drive(s, const(0.3), 10.05, 11.0) == []
    assert s.status(7) is TargetStatus.FIRED
    assert s.counters.fired == 1 and s.counters.targets == 1


@pytest.mark.parametrize("speed", [0.1, 0.3, 1.2])
@pytest.mark.parametrize("delay", [0.0, 0.05, 0.25])
def test_delay_compensation_predicts_from_the_current_velocity(speed: float, delay: float) -> None:
    cfg = dataclasses.replace(CFG, actuation_delay=delay)
    s = Scheduler(cfg)
    s.update_targets([Target(1, 2.0, 0.0, 0.0), Target(2, 2.5, -0.1, 0.0)])
    fired = drive(s, const(speed, x0=0.5), 0.0, 4.0 / speed)
    assert [t.id for t, _ in fired] == [1, 2]
    for trig, _ in fired:
        # at fire_time + delay the tool centre (x - 0.4) is over the target
        assert trig.fire_time + delay == pytest.approx(trig.impact_time)
        assert 0.5 + speed * trig.impact_time - 0.4 == pytest.approx(trig.x, abs=1e-9)


def test_velocity_from_poses_when_the_odometry_has_no_twist() -> None:
    s = Scheduler(CFG)
    s.update_targets([Target(1, 1.0, 0.0, 0.0)])
    fired = drive(s, const(0.25), 0.0, 10.0, twist=False)
    assert len(fired) == 1
    assert fired[0][0].impact_time == pytest.approx(1.4 / 0.25, abs=1e-9)


def test_refined_position_before_firing_is_used() -> None:
    s = Scheduler(CFG)
    s.update_targets([Target(3, 1.0, 0.0, 0.0)])
    drive(s, const(0.3), 0.0, 1.0)
    s.update_targets([Target(3, 1.03, 0.01, 1.0)])
    (trig, _), = drive(s, const(0.3), 1.05, 10.0)
    assert (trig.x, trig.y) == (1.03, 0.01)
    assert trig.impact_time == pytest.approx(1.43 / 0.3)


def test_duplicates_within_the_tool_radius_are_not_stamped_twice() -> None:
    s = Scheduler(CFG)
    s.update_targets([Target(1, 1.0, 0.0, 0.0)])
    drive(s, const(0.3), 0.0, 5.0)
    assert s.counters.fired == 1
    # a new id for the same weed (tracker lost it), a pending pair within the radius, one farther away
    s.update_targets([Target(2, 1.01, 0.005, 5.0), Target(3, 2.0, 0.0, 5.0), Target(4, 2.01, 0.0, 5.0),
                      Target(5, 2.5, 0.0, 5.0)])
    fired = drive(s, const(0.3), 5.05, 12.0)
    assert sorted(t.id for t, _ in fired) == [3, 5]
    assert s.status(2) is TargetStatus.DUPLICATE and s.status(4) is TargetStatus.DUPLICATE
    assert s.counters.duplicates == 2 and s.counters.fired == 3


def test_late_targets_are_missed_never_fired_backwards() -> None:
    s = Scheduler(CFG)
    drive(s, const(0.3), 0.0, 5.0)  # planned at the next step, 5.05 s: tool at 1.115 m, 3 cm per delay
    s.update_targets([Target(1, 1.0, 0.0, 4.0),      # tool long past
                      Target(2, 1.11, 0.0, 4.0),     # tool just past
                      Target(3, 1.13, 0.0, 4.0),     # a command now would overshoot 1.5 cm
                      Target(4, 1.2, 0.0, 4.0)])     # in time
    fired = drive(s, const(0.3), 5.05, 10.0)
    assert sorted(t.id for t, _ in fired) == [4]
    assert s.counters.late == 3
    assert all(s.status(i) is TargetStatus.MISSED for i in (1, 2, 3))
    # within late_tolerance (5 mm overshoot): fired at once, at the current stamp
    s2 = Scheduler(CFG)
    drive(s2, const(0.3), 0.0, 5.0)
    s2.update_targets([Target(9, 1.142, 0.0, 4.0)])  # 3 mm overshoot
    (trig, pose), = drive(s2, const(0.3), 5.05, 6.0)
    assert trig.fire_time == pose.stamp == pytest.approx(5.05)
    assert trig.fire_time >= trig.planned_at


def test_no_firing_while_stopped_then_fire_when_moving() -> None:
    def x_of_t(t: float) -> float:  # drive, stop for 3 s with the target 5 cm ahead of the tool, go on
        return 0.3 * t if t < 2.0 else 0.6 if t < 5.0 else 0.6 + 0.3 * (t - 5.0)

    s = Scheduler(CFG)
    s.update_targets([Target(1, 0.25, 0.0, 0.0)])
    fired = drive(s, x_of_t, 0.0, 8.0)
    assert len(fired) == 1
    trig, pose = fired[0]
    assert pose.vx == pytest.approx(0.3) and trig.fire_time > 5.0
    assert 0.6 + 0.3 * (trig.impact_time - 5.0) - 0.4 == pytest.approx(0.25, abs=1e-9)


def test_reverse_past_an_unfired_target_then_fire_on_the_forward_pass() -> None:
    # forward to x=1.6 (tool 1.2), back to x=0.8 (tool 0.4), forward again
    def x_of_t(t: float) -> float:
        if t < 4.0:
            return 0.4 * t
        if t < 8.0:
            return 1.6 - 0.2 * (t - 4.0)
        return 0.8 + 0.3 * (t - 8.0)

    s = Scheduler(CFG)
    drive(s, x_of_t, 0.0, 3.5)                        # tool at 1.0 m, going forward
    s.update_targets([Target(1, 0.9, 0.0, 3.5)])      # the tool is past it: missed...
    fired = drive(s, x_of_t, 3.55, 8.0)               # ...and reversing back over it: no stamp
    assert fired == [] and s.status(1) is TargetStatus.MISSED and s.counters.late == 1
    fired = drive(s, x_of_t, 8.05, 12.0)
    assert len(fired) == 1
    trig, pose = fired[0]
    assert pose.vx > 0 and trig.impact_time > 8.0
    assert 0.8 + 0.3 * (trig.impact_time - 8.0) - 0.4 == pytest.approx(0.9, abs=1e-9)
    assert s.counters.refired_after_reverse == 1 and s.counters.fired == 1


def test_target_passed_while_reversing_is_not_fired() -> None:
    def x_of_t(t: float) -> float:  # reverse from x=2.0 at 0.3 m/s
        return 2.0 - 0.3 * t

    s = Scheduler(CFG)
    s.update_targets([Target(1, 1.0, 0.0, 0.0)])  # behind the tool (1.6 m), passed backwards at t=2
    assert drive(s, x_of_t, 0.0, 4.0) == []
    assert s.status(1) is TargetStatus.PENDING


def test_lateral_reach() -> None:
    s = Scheduler(CFG)  # reach 0.2 + radius 0.015
    s.update_targets([Target(1, 1.0, 0.21, 0.0), Target(2, 1.5, -0.3, 0.0)])
    fired = drive(s, const(0.3), 0.0, 8.0)
    assert [t.id for t, _ in fired] == [1]
    assert fired[0][0].lateral == pytest.approx(0.2)  # clamped; the footprint still covers it
    assert s.counters.out_of_reach == 1 and s.status(2) is TargetStatus.MISSED


def test_odometry_discontinuity_forgets_targets() -> None:
    s = Scheduler(CFG)
    s.update_targets([Target(1, 3.0, 0.0, 0.0)])
    drive(s, const(0.3), 0.0, 1.0)
    s.add_odometry(Pose2D(0.5, 0.0, 0.0, 0.0, 0.3))  # time went back (bag loop)
    assert s.counters.resets == 1 and s.status(1) is None and s.pending == 0


def test_far_behind_targets_are_forgotten() -> None:
    s = Scheduler(CFG)
    drive(s, const(0.3), 0.0, 10.0)
    s.update_targets([Target(1, 0.5, 0.0, 9.0)])  # 2.1 m behind the tool
    drive(s, const(0.3), 10.05, 10.1)
    assert s.status(1) is TargetStatus.MISSED and s.counters.forgotten_unfired == 1
    assert s.pending == 0


def test_trigger_json_round_trip() -> None:
    t = Trigger(12, 1462871950.123456789, 1462871950.223456789, 1.5, -0.25, 0.01, 1462871950.1)
    assert Trigger.from_json(t.to_json()) == t
    with pytest.raises(InputError, match="not a trigger message"):
        Trigger.from_json('{"id": 1}')


@pytest.mark.parametrize("field,value", [("tool_radius", 0.0), ("actuation_delay", -0.1),
                                         ("tool_offset_x", math.nan), ("lookahead", 5.0)])
def test_config_out_of_range(field: str, value: float) -> None:
    with pytest.raises(ConfigError, match=field):
        SchedulerConfig(**{field: value})


def test_non_finite_target_rejected() -> None:
    with pytest.raises(InputError, match="target 4 has a non-finite position"):
        Scheduler(CFG).update_targets([Target(4, np.nan, 0.0, 0.0)])


def test_tool_position_follows_the_camera_mount() -> None:
    cfg = SchedulerConfig(camera_x=0.3, camera_y=-0.1, tool_offset_x=0.5, tool_offset_y=0.05)
    assert (cfg.tool_x, cfg.tool_y) == (pytest.approx(-0.2), pytest.approx(-0.05))
