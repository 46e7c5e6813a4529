"""cropweed_ros: crop/weed segmentation for precision-farming robots (Lottes et al., 2018).

The core (model, pipeline, sim, data, train, eval, bags) is ROS-free; only ``cropweed_ros.ros``
imports rclpy.
"""
from __future__ import annotations

__all__ = ["__version__"]

__version__ = "0.1.0"
