"""The bridge between the codec's messages and rclpy's: the one place they meet.

:mod:`cropweed_ros.codec` builds every message as the rosbags typestore's class and parses any
message with the standard field names (rosbags' and rclpy's alike). Code that must hand rclpy a
message object (a publisher without raw bytes, a test) converts the codec's message with
:func:`to_rclpy`, through its CDR bytes: the message the node and ``cropweed process`` emit.
"""
from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from visualization_msgs.msg import MarkerArray

from .. import codec

__all__ = ["to_rclpy", "RCLPY_TYPES"]

#: the rclpy class of every message type the codec builds
RCLPY_TYPES: dict[str, Any] = {codec.IMAGE: Image, codec.CAMERA_INFO: CameraInfo, codec.ODOMETRY: Odometry,
                               codec.POSE_ARRAY: PoseArray, codec.MARKER_ARRAY: MarkerArray,
                               codec.POINT_CLOUD2: PointCloud2, codec.DIAGNOSTIC_ARRAY: DiagnosticArray}


def to_rclpy(msg: Any) -> Any:
    """A codec (rosbags) message as the rclpy message of the same type."""
    return deserialize_message(codec.serialize(msg), RCLPY_TYPES[msg.__msgtype__])
