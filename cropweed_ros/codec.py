"""The one message codec: every ROS 2 message this package reads or writes, parsed and built here.

ROS-free: messages are built as the rosbags Jazzy typestore's classes and turned into CDR bytes
with :func:`serialize`; the node publishes those bytes (``Publisher.publish(bytes)``), ``cropweed
process`` writes them to bags, so both front ends emit the same bytes (the five outputs of a frame:
:mod:`cropweed_ros.outputs`; rclpy message objects, where one is needed: ``ros.convert.to_rclpy``).
Parsing is duck-typed on the standard field names, so it reads a rosbags message (from a bag) and
an rclpy message (from a subscription) by the same rules. Stamps are integer nanoseconds end to end (:func:`stamp_ns`).

Every parse failure raises :class:`CodecError`, an :class:`~cropweed_ros.errors.InputError` with
an :class:`InputIssue` naming the kind (the node's diagnostics key and ``cropweed process``'s skip
count) and a message naming topic, stamp and the offending value.
"""
from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

from .errors import InputError
from .types import CameraModel, Pose2D, WeedTarget

__all__ = [
    "TYPESTORE", "InputIssue", "CodecError", "FOUR_CHANNEL_ENCODINGS", "NS", "fmt_ns", "stamp_ns", "sec_to_ns",
    "parse_image", "parse_rgbn", "parse_pair", "parse_mono", "parse_camera_info", "parse_odometry", "header",
    "image_msg", "rgbn_msg", "mono_msg", "camera_info_msg", "odometry_msg", "pose_array_msg", "marker_array_msg",
    "targets_msg", "parse_targets", "diagnostic_array_msg", "parse_diagnostic_array", "DiagnosticReport",
    "serialize", "IMAGE", "CAMERA_INFO", "ODOMETRY", "POSE_ARRAY", "MARKER_ARRAY", "POINT_CLOUD2",
    "DIAGNOSTIC_ARRAY", "TARGET_FIELDS", "IMAGE_TOPIC", "CAMERA_INFO_TOPIC", "RGB_TOPIC", "NIR_TOPIC",
    "RGB_CAMERA_INFO_TOPIC", "ODOM_TOPIC",
]

#: the package's default topic names: node parameters, bag topics and the frame admission share them
IMAGE_TOPIC = "/camera/rgbn/image_raw"
CAMERA_INFO_TOPIC = "/camera/rgbn/camera_info"
RGB_TOPIC = "/camera/jai/rgb/image"
NIR_TOPIC = "/camera/jai/nir/image"
RGB_CAMERA_INFO_TOPIC = "/camera/jai/rgb/camera_info"
ODOM_TOPIC = "/odom"
#: the segmenter node's label mask (node ``segmenter``, output ``label_mask``), which a lockstep replay waits for
MASK_TOPIC = "/segmenter/label_mask"

#: the ROS 2 Jazzy message definitions
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
_T = TYPESTORE.types
NS = 1_000_000_000
IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE_ARRAY = "geometry_msgs/msg/PoseArray"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"

#: 4-channel encodings accepted on the single RGBN topic -> index of R, G, B, NIR in the data.
FOUR_CHANNEL_ENCODINGS: dict[str, tuple[int, int, int, int]] = {"rgba8": (0, 1, 2, 3), "bgra8": (2, 1, 0, 3),
                                                                 "8UC4": (0, 1, 2, 3)}
#: 3-channel encodings accepted on the separate colour topic -> index of R, G, B.
COLOUR_ENCODINGS: dict[str, tuple[int, int, int]] = {"rgb8": (0, 1, 2), "bgr8": (2, 1, 0)}
#: 1-channel encodings accepted on the separate NIR topic and for label masks.
MONO_ENCODINGS: tuple[str, ...] = ("mono8", "8UC1")
CHANNELS_OF: dict[str, int] = {"rgba8": 4, "bgra8": 4, "8UC4": 4, "rgb8": 3, "bgr8": 3, "mono8": 1, "8UC1": 1}
#: marker colours (RGBA 0-1): weeds to treat, weeds withheld near a crop
WEED_COLOUR = (1.0, 0.0, 0.0, 0.8)
NEAR_CROP_COLOUR = (1.0, 0.65, 0.0, 0.8)


