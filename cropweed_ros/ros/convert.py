"""The one place where ROS 2 messages are parsed into and built from this package's types.

Parsing checks every field a publisher can get wrong (encoding, channel count, step, data size,
empty image, non-finite odometry) and raises :class:`ConversionError` (an
:class:`~cropweed_ros.errors.InputError`) whose ``kind`` names the failure for the node's
diagnostics and whose message names the offending value.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, PoseArray, Quaternion, Vector3
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from ..errors import InputError
from ..types import CameraModel, Pose2D

__all__ = [
    "ConversionError",
    "FOUR_CHANNEL_ENCODINGS",
    "COLOUR_ENCODINGS",
    "DiagnosticReport",
    "stamp_to_sec",
    "sec_to_stamp",
    "make_header",
    "rgbn_from_image",
    "rgbn_from_pair",
    "image_from_rgbn",
    "image_from_array",
    "array_from_image",
    "camera_model_from_info",
    "camera_info_from_model",
    "pose_from_odometry",
    "odometry_from_pose",
    "image_from_labels",
    "labels_from_image",
    "image_from_overlay",
    "pose_array_from_targets",
    "marker_array_from_targets",
    "diagnostic_array",
    "reports_from_diagnostic_array",
]

#: 4-channel encodings accepted on the single RGBN topic -> index of R, G, B, NIR in the data.
FOUR_CHANNEL_ENCODINGS: dict[str, tuple[int, int, int, int]] = {
    "rgba8": (0, 1, 2, 3),
    "bgra8": (2, 1, 0, 3),
    "8UC4": (0, 1, 2, 3),
}
#: 3-channel encodings accepted on the separate colour topic -> index of R, G, B.
COLOUR_ENCODINGS: dict[str, tuple[int, int, int]] = {"rgb8": (0, 1, 2), "bgr8": (2, 1, 0)}
#: 1-channel encodings accepted on the separate NIR topic (and for label masks).
MONO_ENCODINGS: tuple[str, ...] = ("mono8", "8UC1")
_CHANNELS = {"rgba8": 4, "bgra8": 4, "8UC4": 4, "rgb8": 3, "bgr8": 3, "mono8": 1, "8UC1": 1}

#: Marker colours (RGBA 0-1): weeds far from crops, weeds withheld because they are near a crop.
WEED_COLOUR = (1.0, 0.0, 0.0, 0.8)
NEAR_CROP_COLOUR = (1.0, 0.65, 0.0, 0.8)


class ConversionError(InputError):
    """A message cannot be converted; ``kind`` is a short diagnostics key (``encoding``, ...)."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class DiagnosticReport:
    """ROS-free content of one ``diagnostic_msgs/DiagnosticStatus``."""

    name: str
    level: int  # 0 OK, 1 WARN, 2 ERROR, 3 STALE
    message: str
    hardware_id: str = ""
    values: tuple[tuple[str, str], ...] = ()


# --- time and headers -----------------------------------------------------------------------------

