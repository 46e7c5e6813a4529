"""actuator layer: the ROS-free stamping scheduler and the field score (simulated drives)."""
from __future__ import annotations

from .scheduler import Scheduler, SchedulerConfig, SchedulerCounters, Target, TargetStatus, Trigger

__all__ = ["Scheduler", "SchedulerConfig", "SchedulerCounters", "Target", "TargetStatus", "Trigger"]