class InputIssue(str, enum.Enum):
    """Why an input message or frame was not used (the value is the diagnostics / report key)."""

    DESERIALISE = "deserialise"          # the CDR bytes do not decode as the topic's type
    ENCODING = "encoding"                # an image encoding this topic does not accept
    EMPTY = "empty"                      # 0 x 0 or no data
    STEP = "step"                        # step shorter than a row of pixels
    SIZE = "size"                        # data length != step x height, or rgb/nir sizes differ
    TOO_LARGE = "too_large"              # more pixels than the max image size
    STAMP = "stamp"                      # a negative or malformed header stamp
    CAMERA_INFO = "camera_info"          # an unusable CameraInfo (K, size)
    NO_CAMERA_INFO = "no_camera_info"    # an image before any CameraInfo (replaced by a newer one)
    CAMERA_MISMATCH = "camera_mismatch"  # the image's size is not the CameraInfo's
    STAMP_ORDER = "stamp_order"          # a stamp before the previous frame's (less than a restart)
    STAMP_JUMP = "stamp_jump"            # a stamp far beyond both the previous image's and the odometry's
    DUPLICATE = "duplicate"              # the previous frame's stamp again
    UNPAIRED = "unpaired"                # an rgb or nir image that found no partner in time
    ODOMETRY = "odometry"                # non-finite values or a zero quaternion
    LABELS = "labels"                    # a ground-truth mask that cannot be read or does not fit

    def __str__(self) -> str:
        return self.value


class CodecError(InputError):
    """A message cannot be used; ``issue`` says why, ``topic`` and ``stamp_ns`` say which."""

    def __init__(self, issue: InputIssue, message: str, topic: str = "", stamp: int | None = None) -> None:
        super().__init__(message)
        self.issue = issue
        self.topic = topic
        self.stamp_ns = stamp

    @property
    def kind(self) -> str:
        """The issue's key (``encoding``, ``size``, ...), as the node's diagnostics count it."""
        return self.issue.value


def serialize(msg: Any) -> bytes:
    """CDR bytes of a rosbags message (what rclpy publishes and rosbag2 stores)."""
    return bytes(TYPESTORE.serialize_cdr(msg, msg.__msgtype__))


# --- time -----------------------------------------------------------------------------------------
def stamp_ns(stamp: Any, topic: str = "") -> int:
    """builtin_interfaces/Time -> integer nanoseconds (exact)."""
    sec, nsec = int(stamp.sec), int(stamp.nanosec)
    if sec < 0 or not 0 <= nsec < NS:
        raise CodecError(InputIssue.STAMP, f"{topic or 'message'}: stamp {sec} s {nsec} ns is not a valid "
                                           "time (sec >= 0, 0 <= nanosec < 1e9)", topic)
    return sec * NS + nsec


def fmt_ns(ns: int) -> str:
    """Integer nanoseconds as exact decimal seconds (``1462871945.078000000``), for messages."""
    ns = int(ns)
    sign, ns = ("-", -ns) if ns < 0 else ("", ns)
    return f"{sign}{ns // NS}.{ns % NS:09d}"


def sec_to_ns(t: float) -> int:
    """Seconds -> nanoseconds, rounded (for stamps that exist as seconds only, e.g. simulated poses)."""
    if not math.isfinite(t) or t < 0:
        raise CodecError(InputIssue.STAMP, f"stamp must be finite and >= 0, got {t}")
    return int(round(t * 1e9))


def _where(topic: str, ns: int | None) -> str:
    return f"{topic} @ {fmt_ns(ns)}" if ns is not None else topic