def stamp_to_sec(stamp: Any) -> float:
    """builtin_interfaces/Time -> seconds (float)."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def sec_to_stamp(t: float) -> Time:
    """Seconds -> builtin_interfaces/Time (rounded to the nanosecond)."""
    if not math.isfinite(t) or t < 0:
        raise ConversionError("stamp", f"stamp must be finite and >= 0, got {t}")
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def make_header(t: float | Time, frame_id: str) -> Header:
    stamp = t if isinstance(t, Time) else sec_to_stamp(t)
    return Header(stamp=stamp, frame_id=frame_id)


# --- images ---------------------------------------------------------------------------------------

def array_from_image(msg: Image, allowed: Iterable[str], topic: str = "image") -> np.ndarray:
    """sensor_msgs/Image of an 8-bit encoding in ``allowed`` -> (H, W, C) uint8 (a copy)."""
    allowed = tuple(allowed)
    enc = msg.encoding
    if enc not in allowed:
        raise ConversionError("encoding", f"{topic}: encoding {enc!r} not supported here; expected one "
                                          f"of {list(allowed)}")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = msg.data
    n = len(data)
    if h == 0 or w == 0 or n == 0:
        raise ConversionError("empty", f"{topic}: empty image ({w}x{h}, {n} bytes)")
    channels = _CHANNELS[enc]
    row = w * channels
    if step < row:
        raise ConversionError("step", f"{topic}: step {step} < width {w} x {channels} channels = {row} "
                                      f"(channel count does not match {enc!r}?)")
    if n != step * h:
        raise ConversionError("size", f"{topic}: data has {n} bytes, expected step {step} x height {h} "
                                      f"= {step * h}")
    try:
        buf = np.frombuffer(data, dtype=np.uint8)
    except TypeError:  # a plain list of ints
        buf = np.asarray(data, dtype=np.uint8)
    return buf.reshape(h, step)[:, :row].reshape(h, w, channels).copy()


def rgbn_from_image(msg: Image, topic: str = "image") -> np.ndarray:
    """4-channel Image (rgba8 with NIR as alpha, bgra8, 8UC4 as R,G,B,NIR) -> (H, W, 4) RGBN."""
    arr = array_from_image(msg, FOUR_CHANNEL_ENCODINGS, topic)
    order = FOUR_CHANNEL_ENCODINGS[msg.encoding]
    return arr if order == (0, 1, 2, 3) else np.ascontiguousarray(arr[:, :, order])


def rgbn_from_pair(rgb: Image, nir: Image, rgb_topic: str = "rgb", nir_topic: str = "nir") -> np.ndarray:
    """Separate colour (rgb8/bgr8) + NIR (mono8) images of one size -> (H, W, 4) RGBN."""
    col = array_from_image(rgb, COLOUR_ENCODINGS, rgb_topic)
    mono = array_from_image(nir, MONO_ENCODINGS, nir_topic)
    if col.shape[:2] != mono.shape[:2]:
        raise ConversionError("size", f"{rgb_topic} is {col.shape[1]}x{col.shape[0]} but {nir_topic} is "
                                      f"{mono.shape[1]}x{mono.shape[0]}")
    out = np.empty((*col.shape[:2], 4), np.uint8)
    out[:, :, :3] = col[:, :, COLOUR_ENCODINGS[rgb.encoding]]
    out[:, :, 3] = mono[:, :, 0]
    return out


def image_from_array(arr: np.ndarray, encoding: str, header: Header) -> Image:
    """(H, W[, C]) uint8 -> sensor_msgs/Image with a tight step."""
    a = np.ascontiguousarray(arr, dtype=np.uint8)
    if a.ndim == 2:
        a = a[:, :, None]
    if encoding not in _CHANNELS or _CHANNELS[encoding] != a.shape[2]:
        raise ConversionError("encoding", f"cannot write a {a.shape[2]}-channel array as {encoding!r}")
    h, w, c = a.shape
    msg = Image(header=header, height=h, width=w, encoding=encoding, is_bigendian=0, step=w * c)
    msg.data = a.tobytes()
    return msg


def image_from_rgbn(rgbn: np.ndarray, header: Header, encoding: str = "rgba8") -> Image:
    """(H, W, 4) RGBN -> a 4-channel Image (inverse of :func:`rgbn_from_image`)."""
    if rgbn.ndim != 3 or rgbn.shape[2] != 4:
        raise ConversionError("channels", f"expected (H, W, 4) RGBN, got {rgbn.shape}")
    if encoding not in FOUR_CHANNEL_ENCODINGS:
        raise ConversionError("encoding", f"{encoding!r} is not a 4-channel encoding")
    order = np.argsort(FOUR_CHANNEL_ENCODINGS[encoding])
    return image_from_array(rgbn[:, :, order], encoding, header)


def image_from_labels(labels: np.ndarray, header: Header) -> Image:
    """(H, W) class ids -> mono8 Image."""
    if labels.ndim != 2:
        raise ConversionError("channels", f"label mask must be (H, W), got {labels.shape}")
    return image_from_array(labels.astype(np.uint8, copy=False), "mono8", header)


def labels_from_image(msg: Image, topic: str = "label_mask") -> np.ndarray:
    """mono8 Image -> (H, W) uint8 class ids."""
    return array_from_image(msg, MONO_ENCODINGS, topic)[:, :, 0]


def image_from_overlay(rgb: np.ndarray, header: Header) -> Image:
    """(H, W, 3) RGB overlay -> rgb8 Image."""
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ConversionError("channels", f"overlay must be (H, W, 3) RGB, got {rgb.shape}")
    return image_from_array(rgb, "rgb8", header)


# --- camera and odometry --------------------------------------------------------------------------

def camera_model_from_info(msg: CameraInfo, topic: str = "camera_info") -> CameraModel:
    """CameraInfo (intrinsics ``k``) -> CameraModel; a zero/NaN matrix raises ConversionError."""
    k = [float(v) for v in msg.k]
    try:
        return CameraModel(int(msg.width), int(msg.height), k[0], k[4], k[2], k[5])
    except InputError as err:
        raise ConversionError("camera_info", f"{topic}: {err}") from err


def camera_info_from_model(cam: CameraModel, header: Header) -> CameraInfo:
    """CameraModel -> CameraInfo of an undistorted pinhole camera."""
    msg = CameraInfo(header=header, width=cam.width, height=cam.height, distortion_model="plumb_bob")
    msg.d = [0.0] * 5
    msg.k = [cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [cam.fx, 0.0, cam.cx, 0.0, 0.0, cam.fy, cam.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


def _yaw_of(q: Quaternion) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _quat_of_yaw(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def pose_from_odometry(msg: Odometry, topic: str = "odom") -> Pose2D:
    """nav_msgs/Odometry -> planar Pose2D (yaw from the quaternion); NaN/inf raise ConversionError."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    tw = msg.twist.twist
    vals = (p.x, p.y, p.z, q.x, q.y, q.z, q.w, tw.linear.x, tw.linear.y, tw.angular.z)
    if not all(math.isfinite(v) for v in vals):
        raise ConversionError("odometry", f"{topic}: non-finite odometry at t="
                                          f"{stamp_to_sec(msg.header.stamp):.3f}: {vals}")
    if q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w < 1e-12:
        raise ConversionError("odometry", f"{topic}: zero quaternion at t={stamp_to_sec(msg.header.stamp):.3f}")
    return Pose2D(stamp_to_sec(msg.header.stamp), p.x, p.y, _yaw_of(q), tw.linear.x, tw.linear.y,
                  tw.angular.z)


