"""Simulator configuration: frozen dataclasses loadable from YAML, and the field presets.

``SimConfig`` groups the field layout (:class:`FieldConfig`), the robot and its odometry
(:class:`RobotConfig`), the camera (:class:`CameraConfig`) and the look (:class:`RenderConfig`).
Presets (``bonn2016``, ``stuttgart``, ``bonn2017``) are functions returning a ``SimConfig``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from ..config import load_yaml
from ..errors import ConfigError
from ..types import CameraModel

__all__ = [
    "FieldConfig",
    "RobotConfig",
    "CameraConfig",
    "RenderConfig",
    "SimConfig",
    "PRESETS",
    "preset",
    "load_sim_config",
]

Mode = Literal["arrangement", "realistic"]


def _check_range(name: str, lo_hi: tuple[float, float], lo: float, hi: float | None = None) -> None:
    a, b = lo_hi
    if not (lo <= a <= b) or (hi is not None and b > hi):
        raise ConfigError(f"{name}: expected {lo} <= min <= max{'' if hi is None else f' <= {hi}'}, "
                          f"got {lo_hi}")


@dataclass(frozen=True)
class FieldConfig:
    """Crop rows, crops and weeds. Distances in metres, plant areas in cm^2 (sampled log-uniform)."""

    row_spacing: float = 0.50          # inter-row distance, 0.30-0.60 m
    row_offset: float = 0.10           # lateral position of a row line relative to the lane (+ = left)
    intra_row_spacing: float = 0.20    # crop distance along the row, 0.15-0.25 m
    position_noise: float = 0.10       # Gaussian sigma as a fraction of intra_row_spacing
    missing_rate: float = 0.05         # probability that a crop position stays empty
    weed_pressure: float = 0.8         # expected weeds per crop, 0-2
    intra_row_weed_fraction: float = 0.2  # fraction of weeds placed on purpose near a row line
    intra_row_band: float = 0.03       # |lateral distance to row| below which a weed is intra-row
    crop_area_cm2: tuple[float, float] = (2.0, 40.0)
    weed_area_cm2: tuple[float, float] = (0.5, 20.0)
    #: relative frequency of weed types: broad-leaved, grass, small rosette (chamomile-like)
    weed_types: tuple[float, float, float] = (0.5, 0.25, 0.25)
    blob_area_cm2: tuple[float, float] = (0.5, 8.0)  # arrangement mode: one size per sequence

    def __post_init__(self) -> None:
        if not 0.05 <= self.row_spacing <= 2.0:
            raise ConfigError(f"field.row_spacing: {self.row_spacing} m outside [0.05, 2.0]")
        if not 0.01 <= self.intra_row_spacing <= 1.0:
            raise ConfigError(f"field.intra_row_spacing: {self.intra_row_spacing} m outside [0.01, 1.0]")
        for name in ("position_noise", "missing_rate", "intra_row_weed_fraction"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"field.{name}: {v} outside [0, 1]")
        if not 0.0 <= self.weed_pressure <= 5.0:
            raise ConfigError(f"field.weed_pressure: {self.weed_pressure} outside [0, 5]")
        if not 0.0 < self.intra_row_band < self.row_spacing / 2:
            raise ConfigError(f"field.intra_row_band: {self.intra_row_band} must be in (0, row_spacing/2)")
        _check_range("field.crop_area_cm2", self.crop_area_cm2, 0.01, 2000.0)
        _check_range("field.weed_area_cm2", self.weed_area_cm2, 0.01, 2000.0)
        _check_range("field.blob_area_cm2", self.blob_area_cm2, 0.01, 2000.0)
        if min(self.weed_types) < 0 or sum(self.weed_types) <= 0:
            raise ConfigError(f"field.weed_types: need non-negative weights with a positive sum, "
                              f"got {self.weed_types}")


@dataclass(frozen=True)
class RobotConfig:
    """Drive along the row (odom +x), slight steering, odometry with optional noise and drift."""

    speed: float = 0.30                # m/s
    speed_variation: float = 0.05      # relative amplitude of a slow speed oscillation
    steering_amplitude: float = 0.015  # m, lateral wander around the lane
    steering_wavelength: float = 6.0   # m
    odom_rate: float = 20.0            # Hz
    odom_noise: float = 0.0            # relative sigma of the measured twist
    odom_drift: float = 0.0            # scale error of the measured distance (e.g. 0.01 = 1 %)
    odom_yaw_drift: float = 0.0        # rad per sqrt(m), random walk of the measured heading
    start_time: float = 1462871945.0   # UNIX seconds of the first odometry sample

    def __post_init__(self) -> None:
        if not 0.0 < self.speed <= 10.0:
            raise ConfigError(f"robot.speed: {self.speed} m/s outside (0, 10]")
        if not 0.0 < self.odom_rate <= 1000.0:
            raise ConfigError(f"robot.odom_rate: {self.odom_rate} Hz outside (0, 1000]")
        if not 0.0 <= self.speed_variation < 0.9:
            raise ConfigError(f"robot.speed_variation: {self.speed_variation} outside [0, 0.9)")
        if self.steering_amplitude < 0 or self.steering_wavelength <= 0:
            raise ConfigError("robot.steering_amplitude must be >= 0 and steering_wavelength > 0, got "
                              f"{self.steering_amplitude}, {self.steering_wavelength}")
        if min(self.odom_noise, self.odom_drift, self.odom_yaw_drift) < 0:
            raise ConfigError("robot.odom_noise/odom_drift/odom_yaw_drift must be >= 0")


@dataclass(frozen=True)
class CameraConfig:
    """Downward pinhole camera. Defaults: the BoniRob's JAI, rendered at 512x384 (~1 mm/px)."""

    full_width: int = 1296
    full_height: int = 966
    fx: float = 2150.03686
    fy: float = 2150.03686
    cx: float = 649.2291
    cy: float = 480.680634
    width: int = 512                   # output size; the model is CameraModel.scaled to it
    height: int = 384
    mount_height: float = 0.85         # m above ground
    mount_x: float = 0.0
    mount_y: float = 0.0
    mount_yaw: float = 0.0
    fps: float = 2.0
    time_offset: float = 0.37          # s, first image after the first odometry sample

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0 or self.full_width <= 0 or self.full_height <= 0:
            raise ConfigError(f"camera: sizes must be positive, got {self.width}x{self.height}")
        if not 0.05 <= self.mount_height <= 10.0:
            raise ConfigError(f"camera.mount_height: {self.mount_height} m outside [0.05, 10]")
        if not 0.0 < self.fps <= 100.0:
            raise ConfigError(f"camera.fps: {self.fps} outside (0, 100]")

    @property
    def full_model(self) -> CameraModel:
        return CameraModel(self.full_width, self.full_height, self.fx, self.fy, self.cx, self.cy)

    @property
    def model(self) -> CameraModel:
        """The camera model of the rendered output images."""
        full = self.full_model
        if (self.width, self.height) == (self.full_width, self.full_height):
            return full
        return full.scaled(self.width, self.height)


