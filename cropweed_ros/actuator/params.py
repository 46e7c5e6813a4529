"""The ``stamper`` node's parameters: defaults, descriptions, ranges and validation (ROS-free).

The scheduler's settings take their defaults and ranges from
:class:`~cropweed_ros.actuator.scheduler.SchedulerConfig`; the node turns :data:`STAMPER_SPECS`
into ``ParameterDescriptor`` objects.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from ..config import check_value
from ..errors import ConfigError
from .scheduler import SchedulerConfig

__all__ = ["StamperParams", "StamperSpec", "STAMPER_SPECS", "validate_stamper_value", "check_stamper_params"]

_S = SchedulerConfig()


@dataclass(frozen=True)
class StamperParams:
    """Every parameter of the ``stamper`` node with its default."""

    targets_topic: str = "/segmenter/targets"   # sensor_msgs/PointCloud2 target data of the segmenter
    odom_topic: str = "/odom"                   # nav_msgs/Odometry
    trigger_topic: str = "~/triggers"           # std_msgs/String, one JSON trigger per message
    odom_frame: str = "odom"                    # target data in another frame is rejected
    skip_near_crop: bool = True                 # ignore targets the segmenter marks near a crop
    qos_depth: int = 200                        # history depth of the (reliable) subscriptions
    diagnostics_period: float = 1.0
    camera_x: float = _S.camera_x
    camera_y: float = _S.camera_y
    tool_offset_x: float = _S.tool_offset_x
    tool_offset_y: float = _S.tool_offset_y
    tool_radius: float = _S.tool_radius
    tool_reach: float = _S.tool_reach
    actuation_delay: float = _S.actuation_delay
    lookahead: float = _S.lookahead
    late_tolerance: float = _S.late_tolerance
    min_speed: float = _S.min_speed
    forget_distance: float = _S.forget_distance
    odom_max_gap_s: float = _S.odom_max_gap_s
    odom_max_jump_m: float = _S.odom_max_jump_m

    def scheduler_config(self) -> SchedulerConfig:
        return SchedulerConfig(**{f.name: getattr(self, f.name) for f in dataclasses.fields(SchedulerConfig)})


@dataclass(frozen=True)
class StamperSpec:
    """How a parameter is described to ROS: text, numeric range, read-only."""

    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = True


def _sched(text: str, name: str) -> StamperSpec:
    lo, hi = SchedulerConfig.RANGES[name]
    return StamperSpec(text, lo, hi, read_only=False)


STAMPER_SPECS: dict[str, StamperSpec] = {
    "targets_topic": StamperSpec("topic name: the segmenter's target data (sensor_msgs/PointCloud2: id, x, y, "
                                 "area, confidence, near_crop, withheld per target)"),
    "odom_topic": StamperSpec("topic name: nav_msgs/Odometry; every message is one planning step"),
    "trigger_topic": StamperSpec("topic name: std_msgs/String, a JSON trigger {id, fire_time, impact_time, "
                                 "x, y, lateral, planned_at} per stamp"),
    "odom_frame": StamperSpec("frame of the targets (the odometry frame); target data in others is rejected"),
    "skip_near_crop": StamperSpec("ignore targets that the segmenter marks near a crop", read_only=False),
    "qos_depth": StamperSpec("history depth of the reliable subscriptions", 1, 10000),
    "diagnostics_period": StamperSpec("period of /diagnostics (s)", 0.05, 60.0),
    "camera_x": _sched("camera optical centre forward of base_link (m), as the segmenter's", "camera_x"),
    "camera_y": _sched("camera optical centre left of base_link (m), as the segmenter's", "camera_y"),
    "tool_offset_x": _sched("tool centre behind the camera along the driving direction (m)", "tool_offset_x"),
    "tool_offset_y": _sched("tool centre left of the camera (m)", "tool_offset_y"),
    "tool_radius": _sched("radius of the stamp's footprint (m)", "tool_radius"),
    "tool_reach": _sched("lateral positioning range of the stamp, +- around tool_offset_y (m); 0 = fixed",
                         "tool_reach"),
    "actuation_delay": _sched("time from the command to the impact (s)", "actuation_delay"),
    "lookahead": _sched("commands due within this time after an odometry stamp are sent at it (s); "
                        "more than one odometry period", "lookahead"),
    "late_tolerance": _sched("a command due in the past still fires if it overshoots at most this (m)",
                             "late_tolerance"),
    "min_speed": _sched("no firing below this forward speed (m/s): stopped or reversing", "min_speed"),
    "forget_distance": _sched("targets this far behind the tool are forgotten (m)", "forget_distance"),
    "odom_max_gap_s": _sched("odometry gap that counts as a discontinuity (s)", "odom_max_gap_s"),
    "odom_max_jump_m": _sched("unexplained odometry jump that counts as a discontinuity (m)",
                              "odom_max_jump_m"),
}


def validate_stamper_value(name: str, value: Any) -> str | None:
    """None when ``value`` is acceptable for parameter ``name``; otherwise the reason."""
    fields = {f.name for f in dataclasses.fields(StamperParams)}
    if name not in fields:
        return f"unknown parameter {name!r}"
    return check_value(name, value, getattr(StamperParams(), name), STAMPER_SPECS[name])


def check_stamper_params(params: StamperParams) -> StamperParams:
    """Validate every field; raises ConfigError naming the first bad one."""
    for f in dataclasses.fields(params):
        reason = validate_stamper_value(f.name, getattr(params, f.name))
        if reason:
            raise ConfigError(reason)
    params.scheduler_config()  # cross-field checks
    return params