# --- parsing --------------------------------------------------------------------------------------
def _uint8(data: Any) -> np.ndarray:
    """A message's ``data`` (bytes, array.array, numpy, or a list of ints) as a flat uint8 array,
    a view where the container allows one."""
    try:
        return np.frombuffer(data, dtype=np.uint8)
    except (TypeError, ValueError):  # a plain list of ints
        return np.asarray(data, dtype=np.uint8)


def parse_image(msg: Any, allowed: Iterable[str], topic: str = "image", *, max_pixels: int | None = None
                ) -> np.ndarray:
    """sensor_msgs/Image of an 8-bit encoding in ``allowed`` -> (H, W, C) uint8.

    Zero-copy when the rows are not padded: a read-only view of the message's data (which it keeps
    alive); padded rows are copied out. Nothing downstream writes into a frame's image.
    """
    ns = stamp_ns(msg.header.stamp, topic)
    where = _where(topic, ns)
    allowed = tuple(allowed)
    enc = str(msg.encoding)
    if enc not in allowed:
        raise CodecError(InputIssue.ENCODING, f"{where}: encoding {enc!r} not supported here; expected one "
                                              f"of {list(allowed)}", topic, ns)
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = msg.data
    n = len(data)
    if h == 0 or w == 0 or n == 0:
        raise CodecError(InputIssue.EMPTY, f"{where}: empty image ({w}x{h}, {n} bytes)", topic, ns)
    if max_pixels is not None and h * w > max_pixels:
        raise CodecError(InputIssue.TOO_LARGE, f"{where}: image is {w}x{h} = {w * h:,} pixels, more than the "
                                               f"maximum {max_pixels:,} (max_image_pixels)", topic, ns)
    channels = CHANNELS_OF[enc]
    row = w * channels
    if step < row:
        raise CodecError(InputIssue.STEP, f"{where}: step {step} < width {w} x {channels} channels = {row} "
                                          f"(channel count does not match {enc!r}?)", topic, ns)
    if n != step * h:
        raise CodecError(InputIssue.SIZE, f"{where}: data has {n} bytes, expected step {step} x height {h} "
                                          f"= {step * h}", topic, ns)
    buf = _uint8(data)
    if step == row:
        view = buf.reshape(h, w, channels)
        view.flags.writeable = False  # one rule for rclpy (writable) and bag (read-only) buffers
        return view
    return buf.reshape(h, step)[:, :row].reshape(h, w, channels).copy()


def parse_rgbn(msg: Any, topic: str = "image", *, max_pixels: int | None = None) -> np.ndarray:
    """4-channel Image (rgba8 with NIR as alpha, bgra8, 8UC4 as R,G,B,NIR) -> (H, W, 4) RGBN."""
    arr = parse_image(msg, FOUR_CHANNEL_ENCODINGS, topic, max_pixels=max_pixels)
    order = FOUR_CHANNEL_ENCODINGS[str(msg.encoding)]
    return arr if order == (0, 1, 2, 3) else np.ascontiguousarray(arr[:, :, order])


def parse_pair(rgb: Any, nir: Any, rgb_topic: str = "rgb", nir_topic: str = "nir", *,
               max_pixels: int | None = None) -> np.ndarray:
    """Separate colour (rgb8/bgr8) + NIR (mono8) images of one size -> (H, W, 4) RGBN."""
    col = parse_image(rgb, COLOUR_ENCODINGS, rgb_topic, max_pixels=max_pixels)
    mono = parse_image(nir, MONO_ENCODINGS, nir_topic, max_pixels=max_pixels)
    if col.shape[:2] != mono.shape[:2]:
        ns = stamp_ns(rgb.header.stamp)
        raise CodecError(InputIssue.SIZE, f"{rgb_topic} is {col.shape[1]}x{col.shape[0]} but {nir_topic} is "
                                          f"{mono.shape[1]}x{mono.shape[0]} (@ {fmt_ns(ns)})", rgb_topic, ns)
    out = np.empty((*col.shape[:2], 4), np.uint8)
    out[:, :, :3] = col[:, :, COLOUR_ENCODINGS[str(rgb.encoding)]]
    out[:, :, 3] = mono[:, :, 0]
    return out


