"""The segmenter node's parameters: defaults, descriptions, ranges and validation in one place.

This module is ROS-free so that the defaults can be checked against ``config/segmenter.yaml``
without rclpy; the node turns :data:`PARAM_SPECS` into ``ParameterDescriptor`` objects. The
pipeline's settings take their defaults from :class:`~cropweed_ros.pipeline.PipelineConfig`.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from .. import codec
from ..config import check_value
from ..errors import ConfigError
from ..pipeline import PipelineConfig
from ..pipeline.feeder import DEFAULT_MAX_IMAGE_PIXELS, FeederConfig
from ..types import CameraMount

__all__ = ["SegmenterParams", "ParamSpec", "PARAM_SPECS", "validate_value", "check_params", "parse_override"]

_PIPE = PipelineConfig()
_MOUNT = CameraMount()


@dataclass(frozen=True)
class SegmenterParams:
    """Every parameter of the ``segmenter`` node with its default (mirrored in config/segmenter.yaml)."""

    model_path: str = ""                      # '' = the shipped default model
    device: str = "cpu"                       # torch device: cpu, cuda, cuda:N
    threads: int = 1                          # torch intra-op threads on the CPU
    precision: str = "fp32"                   # fp32 (exact) | bf16 (CPU AMX or GPU) | fp16 (GPU)
    backend: str = "auto"                     # auto | fused | script | eager (see InferenceOptions)
    camera_height: float = _MOUNT.height      # metres above the ground
    camera_x: float = _MOUNT.x                # optical centre forward of base_link, metres
    camera_y: float = _MOUNT.y                # optical centre left of base_link, metres
    camera_yaw: float = _MOUNT.yaw            # image "up" vs robot forward, radians (CCW)
    input_mode: str = "rgbn"                  # rgbn (one 4-channel topic) | separate (rgb + nir)
    image_topic: str = codec.IMAGE_TOPIC
    camera_info_topic: str = codec.CAMERA_INFO_TOPIC
    rgb_topic: str = codec.RGB_TOPIC
    nir_topic: str = codec.NIR_TOPIC
    rgb_camera_info_topic: str = codec.RGB_CAMERA_INFO_TOPIC
    odom_topic: str = codec.ODOM_TOPIC
    odom_frame: str = "odom"
    qos_reliability: str = "reliable"         # reliable | best_effort (inputs, policy latest)
    qos_depth: int = 5                        # history depth of input subscriptions (policy latest)
    pair_tolerance: float = 0.005             # max |stamp difference| of an rgb/nir pair, seconds
    max_image_pixels: int = DEFAULT_MAX_IMAGE_PIXELS  # larger images are rejected (too_large)
    overlap_margin: float = _PIPE.overlap_margin        # keyframes: allowed footprint overlap
    min_target_area: float = _PIPE.min_weed_area_m2     # weeds smaller than this (m^2): no target
    safety_distance: float = _PIPE.safety_distance_m    # weeds closer to a crop (m): near_crop
    withhold_near_crop: bool = _PIPE.withhold_near_crop  # do not publish near_crop weeds
    max_latency: float = _PIPE.max_latency_s            # policy latest: older frames get no targets
    # lockstep: wait up to this long for odometry past the stamp (s). The wait ends when it comes. A
    # reliable sample a reader missed holds back the later ones until the writer's next heartbeat
    # (Fast DDS: every 3 s); at 0.2 s that lost the pose of 2-11 of 12 frames in 3 of 5 fieldtest
    # --via-node runs, and 2 of 8 frames once at 1.0 s with the shipped profile
    odom_wait: float = 3.5
    publish_overlay: bool = True              # compute ~/overlay (only while it has subscribers)
    policy: str = "latest"                    # latest (live, drops) | lockstep (replay, never drops)
    diagnostics_period: float = 1.0           # seconds between /diagnostics messages
    diagnostics_window: float = 10.0          # seconds the diagnostics level is judged over
    min_rate: float = 0.0                     # WARN when processing slower than this (Hz); 0 = off
    stall_timeout_s: float = 3.0              # WARN when no image has come for this long (s); 0 = off

    def mount(self) -> CameraMount:
        return CameraMount(self.camera_height, self.camera_x, self.camera_y, self.camera_yaw)

    def feeder_config(self) -> FeederConfig:
        """The frame admission these parameters stand for (the same rules as ``cropweed process``)."""
        return FeederConfig(input_mode=self.input_mode, image_topic=self.image_topic,  # type: ignore[arg-type]
                            camera_info_topic=self.camera_info_topic, rgb_topic=self.rgb_topic,
                            nir_topic=self.nir_topic, rgb_camera_info_topic=self.rgb_camera_info_topic,
                            odom_topic=self.odom_topic, pair_tolerance_s=self.pair_tolerance,
                            max_image_pixels=self.max_image_pixels)

    def pipeline_config(self) -> PipelineConfig:
        """The pipeline settings these parameters stand for (the rest keep PipelineConfig's defaults)."""
        return dataclasses.replace(_PIPE, mount=self.mount(), overlap_margin=self.overlap_margin,
                                   min_weed_area_m2=self.min_target_area,
                                   safety_distance_m=self.safety_distance,
                                   withhold_near_crop=self.withhold_near_crop,
                                   max_latency_s=self.max_latency)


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
    "precision": ParamSpec("inference precision: fp32 (exact), bf16 (autocast; CPU with AMX or "
                           "GPU), fp16 (GPU only); see cropweed bench --paths", choices=("fp32", "bf16", "fp16")),
    "backend": ParamSpec("inference path: auto (fused on the CPU, TorchScript on a GPU, eager for bf16/fp16), "
                         "fused, script or eager; see cropweed bench --paths",
                         choices=("auto", "fused", "script", "eager")),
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
    "max_image_pixels": ParamSpec("images with more pixels (width x height) are rejected as too_large before "
                                  "any processing", 1, 1 << 30),
    "overlap_margin": ParamSpec("keyframe selection: allowed footprint overlap (fraction)", 0.0, 0.9),
    "min_target_area": ParamSpec("minimum weed area to report as a target (m^2)", 0.0, 1.0,
                                 read_only=False),
    "safety_distance": ParamSpec("weeds closer than this to a crop are flagged near_crop (m)", 0.0, 1.0,
                                 read_only=False),
    "withhold_near_crop": ParamSpec("do not publish weeds flagged near_crop as targets", read_only=False),
    "max_latency": ParamSpec("policy latest: frames older than this (node clock - stamp, s) get a mask "
                             "but no targets", 0.0, 60.0, read_only=False),
    "odom_wait": ParamSpec("lockstep: wait up to this long for odometry past the image stamp (s)",
                           0.0, 10.0, read_only=False),
    "publish_overlay": ParamSpec("publish ~/overlay (computed only while subscribed)", read_only=False),
    "policy": ParamSpec("latest: live, newest frame wins, older pending frames dropped; "
                        "lockstep: replay, every frame in order (KEEP_ALL, RELIABLE)",
                        choices=("latest", "lockstep")),
    "diagnostics_period": ParamSpec("period of /diagnostics (s)", 0.1, 60.0),
    "diagnostics_window": ParamSpec("sliding window of the diagnostics level (s): ERROR when frames come in and "
                                    "none is processed, or most input is bad; WARN on any bad input or drop",
                                    0.5, 3600.0),
    "min_rate": ParamSpec("WARN in /diagnostics when frames are processed slower than this (Hz); 0 = no check",
                          0.0, 1000.0, read_only=False),
    "stall_timeout_s": ParamSpec("WARN in /diagnostics when no camera image has arrived for this long (s); "
                                 "0 = no check", 0.0, 3600.0, read_only=False),
}


