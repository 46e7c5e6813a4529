"""The segmenter node's parameters: defaults, descriptions, ranges and validation in one place.

This module is ROS-free so that the defaults can be checked against ``config/segmenter.yaml``
without rclpy; the node turns :data:`PARAM_SPECS` into ``ParameterDescriptor`` objects.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from ..errors import ConfigError
from ..types import CameraMount

__all__ = ["SegmenterParams", "ParamSpec", "PARAM_SPECS", "validate_value", "check_params"]


@dataclass(frozen=True)
class SegmenterParams:
    """Every parameter of the ``segmenter`` node with its default (mirrored in config/segmenter.yaml)."""

    model_path: str = ""                      # '' = the shipped default model
    device: str = "cpu"                       # torch device: cpu, cuda, cuda:N
    threads: int = 1                          # torch intra-op threads on the CPU
    camera_height: float = 0.85               # metres above the ground
    camera_x: float = 0.0                     # optical centre forward of base_link, metres
    camera_y: float = 0.0                     # optical centre left of base_link, metres
    camera_yaw: float = 0.0                   # image "up" vs robot forward, radians (CCW)
    input_mode: str = "rgbn"                  # rgbn (one 4-channel topic) | separate (rgb + nir)
    image_topic: str = "/camera/rgbn/image_raw"
    camera_info_topic: str = "/camera/rgbn/camera_info"
    rgb_topic: str = "/camera/jai/rgb/image"
    nir_topic: str = "/camera/jai/nir/image"
    rgb_camera_info_topic: str = "/camera/jai/rgb/camera_info"
    odom_topic: str = "/odom"
    odom_frame: str = "odom"
    qos_reliability: str = "reliable"         # reliable | best_effort (inputs, policy latest)
    qos_depth: int = 5                        # history depth of input subscriptions (policy latest)
    pair_tolerance: float = 0.005             # max |stamp difference| of an rgb/nir pair, seconds
    overlap_margin: float = 0.0               # keyframe: footprint overlap allowed, fraction of length
    min_target_area: float = 2.0e-5           # weeds smaller than this (m^2) are not targets
    safety_distance: float = 0.02             # weeds closer than this to a crop (m) are near_crop
    withhold_near_crop: bool = True           # do not publish near_crop weeds as targets
    max_latency: float = 0.5                  # policy latest: drop frames older than this (s); 0 = off
    odom_wait: float = 0.2                    # lockstep: wait this long for odometry past the stamp (s)
    publish_overlay: bool = True              # compute ~/overlay (only while it has subscribers)
    policy: str = "latest"                    # latest (live, drops) | lockstep (replay, never drops)
    diagnostics_period: float = 1.0           # seconds between /diagnostics messages

    def mount(self) -> CameraMount:
        return CameraMount(self.camera_height, self.camera_x, self.camera_y, self.camera_yaw)


@dataclass(frozen=True)
class ParamSpec:
    """How a parameter is described to ROS: text, numeric range or allowed strings, read-only."""

    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = True


_TOPIC = "topic name"
PARAM_SPECS: dict[str, ParamSpec] = {
    "model_path": ParamSpec("model artifact (.pt); empty = the model shipped with the package"),
    "device": ParamSpec("torch device: cpu, cuda or cuda:N"),
    "threads": ParamSpec("torch intra-op threads", 1, 64),
    "camera_height": ParamSpec("camera height above the ground (m)", 0.05, 10.0),
    "camera_x": ParamSpec("camera optical centre forward of base_link (m)", -10.0, 10.0),
    "camera_y": ParamSpec("camera optical centre left of base_link (m)", -10.0, 10.0),
    "camera_yaw": ParamSpec("yaw of the image 'up' direction from the robot's forward axis (rad)",
                            -math.pi, math.pi),
    "input_mode": ParamSpec("rgbn: one 4-channel image topic + camera_info; separate: rgb + nir topics",
                            choices=("rgbn", "separate")),
    "image_topic": ParamSpec(f"{_TOPIC}: 4-channel image (rgba8 with NIR as alpha, bgra8, 8UC4)"),
    "camera_info_topic": ParamSpec(f"{_TOPIC}: CameraInfo of the 4-channel image"),
    "rgb_topic": ParamSpec(f"{_TOPIC}: colour image (rgb8/bgr8) in separate mode"),
    "nir_topic": ParamSpec(f"{_TOPIC}: NIR image (mono8) in separate mode"),
    "rgb_camera_info_topic": ParamSpec(f"{_TOPIC}: CameraInfo of the colour image in separate mode"),
    "odom_topic": ParamSpec(f"{_TOPIC}: nav_msgs/Odometry"),
    "odom_frame": ParamSpec("frame of the published weed targets (the odometry frame)"),
    "qos_reliability": ParamSpec("input QoS reliability (policy latest; lockstep is always reliable)",
                                 choices=("reliable", "best_effort")),
    "qos_depth": ParamSpec("input QoS history depth (policy latest; lockstep keeps all)", 1, 1000),
    "pair_tolerance": ParamSpec("max stamp difference of an rgb/nir pair (s)", 0.0, 1.0, read_only=False),
    "overlap_margin": ParamSpec("keyframe selection: allowed footprint overlap (fraction)", 0.0, 0.9),
    "min_target_area": ParamSpec("minimum weed area to report as a target (m^2)", 0.0, 1.0),
    "safety_distance": ParamSpec("weeds closer than this to a crop are flagged near_crop (m)", 0.0, 1.0),
    "withhold_near_crop": ParamSpec("do not publish weeds flagged near_crop as targets"),
    "max_latency": ParamSpec("policy latest: drop frames older than this when picked up (s); 0 = never",
                             0.0, 60.0, read_only=False),
    "odom_wait": ParamSpec("lockstep: wait up to this long for odometry past the image stamp (s)",
                           0.0, 10.0, read_only=False),
    "publish_overlay": ParamSpec("publish ~/overlay (computed only while subscribed)", read_only=False),
    "policy": ParamSpec("latest: live, newest frame wins, older pending frames dropped; "
                        "lockstep: replay, every frame in order (KEEP_ALL, RELIABLE)",
                        choices=("latest", "lockstep")),
    "diagnostics_period": ParamSpec("period of /diagnostics (s)", 0.1, 60.0),
}


def validate_value(name: str, value: Any) -> str | None:
    """None when ``value`` is acceptable for parameter ``name``; otherwise the reason."""
    fields = {f.name: f for f in dataclasses.fields(SegmenterParams)}
    if name not in fields:
        return f"unknown parameter {name!r}"
    default = getattr(SegmenterParams(), name)
    spec = PARAM_SPECS[name]
    want = type(default)
    if want is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if type(value) is not want:
        return f"{name}: expected {want.__name__}, got {value!r}"
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if not math.isfinite(value):
            return f"{name}: {value} is not finite"
        if spec.low is not None and spec.high is not None and not spec.low <= value <= spec.high:
            return f"{name}: {value} outside [{spec.low}, {spec.high}]"
    if spec.choices and value not in spec.choices:
        return f"{name}: {value!r} is not one of {list(spec.choices)}"
    if name == "device" and not (value == "cpu" or value == "cuda" or
                                 (value.startswith("cuda:") and value[5:].isdigit())):
        return f"device: {value!r} is not cpu, cuda or cuda:N"
    if name.endswith("_topic") and not value:
        return f"{name}: empty topic name"
    return None


def check_params(params: SegmenterParams) -> SegmenterParams:
    """Validate every field; raises ConfigError naming the first bad one."""
    for f in dataclasses.fields(params):
        reason = validate_value(f.name, getattr(params, f.name))
        if reason:
            raise ConfigError(reason)
    return params