def odometry_from_pose(pose: Pose2D, frame_id: str = "odom", child_frame_id: str = "base_link") -> Odometry:
    """Pose2D -> nav_msgs/Odometry (twist in the child frame)."""
    msg = Odometry(header=make_header(pose.stamp, frame_id), child_frame_id=child_frame_id)
    msg.pose.pose = Pose(position=Point(x=pose.x, y=pose.y, z=0.0), orientation=_quat_of_yaw(pose.yaw))
    msg.twist.twist.linear = Vector3(x=pose.vx, y=pose.vy, z=0.0)
    msg.twist.twist.angular = Vector3(x=0.0, y=0.0, z=pose.wz)
    return msg


# --- targets --------------------------------------------------------------------------------------

def pose_array_from_targets(targets: Sequence[Any], header: Header) -> PoseArray:
    """Weed targets (``x``, ``y`` in ``header.frame_id``, normally odom) -> PoseArray on the ground."""
    msg = PoseArray(header=header)
    msg.poses = [Pose(position=Point(x=float(t.x), y=float(t.y), z=0.0), orientation=Quaternion(w=1.0))
                 for t in targets]
    return msg


def _rgba(c: tuple[float, float, float, float]) -> ColorRGBA:
    return ColorRGBA(r=c[0], g=c[1], b=c[2], a=c[3])


def marker_array_from_targets(targets: Sequence[Any], header: Header, ns: str = "weeds",
                              lifetime_s: float = 1.0) -> MarkerArray:
    """Targets -> a DELETEALL marker, then per target a sphere (diameter of a disc of the target's area,
    red, orange when near a crop) and a text marker "id / area cm^2 / confidence"."""
    out = MarkerArray()
    clear = Marker(header=header, ns=ns, id=0, action=Marker.DELETEALL)
    out.markers.append(clear)
    life_ns = int(lifetime_s * 1e9)
    for t in targets:
        tid = int(t.id)
        diameter = max(2.0 * math.sqrt(max(float(t.area_m2), 0.0) / math.pi), 0.005)
        near = bool(getattr(t, "near_crop", False))
        sphere = Marker(header=header, ns=ns, id=2 * tid, type=Marker.SPHERE, action=Marker.ADD)
        sphere.pose = Pose(position=Point(x=float(t.x), y=float(t.y), z=0.0), orientation=Quaternion(w=1.0))
        sphere.scale = Vector3(x=diameter, y=diameter, z=0.2 * diameter)
        sphere.color = _rgba(NEAR_CROP_COLOUR if near else WEED_COLOUR)
        sphere.lifetime.sec, sphere.lifetime.nanosec = divmod(life_ns, 1_000_000_000)
        text = Marker(header=header, ns=ns + "_text", id=2 * tid + 1, type=Marker.TEXT_VIEW_FACING,
                      action=Marker.ADD)
        text.pose = Pose(position=Point(x=float(t.x), y=float(t.y), z=diameter + 0.01),
                         orientation=Quaternion(w=1.0))
        text.scale.z = 0.02
        text.color = _rgba((1.0, 1.0, 1.0, 1.0))
        text.text = (f"#{tid} {float(t.area_m2) * 1e4:.1f}cm2 {float(getattr(t, 'confidence', 0.0)):.2f}"
                     + (" near crop" if near else ""))
        text.lifetime = sphere.lifetime
        out.markers += [sphere, text]
    return out


# --- diagnostics ----------------------------------------------------------------------------------

def diagnostic_array(reports: Sequence[DiagnosticReport], stamp: float | Time) -> DiagnosticArray:
    msg = DiagnosticArray(header=make_header(stamp, ""))
    for r in reports:
        st = DiagnosticStatus(level=bytes([int(r.level)]), name=r.name, message=r.message,
                              hardware_id=r.hardware_id)
        st.values = [KeyValue(key=k, value=v) for k, v in r.values]
        msg.status.append(st)
    return msg


def reports_from_diagnostic_array(msg: DiagnosticArray) -> list[DiagnosticReport]:
    out = []
    for st in msg.status:
        level = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
        out.append(DiagnosticReport(st.name, int(level), st.message, st.hardware_id,
                                    tuple((kv.key, kv.value) for kv in st.values)))
    return out