@dataclass(frozen=True)
class RenderConfig:
    """Appearance in ``realistic`` mode (ignored in ``arrangement`` mode)."""

    soil_rgb: tuple[float, float, float] = (60.0, 49.0, 35.0)
    soil_nir: float = 55.0
    soil_contrast: float = 1.0         # scale of the texture amplitude
    clod_density: float = 2500.0       # clods (and crumbs) per m^2
    clod_size: float = 0.012           # m, typical clod radius
    stone_density: float = 15.0        # per m^2
    residue_density: float = 25.0      # straw pieces per m^2
    moisture: float = 0.3              # 0-1, amount of darker wet patches
    plant_rgb: tuple[float, float, float] = (62.0, 82.0, 40.0)
    plant_nir: float = 175.0
    plant_colour_variation: float = 0.15
    light_intensity: float = 1.0
    light_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0)
    light_variation: float = 0.04      # frame-to-frame relative change of the intensity
    vignetting: float = 0.15           # relative darkening at the image corners
    sensor_noise: float = 2.0          # sigma in grey values
    motion_blur: float = 1.0           # blur length in output pixels along the drive
    #: per-channel offset (R, G, B, NIR grey values) added after the light: sensor black level, NIR gain
    channel_offset: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    #: shadows: probability per frame of a soft-edged shadow (robot body, cover) over part of the view
    shadow_probability: float = 0.0
    shadow_strength: float = 0.5       # the shadowed part keeps 1 - this of its light
    defocus: float = 0.0               # Gaussian blur sigma in output pixels (lens focus)
    #: weight of real soil (a mosaic of the shipped real BoniRob frames, plants removed, recoloured to
    #: soil_rgb / soil_nir) against the procedural texture: 0 procedural only, 1 real only
    real_soil: float = 0.0
    #: share of plants (crops and weeds alike) drawn as real plant cut-outs of the shipped frames
    real_plants: float = 0.0
    #: which of the shipped real frames the real textures come from (empty: all six), e.g. to keep
    #: some out for a strict hold-out test on them
    real_frames: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if not 0.0 <= self.shadow_probability <= 1.0 or not 0.0 <= self.shadow_strength < 1.0 or self.defocus < 0:
            raise ConfigError(f"render: shadow_probability {self.shadow_probability} / shadow_strength "
                              f"{self.shadow_strength} / defocus {self.defocus} out of range")
        if len(self.channel_offset) != 4:
            raise ConfigError(f"render.channel_offset: 4 values (R, G, B, NIR), got {self.channel_offset}")
        if any(not 0 <= int(i) < 6 for i in self.real_frames):
            raise ConfigError(f"render.real_frames: {self.real_frames}: the shipped sample has frames 0-5")
        if not 0.0 <= self.real_soil <= 1.0 or not 0.0 <= self.real_plants <= 1.0:
            raise ConfigError(f"render: real_soil {self.real_soil} / real_plants {self.real_plants} outside [0, 1]")
        if not 0.0 <= self.moisture <= 1.0 or not 0.0 <= self.vignetting < 1.0:
            raise ConfigError(f"render: moisture {self.moisture} / vignetting {self.vignetting} out of range")
        if min(self.clod_density, self.stone_density, self.residue_density, self.sensor_noise,
               self.motion_blur, self.light_intensity) < 0:
            raise ConfigError("render: densities, noise, blur and intensity must be >= 0")


