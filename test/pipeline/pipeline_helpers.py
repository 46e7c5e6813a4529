"""Helpers of the pipeline tests: a known camera and frames (imported by name; the fixtures are in
conftest.py, whose module name other test folders share)."""
from __future__ import annotations

import numpy as np

from cropweed_ros.model.artifact import ModelMetadata
from cropweed_ros.model.network import NetworkConfig
from cropweed_ros.types import CameraModel, CameraMount, Frame, Pose2D

#: 128 x 96 px at 8 mm/px from 0.85 m: footprint 1.024 m across, 0.768 m along
CAMERA = CameraModel(128, 96, 106.25, 106.25, 63.5, 47.5)
MOUNT = CameraMount(height=0.85)
ALONG = CAMERA.footprint(MOUNT.height)[1]


def tiny_meta(cfg: NetworkConfig) -> ModelMetadata:
    # 16 mm/px: the 128 x 96 camera is resized to the 64 x 48 model input
    return ModelMetadata(network=cfg, input_width=64, input_height=48, ground_resolution_m=0.016)


def random_image(seed: int, camera: CameraModel = CAMERA, channels: int = 4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.integers(0, 256, (camera.height, camera.width, channels), dtype=np.uint8)


def make_frame(seed: int, stamp: float, pose: Pose2D | None, camera: CameraModel = CAMERA,
               channels: int = 4) -> Frame:
    return Frame(random_image(seed, camera, channels), stamp, camera, pose)