def parse_mono(msg: Any, topic: str = "label_mask", *, max_pixels: int | None = None) -> np.ndarray:
    """mono8 Image -> (H, W) uint8 (label masks)."""
    return parse_image(msg, MONO_ENCODINGS, topic, max_pixels=max_pixels)[:, :, 0]


def parse_camera_info(msg: Any, topic: str = "camera_info") -> CameraModel:
    """CameraInfo (intrinsics ``k``; ROS 1's ``K`` too) -> CameraModel; distortion is ignored."""
    ns = stamp_ns(msg.header.stamp, topic)
    raw = getattr(msg, "k", None)
    if raw is None:
        raw = getattr(msg, "K", None)
    k = np.asarray([] if raw is None else raw, dtype=np.float64).reshape(-1)
    if k.size != 9:
        raise CodecError(InputIssue.CAMERA_INFO, f"{_where(topic, ns)}: expected a 9-element K, got {k.size} "
                                                 "values", topic, ns)
    try:
        return CameraModel(int(msg.width), int(msg.height), float(k[0]), float(k[4]), float(k[2]), float(k[5]))
    except InputError as err:
        raise CodecError(InputIssue.CAMERA_INFO, f"{_where(topic, ns)}: {err}", topic, ns) from err


def parse_odometry(msg: Any, topic: str = "odom") -> Pose2D:
    """nav_msgs/Odometry -> planar Pose2D (yaw from the quaternion); NaN/inf or a zero quaternion
    raise CodecError(ODOMETRY)."""
    ns = stamp_ns(msg.header.stamp, topic)
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    tw = msg.twist.twist
    vals = tuple(float(v) for v in (p.x, p.y, p.z, q.x, q.y, q.z, q.w, tw.linear.x, tw.linear.y, tw.angular.z))
    if not all(math.isfinite(v) for v in vals):
        raise CodecError(InputIssue.ODOMETRY, f"{_where(topic, ns)}: non-finite odometry {vals}", topic, ns)
    qx, qy, qz, qw = vals[3:7]
    if qx * qx + qy * qy + qz * qz + qw * qw < 1e-12:
        raise CodecError(InputIssue.ODOMETRY, f"{_where(topic, ns)}: zero quaternion", topic, ns)
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return Pose2D(ns / NS, vals[0], vals[1], yaw, vals[7], vals[8], vals[9])