@dataclass(frozen=True)
class SimConfig:
    """Everything the simulator needs; ``load_sim_config`` reads it from YAML."""

    mode: Mode = "realistic"
    preset: str = "custom"
    field: FieldConfig = dataclasses.field(default_factory=FieldConfig)
    robot: RobotConfig = dataclasses.field(default_factory=RobotConfig)
    camera: CameraConfig = dataclasses.field(default_factory=CameraConfig)
    render: RenderConfig = dataclasses.field(default_factory=RenderConfig)

    def with_overrides(self, **kwargs: Any) -> SimConfig:
        """Copy with dotted overrides, e.g. ``with_overrides(**{'robot.speed': 0.5})``."""
        cfg: SimConfig = self
        for key, value in kwargs.items():
            head, _, tail = key.partition(".")
            if not tail:
                cfg = dataclasses.replace(cfg, **{head: value})
                continue
            sub: Any = getattr(cfg, head, None)
            if tail not in getattr(sub, "__dataclass_fields__", {}):
                raise ConfigError(f"sim config: unknown override {key!r}")
            new_sub: Any = dataclasses.replace(sub, **{tail: value})
            cfg = dataclasses.replace(cfg, **{head: new_sub})
        return cfg


def _bonn2016() -> SimConfig:
    return SimConfig(preset="bonn2016")


def _stuttgart() -> SimConfig:
    return SimConfig(
        preset="stuttgart",
        field=FieldConfig(row_spacing=0.45, row_offset=-0.05, intra_row_spacing=0.18,
                          weed_pressure=1.2, crop_area_cm2=(3.0, 25.0), weed_area_cm2=(2.0, 60.0),
                          weed_types=(0.45, 0.35, 0.2)),
        render=RenderConfig(soil_rgb=(92.0, 84.0, 74.0), soil_nir=95.0, soil_contrast=0.7,
                            clod_density=1500.0, clod_size=0.008, stone_density=60.0,
                            residue_density=5.0, moisture=0.15, plant_rgb=(70.0, 105.0, 45.0),
                            plant_nir=200.0, light_rgb=(1.0, 1.0, 1.08), vignetting=0.25,
                            sensor_noise=2.5))


def _bonn2017() -> SimConfig:
    return SimConfig(
        preset="bonn2017",
        field=FieldConfig(row_spacing=0.50, row_offset=0.08, intra_row_spacing=0.18,
                          weed_pressure=1.0, crop_area_cm2=(0.5, 3.0), weed_area_cm2=(0.5, 3.0),
                          weed_types=(0.4, 0.3, 0.3)),
        render=RenderConfig(soil_rgb=(70.0, 56.0, 42.0), soil_nir=62.0, clod_density=3000.0,
                            clod_size=0.010, moisture=0.45, plant_rgb=(60.0, 88.0, 38.0),
                            plant_nir=165.0, light_rgb=(1.03, 1.0, 0.95)))


#: preset name -> function returning its SimConfig
PRESETS = {"bonn2016": _bonn2016, "stuttgart": _stuttgart, "bonn2017": _bonn2017}


def preset(name: str, mode: Mode = "realistic") -> SimConfig:
    """The ``SimConfig`` of preset ``name`` in render ``mode``."""
    try:
        cfg = PRESETS[name]()
    except KeyError:
        raise ConfigError(f"unknown simulator preset {name!r}; known: {sorted(PRESETS)}") from None
    return dataclasses.replace(cfg, mode=mode)


def load_sim_config(path: str | Path) -> SimConfig:
    """Read a ``SimConfig`` from YAML (unknown keys are rejected)."""
    return load_yaml(SimConfig, path)
