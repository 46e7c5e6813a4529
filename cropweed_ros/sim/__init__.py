"""Field simulator: crop rows, plants, a robot with odometry, a downward camera, two render modes.

``Simulator(config, seed).frames()`` yields ``cropweed_ros.types.Frame`` objects with ground truth
(``Frame.labels``; instance mask, visible plants and intra-row weed ids in
``Frame.extras["sim"]``, a :class:`SimFrameInfo`). ``write_dataset`` writes the Sugar Beets 2016
layout; ``cropweed_ros.bags.rosbag_io.write_bag`` writes ROS 2 bags.
"""
from __future__ import annotations

from .config import (
    PRESETS,
    CameraConfig,
    FieldConfig,
    RenderConfig,
    RobotConfig,
    SimConfig,
    load_sim_config,
    preset,
)
from .field import Field, Plant
from .simulator import SIM_EXTRAS_KEY, SimFrameInfo, Simulator, footprint_polygon, footprints_overlap

__all__ = [
    "PRESETS",
    "CameraConfig",
    "FieldConfig",
    "RenderConfig",
    "RobotConfig",
    "SimConfig",
    "load_sim_config",
    "preset",
    "Field",
    "Plant",
    "SIM_EXTRAS_KEY",
    "SimFrameInfo",
    "Simulator",
    "footprint_polygon",
    "footprints_overlap",
]