def validate_value(name: str, value: Any) -> str | None:
    """None when ``value`` is acceptable for parameter ``name``; otherwise the reason."""
    fields = {f.name: f for f in dataclasses.fields(SegmenterParams)}
    if name not in fields:
        return f"unknown parameter {name!r}"
    reason = check_value(name, value, getattr(SegmenterParams(), name), PARAM_SPECS[name])
    if reason:
        return reason
    if name == "device" and not (value == "cpu" or value == "cuda" or
                                 (value.startswith("cuda:") and value[5:].isdigit())):
        return f"device: {value!r} is not cpu, cuda or cuda:N"
    return None


def check_params(params: SegmenterParams) -> SegmenterParams:
    """Validate every field; raises ConfigError naming the first bad one."""
    for f in dataclasses.fields(params):
        reason = validate_value(f.name, getattr(params, f.name))
        if reason:
            raise ConfigError(reason)
    return params


def parse_override(name: str, text: str) -> Any:
    """A parameter's value from its text (a launch argument ``name:=text``), typed like its default.

    ``bool``: true/false (any case); ``int``/``float``: numbers; ``str``: as given. Raises
    ConfigError naming the parameter for an unknown name, an unparsable or an out-of-range value.
    """
    fields = {f.name: f for f in dataclasses.fields(SegmenterParams)}
    if name not in fields:
        raise ConfigError(f"unknown parameter {name!r}")
    default = getattr(SegmenterParams(), name)
    value: Any
    try:
        if isinstance(default, bool):
            low = text.strip().lower()
            if low not in ("true", "false"):
                raise ValueError(text)
            value = low == "true"
        elif isinstance(default, int):
            value = int(text)
        elif isinstance(default, float):
            value = float(text)
        else:
            value = text
    except ValueError:
        raise ConfigError(f"{name}: {text!r} is not a {type(default).__name__}") from None
    reason = validate_value(name, value)
    if reason:
        raise ConfigError(reason)
    return value