# --- building -------------------------------------------------------------------------------------
def _time(ns: int) -> Any:
    return _T["builtin_interfaces/msg/Time"](sec=int(ns) // NS, nanosec=int(ns) % NS)


def header(ns: int, frame_id: str) -> Any:
    """std_msgs/Header at integer nanoseconds ``ns``."""
    if ns < 0:
        raise CodecError(InputIssue.STAMP, f"stamp must be >= 0 ns, got {ns}")
    return _T["std_msgs/msg/Header"](stamp=_time(ns), frame_id=str(frame_id))


def image_msg(arr: np.ndarray, encoding: str, ns: int, frame_id: str) -> Any:
    """(H, W[, C]) uint8 -> sensor_msgs/Image of ``encoding`` with a tight step (no reordering)."""
    a = np.ascontiguousarray(arr)
    if a.dtype != np.uint8:
        raise CodecError(InputIssue.ENCODING, f"cannot write a {a.dtype} array as an 8-bit image")
    if a.ndim == 2:
        a = a[:, :, None]
    if CHANNELS_OF.get(encoding) != a.shape[2]:
        raise CodecError(InputIssue.ENCODING, f"cannot write a {a.shape[2]}-channel array as {encoding!r}")
    h, w, c = a.shape
    return _T[IMAGE](header=header(ns, frame_id), height=h, width=w, encoding=encoding, is_bigendian=0,
                     step=w * c, data=a.reshape(-1))


def rgbn_msg(rgbn: np.ndarray, ns: int, frame_id: str, encoding: str = "rgba8") -> Any:
    """(H, W, 4) RGBN -> a 4-channel Image (inverse of :func:`parse_rgbn`)."""
    if rgbn.ndim != 3 or rgbn.shape[2] != 4:
        raise CodecError(InputIssue.ENCODING, f"expected (H, W, 4) RGBN, got {rgbn.shape}")
    if encoding not in FOUR_CHANNEL_ENCODINGS:
        raise CodecError(InputIssue.ENCODING, f"{encoding!r} is not a 4-channel encoding")
    order = np.argsort(FOUR_CHANNEL_ENCODINGS[encoding])
    return image_msg(rgbn[:, :, order], encoding, ns, frame_id)


def mono_msg(labels: np.ndarray, ns: int, frame_id: str) -> Any:
    """(H, W) uint8 (label mask, NIR) -> mono8 Image."""
    if labels.ndim != 2:
        raise CodecError(InputIssue.ENCODING, f"a mono image must be (H, W), got {labels.shape}")
    return image_msg(labels.astype(np.uint8, copy=False), "mono8", ns, frame_id)


def camera_info_msg(cam: CameraModel, ns: int, frame_id: str) -> Any:
    """CameraModel -> sensor_msgs/CameraInfo of an undistorted pinhole camera (plumb_bob, d = 0)."""
    k = np.array([cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1], np.float64)
    p = np.array([cam.fx, 0, cam.cx, 0, 0, cam.fy, cam.cy, 0, 0, 0, 1, 0], np.float64)
    roi = _T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return _T[CAMERA_INFO](header=header(ns, frame_id), height=cam.height, width=cam.width,
                           distortion_model="plumb_bob", d=np.zeros(5), k=k, r=np.eye(3).reshape(-1), p=p,
                           binning_x=0, binning_y=0, roi=roi)


def _pose(x: float, y: float, z: float = 0.0, yaw: float = 0.0) -> Any:
    g = "geometry_msgs/msg/"
    return _T[g + "Pose"](position=_T[g + "Point"](x=float(x), y=float(y), z=float(z)),
                          orientation=_T[g + "Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))


def odometry_msg(pose: Pose2D, frame_id: str = "odom", child_frame_id: str = "base_link",
                 ns: int | None = None) -> Any:
    """Pose2D (pose in odom, twist in base_link) -> nav_msgs/Odometry (stamp ``ns`` or the pose's)."""
    g = "geometry_msgs/msg/"
    tw = _T[g + "Twist"](linear=_T[g + "Vector3"](x=pose.vx, y=pose.vy, z=0.0),
                         angular=_T[g + "Vector3"](x=0.0, y=0.0, z=pose.wz))
    return _T[ODOMETRY](header=header(sec_to_ns(pose.stamp) if ns is None else ns, frame_id),
                        child_frame_id=child_frame_id,
                        pose=_T[g + "PoseWithCovariance"](pose=_pose(pose.x, pose.y, 0.0, pose.yaw),
                                                          covariance=np.zeros(36)),
                        twist=_T[g + "TwistWithCovariance"](twist=tw, covariance=np.zeros(36)))


def pose_array_msg(targets: Sequence[WeedTarget], ns: int, frame_id: str = "odom") -> Any:
    """Weed targets (``x``, ``y`` in ``frame_id``) -> geometry_msgs/PoseArray on the ground plane."""
    return _T[POSE_ARRAY](header=header(ns, frame_id), poses=[_pose(t.x, t.y) for t in targets])


def _marker(hdr: Any, ns: str, mid: int, mtype: int, action: int, pose: Any, scale: tuple[float, ...],
            colour: tuple[float, ...], lifetime_ns: int, text: str = "") -> Any:
    sec, nsec = divmod(lifetime_ns, NS)
    return _T["visualization_msgs/msg/Marker"](
        header=hdr, ns=ns, id=mid, type=mtype, action=action, pose=pose,
        scale=_T["geometry_msgs/msg/Vector3"](x=scale[0], y=scale[1], z=scale[2]),
        color=_T["std_msgs/msg/ColorRGBA"](r=colour[0], g=colour[1], b=colour[2], a=colour[3]),
        lifetime=_T["builtin_interfaces/msg/Duration"](sec=sec, nanosec=nsec), frame_locked=False,
        points=[], colors=[], texture_resource="",
        texture=_T["sensor_msgs/msg/CompressedImage"](header=hdr, format="", data=np.zeros(0, np.uint8)),
        uv_coordinates=[], text=text, mesh_resource="",
        mesh_file=_T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
        mesh_use_embedded_materials=False)


def marker_array_msg(targets: Sequence[WeedTarget], ns: int, frame_id: str = "odom", marker_ns: str = "weeds",
                     lifetime_s: float = 1.0) -> Any:
    """Targets -> DELETEALL, then per target a sphere (a disc of its area; red, orange when near a crop)
    and a text "#id area confidence" (for RViz; the stamper reads :func:`targets_msg`, not these)."""
    m: Any = _T["visualization_msgs/msg/Marker"]
    hdr = header(ns, frame_id)
    life = int(lifetime_s * 1e9)
    markers = [_marker(hdr, marker_ns, 0, m.ARROW, m.DELETEALL, _pose(0, 0), (0.0, 0.0, 0.0),
                       (0.0, 0.0, 0.0, 0.0), 0)]
    for t in targets:
        d = max(2.0 * math.sqrt(max(t.area_m2, 0.0) / math.pi), 0.005)
        near = t.near_crop
        text = f"#{t.id} {t.area_m2 * 1e4:.1f}cm2 {t.confidence:.2f}" + (" near crop" if near else "")
        markers.append(_marker(hdr, marker_ns, 2 * t.id, m.SPHERE, m.ADD, _pose(t.x, t.y), (d, d, 0.2 * d),
                               NEAR_CROP_COLOUR if near else WEED_COLOUR, life))
        markers.append(_marker(hdr, marker_ns + "_text", 2 * t.id + 1, m.TEXT_VIEW_FACING, m.ADD,
                               _pose(t.x, t.y, d + 0.01), (0.0, 0.0, 0.02), (1.0, 1.0, 1.0, 1.0), life, text))
    return _T[MARKER_ARRAY](markers=markers)


# --- targets as data ------------------------------------------------------------------------------
#: fields of one target in ``~/targets`` (sensor_msgs/PointCloud2, one point per target, little endian)
TARGET_FIELDS: tuple[tuple[str, str], ...] = (
    ("x", "<f8"), ("y", "<f8"), ("z", "<f4"), ("id", "<u4"), ("area_m2", "<f4"), ("confidence", "<f4"),
    ("near_crop", "u1"), ("withheld", "u1"), ("hits", "<u2"))
_TARGET_DTYPE = np.dtype([(n, t) for n, t in TARGET_FIELDS])
_TARGET_OFFSETS = {n: _TARGET_DTYPE.fields[n][1] for n, _ in TARGET_FIELDS}  # type: ignore[index]
_POINTFIELD = {"<f8": 8, "<f4": 7, "<u4": 6, "u1": 2, "<u2": 4}  # sensor_msgs/PointField datatypes


def targets_msg(targets: Sequence[WeedTarget], ns: int, frame_id: str = "odom") -> Any:
    """Targets -> sensor_msgs/PointCloud2, one point per target with :data:`TARGET_FIELDS`.

    ``x``, ``y`` (float64, metres in ``frame_id``), ``z`` 0, ``id`` (the tracker's), ``area_m2``,
    ``confidence`` (mean weed probability; both float32), ``near_crop`` (0/1), ``withheld`` (1:
    reported but not to be treated; the pipeline puts these after the others), ``hits`` (frames
    seen). RViz shows it as a point cloud; any program reads it with the field names.
    """
    rec = np.zeros(len(targets), _TARGET_DTYPE)
    for i, t in enumerate(targets):
        rec[i] = (t.x, t.y, 0.0, t.id, t.area_m2, t.confidence, t.near_crop, t.withheld, min(t.hits, 65535))
    fields = [_T["sensor_msgs/msg/PointField"](name=n, offset=_TARGET_OFFSETS[n],
                                               datatype=_POINTFIELD[t], count=1) for n, t in TARGET_FIELDS]
    return _T[POINT_CLOUD2](header=header(ns, frame_id), height=1, width=len(targets), fields=fields,
                            is_bigendian=False, point_step=_TARGET_DTYPE.itemsize,
                            row_step=_TARGET_DTYPE.itemsize * len(targets),
                            data=np.frombuffer(rec.tobytes(), np.uint8), is_dense=True)


def parse_targets(msg: Any, topic: str = "targets") -> list[WeedTarget]:
    """``~/targets`` PointCloud2 -> targets stamped with the header's stamp (fields found by name;
    CodecError when one is missing). The image position ``u``, ``v`` is not carried: NaN."""
    ns = stamp_ns(msg.header.stamp, topic)
    offsets = {str(f.name): int(f.offset) for f in msg.fields}
    missing = [n for n, _ in TARGET_FIELDS if n not in offsets]
    if missing:
        raise CodecError(InputIssue.ENCODING, f"{_where(topic, ns)}: PointCloud2 without target fields "
                                              f"{missing}", topic, ns)
    step, n = int(msg.point_step), int(msg.width) * int(msg.height)
    data = _uint8(msg.data)
    if data.size < step * n:
        raise CodecError(InputIssue.SIZE, f"{_where(topic, ns)}: {data.size} bytes for {n} targets of "
                                          f"{step}", topic, ns)
    dt = np.dtype({"names": [f for f, _ in TARGET_FIELDS], "formats": [t for _, t in TARGET_FIELDS],
                   "offsets": [offsets[f] for f, _ in TARGET_FIELDS], "itemsize": step})
    rec = np.frombuffer(data[: step * n], dt)
    return [WeedTarget(int(r["id"]), float(r["x"]), float(r["y"]), float(r["area_m2"]), float(r["confidence"]),
                       bool(r["near_crop"]), ns / NS, int(r["hits"]), withheld=bool(r["withheld"])) for r in rec]


# --- diagnostics ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class DiagnosticReport:
    """ROS-free content of one ``diagnostic_msgs/DiagnosticStatus``."""

    name: str
    level: int  # 0 OK, 1 WARN, 2 ERROR, 3 STALE
    message: str
    hardware_id: str = ""
    values: tuple[tuple[str, str], ...] = ()


def diagnostic_array_msg(reports: Sequence[DiagnosticReport], ns: int) -> Any:
    d = "diagnostic_msgs/msg/"
    status = [_T[d + "DiagnosticStatus"](level=int(r.level), name=r.name, message=r.message,
                                         hardware_id=r.hardware_id,
                                         values=[_T[d + "KeyValue"](key=k, value=v) for k, v in r.values])
              for r in reports]
    return _T[DIAGNOSTIC_ARRAY](header=header(ns, ""), status=status)


def parse_diagnostic_array(msg: Any) -> list[DiagnosticReport]:
    out = []
    for st in msg.status:
        level = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
        out.append(DiagnosticReport(str(st.name), int(level), str(st.message), str(st.hardware_id),
                                    tuple((str(kv.key), str(kv.value)) for kv in st.values)))
    return out
