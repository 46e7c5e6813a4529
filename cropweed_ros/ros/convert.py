"""rclpy-typed access to the one codec (:mod:`cropweed_ros.codec`), for code that holds rclpy messages.

The node itself parses rclpy messages with the codec directly and publishes the codec's CDR bytes;
this module keeps the rclpy-typed helpers (tests, tools, the stamper) on the same rules: parsing is
the codec's (it is duck-typed), building goes through the codec's bytes and back into the rclpy
class, so an rclpy message built here is byte for byte what the node and ``cropweed process`` emit.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from .. import codec
from ..codec import (
    COLOUR_ENCODINGS,
    FOUR_CHANNEL_ENCODINGS,
    MONO_ENCODINGS,
    NEAR_CROP_COLOUR,
    WEED_COLOUR,
    DiagnosticReport,
)
from ..codec import CodecError as ConversionError
from ..types import CameraModel, Pose2D

__all__ = [
    "ConversionError", "FOUR_CHANNEL_ENCODINGS", "COLOUR_ENCODINGS", "MONO_ENCODINGS", "WEED_COLOUR",
    "NEAR_CROP_COLOUR", "DiagnosticReport", "stamp_to_sec", "stamp_to_ns", "sec_to_stamp", "make_header",
    "rgbn_from_image", "rgbn_from_pair", "image_from_rgbn", "image_from_array", "array_from_image",
    "camera_model_from_info", "camera_info_from_model", "pose_from_odometry", "odometry_from_pose",
    "image_from_labels", "labels_from_image", "image_from_overlay", "pose_array_from_targets",
    "marker_array_from_targets", "targets_data_from_targets", "diagnostic_array", "reports_from_diagnostic_array",
]

#: the codec's parsers, unchanged (they read rclpy messages as they read bag messages)
array_from_image = codec.parse_image
rgbn_from_image = codec.parse_rgbn
rgbn_from_pair = codec.parse_pair
labels_from_image = codec.parse_mono
camera_model_from_info = codec.parse_camera_info
pose_from_odometry = codec.parse_odometry
reports_from_diagnostic_array = codec.parse_diagnostic_array


def _rclpy(msg: Any, cls: Any) -> Any:
    """A codec (rosbags) message as the rclpy class ``cls``, through its CDR bytes."""
    return deserialize_message(codec.serialize(msg), cls)


# --- time and headers -----------------------------------------------------------------------------
def stamp_to_sec(stamp: Any) -> float:
    """builtin_interfaces/Time -> seconds (float)."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def stamp_to_ns(stamp: Any) -> int:
    """builtin_interfaces/Time -> integer nanoseconds (exact)."""
    return codec.stamp_ns(stamp)


def sec_to_stamp(t: float) -> Time:
    """Seconds -> builtin_interfaces/Time (rounded to the nanosecond)."""
    if not math.isfinite(t) or t < 0:
        raise ConversionError(codec.InputIssue.STAMP, f"stamp must be finite and >= 0, got {t}")
    ns = int(round(t * 1e9))
    return Time(sec=ns // codec.NS, nanosec=ns % codec.NS)


def make_header(t: float | Time, frame_id: str) -> Header:
    stamp = t if isinstance(t, Time) else sec_to_stamp(t)
    return Header(stamp=stamp, frame_id=frame_id)


def _ns(header: Header) -> int:
    return codec.stamp_ns(header.stamp)


# --- building (through the codec) -----------------------------------------------------------------
def image_from_array(arr: np.ndarray, encoding: str, header: Header) -> Image:
    """(H, W[, C]) uint8 -> sensor_msgs/Image with a tight step."""
    return _rclpy(codec.image_msg(arr, encoding, _ns(header), header.frame_id), Image)


def image_from_rgbn(rgbn: np.ndarray, header: Header, encoding: str = "rgba8") -> Image:
    """(H, W, 4) RGBN -> a 4-channel Image (inverse of :func:`rgbn_from_image`)."""
    return _rclpy(codec.rgbn_msg(rgbn, _ns(header), header.frame_id, encoding), Image)


def image_from_labels(labels: np.ndarray, header: Header) -> Image:
    """(H, W) class ids -> mono8 Image."""
    return _rclpy(codec.mono_msg(labels, _ns(header), header.frame_id), Image)


def image_from_overlay(rgb: np.ndarray, header: Header) -> Image:
    """(H, W, 3) RGB overlay -> rgb8 Image."""
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ConversionError(codec.InputIssue.ENCODING, f"overlay must be (H, W, 3) RGB, got {rgb.shape}")
    return image_from_array(rgb, "rgb8", header)


def camera_info_from_model(cam: CameraModel, header: Header) -> CameraInfo:
    """CameraModel -> CameraInfo of an undistorted pinhole camera."""
    return _rclpy(codec.camera_info_msg(cam, _ns(header), header.frame_id), CameraInfo)


def odometry_from_pose(pose: Pose2D, frame_id: str = "odom", child_frame_id: str = "base_link") -> Odometry:
    """Pose2D -> nav_msgs/Odometry (twist in the child frame)."""
    return _rclpy(codec.odometry_msg(pose, frame_id, child_frame_id), Odometry)


def pose_array_from_targets(targets: Sequence[Any], header: Header) -> PoseArray:
    """Weed targets (``x``, ``y`` in ``header.frame_id``, normally odom) -> PoseArray on the ground."""
    return _rclpy(codec.pose_array_msg(targets, _ns(header), header.frame_id), PoseArray)


def marker_array_from_targets(targets: Sequence[Any], header: Header, ns: str = "weeds",
                              lifetime_s: float = 1.0) -> MarkerArray:
    """Targets -> the node's RViz markers (:func:`cropweed_ros.codec.marker_array_msg`)."""
    return _rclpy(codec.marker_array_msg(targets, _ns(header), header.frame_id, ns, lifetime_s), MarkerArray)


def targets_data_from_targets(targets: Sequence[Any], header: Header, *, withheld: Sequence[Any] = ()) -> PointCloud2:
    """Targets (and withheld near-crop ones) -> ``~/targets`` (:func:`cropweed_ros.codec.targets_msg`)."""
    held = [dataclasses.replace(t, withheld=True) for t in withheld]
    return _rclpy(codec.targets_msg([*targets, *held], _ns(header), header.frame_id), PointCloud2)


def diagnostic_array(reports: Sequence[DiagnosticReport], stamp: float | Time) -> DiagnosticArray:
    ns = codec.stamp_ns(stamp) if isinstance(stamp, Time) else codec.sec_to_ns(stamp)
    return _rclpy(codec.diagnostic_array_msg(reports, ns), DiagnosticArray)
