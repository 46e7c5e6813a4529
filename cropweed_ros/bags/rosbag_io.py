"""ROS 2 bag files (MCAP or sqlite3) written and read with rosbags and the Jazzy typestore.

The per-message converters here are the one place where sensor_msgs/Image, CameraInfo and
nav_msgs/Odometry messages are built from and parsed into the project's types for bag files.
No rclpy: rosbags serialises CDR itself, and the bytes deserialise with rclpy as well.
"""
from __future__ import annotations

import bisect
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from ..errors import BagError
from ..types import CameraModel, Frame, Pose2D

__all__ = [
    "BagTopics",
    "BagSummary",
    "TYPESTORE",
    "IMAGE_ENCODINGS",
    "stamp_to_msg",
    "msg_to_stamp",
    "image_to_msg",
    "msg_to_image",
    "camera_info_to_msg",
    "msg_to_camera_model",
    "pose_to_odometry_msg",
    "odometry_msg_to_pose",
    "write_bag",
    "read_frames",
    "read_odometry",
]

#: the ROS 2 Jazzy message definitions
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
_T = TYPESTORE.types
IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
ODOMETRY = "nav_msgs/msg/Odometry"
#: encodings msg_to_image accepts, with their channel count
IMAGE_ENCODINGS: dict[str, int] = {"rgba8": 4, "bgra8": 4, "8UC4": 4, "rgb8": 3, "bgr8": 3,
                                   "mono8": 1, "8UC1": 1}


@dataclass(frozen=True)
class BagTopics:
    """Topic and frame names of camera, odometry and ground truth in a bag."""

    image: str = "/camera/rgbn/image_raw"
    camera_info: str = "/camera/rgbn/camera_info"
    rgb: str = "/camera/jai/rgb/image"
    nir: str = "/camera/jai/nir/image"
    rgb_camera_info: str = "/camera/jai/rgb/camera_info"
    odometry: str = "/odom"
    labels: str = "/ground_truth/label_mask"
    odom_frame: str = "odom"
    base_frame: str = "base_link"


@dataclass(frozen=True)
class BagSummary:
    """What ``write_bag`` wrote: message counts per topic and the time span (UNIX seconds)."""

    path: Path
    storage: str
    frames: int
    odometry: int
    counts: tuple[tuple[str, int], ...]
    start: float
    end: float


# ------------------------------------------------------------------------------------ converters
def stamp_to_msg(stamp: float) -> Any:
    """UNIX seconds -> builtin_interfaces/Time."""
    ns = int(round(stamp * 1e9))
    return _T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def msg_to_stamp(msg: Any) -> float:
    """builtin_interfaces/Time -> UNIX seconds."""
    return msg.sec + msg.nanosec * 1e-9


def _header(stamp: float, frame_id: str) -> Any:
    return _T["std_msgs/msg/Header"](stamp=stamp_to_msg(stamp), frame_id=frame_id)


def image_to_msg(image: np.ndarray, stamp: float, frame_id: str, encoding: str | None = None) -> Any:
    """(H, W, 4) R,G,B,NIR -> rgba8 (or bgra8); (H, W, 3) RGB -> rgb8 (or bgr8); (H, W) -> mono8."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise BagError(f"image at {stamp:.9f}: expected uint8, got {img.dtype}")
    channels = 1 if img.ndim == 2 else img.shape[2]
    enc = encoding or {4: "rgba8", 3: "rgb8", 1: "mono8"}.get(channels, "")
    if IMAGE_ENCODINGS.get(enc) != channels:
        raise BagError(f"image at {stamp:.9f}: cannot write {channels} channel(s) as {enc!r}")
    if enc in ("bgra8", "bgr8"):
        img = img[..., [2, 1, 0, 3][:channels]]
    data = np.ascontiguousarray(img).reshape(-1)
    h, w = img.shape[:2]
    return _T[IMAGE](header=_header(stamp, frame_id), height=h, width=w, encoding=enc, is_bigendian=0,
                     step=w * channels, data=data)


def msg_to_image(msg: Any, topic: str = "") -> np.ndarray:
    """sensor_msgs/Image -> (H, W, 4) R,G,B,NIR, (H, W, 3) RGB or (H, W) mono, uint8.

    ``8UC4`` is read as R, G, B, NIR. Raises BagError naming topic and stamp otherwise.
    """
    stamp = msg_to_stamp(msg.header.stamp)
    enc = msg.encoding
    channels = IMAGE_ENCODINGS.get(enc)
    where = f"{topic or msg.header.frame_id} @ {stamp:.9f}"
    if channels is None:
        raise BagError(f"{where}: unsupported image encoding {enc!r}; known: {sorted(IMAGE_ENCODINGS)}")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if step < w * channels or data.size < h * step:
        raise BagError(f"{where}: {enc} image {w}x{h} with step {step} but {data.size} bytes")
    img = data[: h * step].reshape(h, step)[:, : w * channels]
    img = img.reshape(h, w) if channels == 1 else img.reshape(h, w, channels)
    if enc in ("bgra8", "bgr8"):
        img = img[..., [2, 1, 0, 3][:channels]]
    return np.ascontiguousarray(img)


def camera_info_to_msg(camera: CameraModel, stamp: float, frame_id: str) -> Any:
    """CameraModel -> sensor_msgs/CameraInfo (plumb_bob, no distortion)."""
    k = np.array([camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1], np.float64)
    p = np.array([camera.fx, 0, camera.cx, 0, 0, camera.fy, camera.cy, 0, 0, 0, 1, 0], np.float64)
    roi = _T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return _T[CAMERA_INFO](header=_header(stamp, frame_id), height=camera.height, width=camera.width,
                           distortion_model="plumb_bob", d=np.zeros(5), k=k,
                           r=np.eye(3).reshape(-1), p=p, binning_x=0, binning_y=0, roi=roi)


def msg_to_camera_model(msg: Any) -> CameraModel:
    """sensor_msgs/CameraInfo -> CameraModel (from K; distortion is ignored).

    Reads ROS 2 (``k``) and ROS 1 (``K``) definitions alike.
    """
    raw = getattr(msg, "k", None)
    if raw is None:
        raw = getattr(msg, "K", None)
    k = np.asarray([] if raw is None else raw, dtype=np.float64).reshape(-1)
    if k.size != 9:
        raise BagError(f"camera_info @ {msg_to_stamp(msg.header.stamp):.9f}: expected a 9-element K, "
                       f"got {k.size} values")
    return CameraModel(int(msg.width), int(msg.height), float(k[0]), float(k[4]), float(k[2]), float(k[5]))


def pose_to_odometry_msg(pose: Pose2D, frame_id: str = "odom", child_frame_id: str = "base_link") -> Any:
    """Pose2D (pose in odom, twist in base_link) -> nav_msgs/Odometry."""
    g = "geometry_msgs/msg/"
    q = _T[g + "Quaternion"](x=0.0, y=0.0, z=math.sin(pose.yaw / 2), w=math.cos(pose.yaw / 2))
    p = _T[g + "Pose"](position=_T[g + "Point"](x=pose.x, y=pose.y, z=0.0), orientation=q)
    tw = _T[g + "Twist"](linear=_T[g + "Vector3"](x=pose.vx, y=pose.vy, z=0.0),
                         angular=_T[g + "Vector3"](x=0.0, y=0.0, z=pose.wz))
    return _T[ODOMETRY](header=_header(pose.stamp, frame_id), child_frame_id=child_frame_id,
                        pose=_T[g + "PoseWithCovariance"](pose=p, covariance=np.zeros(36)),
                        twist=_T[g + "TwistWithCovariance"](twist=tw, covariance=np.zeros(36)))


def odometry_msg_to_pose(msg: Any) -> Pose2D:
    """nav_msgs/Odometry -> Pose2D (yaw from the quaternion)."""
    o = msg.pose.pose.orientation
    yaw = math.atan2(2 * (o.w * o.z + o.x * o.y), 1 - 2 * (o.y * o.y + o.z * o.z))
    pos, lin, ang = msg.pose.pose.position, msg.twist.twist.linear, msg.twist.twist.angular
    return Pose2D(msg_to_stamp(msg.header.stamp), float(pos.x), float(pos.y), yaw,
                  float(lin.x), float(lin.y), float(ang.z))


# ------------------------------------------------------------------------------------------ write
def write_bag(path: str | Path, frames: Iterable[Frame], odometry: Iterable[Pose2D], *,
              storage: Literal["mcap", "sqlite3"] = "mcap", separate_channels: bool = False,
              topics: BagTopics = BagTopics()) -> BagSummary:
    """Write frames (4-channel topic, camera_info, GT labels when present) and odometry to a bag.

    ``separate_channels`` adds rgb8 + mono8 NIR topics. Both inputs must be in time order; they
    are interleaved by stamp. ``path`` is the bag directory and must not exist.
    """
    path = Path(path)
    if storage not in ("mcap", "sqlite3"):
        raise BagError(f"{path}: unknown bag storage {storage!r} (mcap or sqlite3)")
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    counts: dict[str, int] = {}
    conns: dict[str, Any] = {}
    span = [math.inf, -math.inf]
    try:
        writer = Writer(path, version=9, storage_plugin=plugin)
        writer.open()
    except Exception as err:  # rosbags raises its own WriterError, OSError, ...
        raise BagError(f"{path}: cannot create bag: {err}") from err

    def put(topic: str, msgtype: str, msg: Any, stamp: float) -> None:
        if topic not in conns:
            conns[topic] = writer.add_connection(topic, msgtype, typestore=TYPESTORE)
        writer.write(conns[topic], int(round(stamp * 1e9)), TYPESTORE.serialize_cdr(msg, msgtype))
        counts[topic] = counts.get(topic, 0) + 1
        span[0], span[1] = min(span[0], stamp), max(span[1], stamp)

    odom_iter = iter(odometry)
    pending: Pose2D | None = next(odom_iter, None)
    n_frames = n_odom = 0
    try:
        for frame in frames:
            while pending is not None and pending.stamp <= frame.stamp:
                put(topics.odometry, ODOMETRY, pose_to_odometry_msg(pending, topics.odom_frame,
                                                                    topics.base_frame), pending.stamp)
                n_odom += 1
                pending = next(odom_iter, None)
            t, fid = frame.stamp, frame.frame_id
            img = frame.image
            if img.shape[2] == 4:
                put(topics.image, IMAGE, image_to_msg(img, t, fid, "rgba8"), t)
                put(topics.camera_info, CAMERA_INFO, camera_info_to_msg(frame.camera, t, fid), t)
            if separate_channels or img.shape[2] == 3:
                put(topics.rgb, IMAGE, image_to_msg(np.ascontiguousarray(img[..., :3]), t, fid, "rgb8"), t)
                put(topics.rgb_camera_info, CAMERA_INFO, camera_info_to_msg(frame.camera, t, fid), t)
            if separate_channels and img.shape[2] == 4:
                put(topics.nir, IMAGE, image_to_msg(np.ascontiguousarray(img[..., 3]), t, fid, "mono8"), t)
            if frame.labels is not None:
                put(topics.labels, IMAGE, image_to_msg(frame.labels.astype(np.uint8), t, fid, "mono8"), t)
            n_frames += 1
        while pending is not None:
            put(topics.odometry, ODOMETRY, pose_to_odometry_msg(pending, topics.odom_frame,
                                                                topics.base_frame), pending.stamp)
            n_odom += 1
            pending = next(odom_iter, None)
    finally:
        writer.close()
    return BagSummary(path, storage, n_frames, n_odom, tuple(sorted(counts.items())),
                      span[0] if n_frames or n_odom else 0.0, span[1] if n_frames or n_odom else 0.0)


# ------------------------------------------------------------------------------------------- read
def _reason(err: BaseException) -> str:
    """One line naming the underlying error (rosbags' messages may span lines or be empty)."""
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def _open(path: Path) -> AnyReader:
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise BagError(f"{path}: cannot open bag: not a bag, a ROS 2 bag directory needs a metadata.yaml "
                       f"(found {len(list(path.iterdir()))} other entries)")
    if not path.exists():
        raise BagError(f"{path}: cannot open bag: no such file or directory")
    try:
        reader = AnyReader([path], default_typestore=TYPESTORE)
        reader.open()
    except Exception as err:  # rosbags' AnyReaderError, ReaderError, OSError, UnicodeDecodeError, ...
        if "end magic" in str(err):
            hint = "the MCAP file ends early (truncated, e.g. by an interrupted recording; `mcap recover` may salvage it)"
        elif path.suffix == ".bag" and "index" in str(err).lower():
            hint = "a truncated or unindexed ROS 1 bag (`rosbag reindex` may repair it)"
        else:
            hint = "corrupt, truncated, or not a ROS 1 .bag file / ROS 2 bag directory"
        raise BagError(f"{path}: cannot open bag: {_reason(err)}; {hint}") from err
    return reader


def _messages(reader: AnyReader, path: Path, wanted: Iterable[str]) -> Iterator[tuple[str, float, Any]]:
    """(topic, bag time [s], message) of the ``wanted`` topics in bag-time order.

    A read or deserialisation failure raises BagError naming the topic and time of the failing
    message or, when the storage itself is broken, of the last message read.
    """
    conns = [c for c in reader.connections if c.topic in set(wanted)]
    if not conns:
        return
    messages = reader.messages(connections=conns)
    last = "the first message"
    while True:
        try:
            conn, ns, raw = next(messages)
        except StopIteration:
            return
        except Exception as err:  # rosbags' ReaderError, struct/zstd/lz4 errors, OverflowError, OSError
            raise BagError(f"{path}: cannot read past {last} (corrupt or truncated bag): "
                           f"{_reason(err)}") from err
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as err:
            raise BagError(f"{path}: {conn.topic} @ {ns * 1e-9:.9f}: cannot deserialise "
                           f"{conn.msgtype} (corrupt message): {_reason(err)}") from err
        last = f"{conn.topic} @ {ns * 1e-9:.9f}"
        yield conn.topic, ns * 1e-9, msg


def read_odometry(path: str | Path, topics: BagTopics = BagTopics()) -> list[Pose2D]:
    """All odometry poses of a bag, in stamp order."""
    path = Path(path)
    reader = _open(path)
    try:
        poses = [odometry_msg_to_pose(m) for _, _, m in _messages(reader, path, [topics.odometry])]
    finally:
        reader.close()
    return sorted(poses, key=lambda p: p.stamp)


def _interpolate(poses: list[Pose2D], stamps: list[float], stamp: float, tolerance: float) -> Pose2D | None:
    if not poses or stamp < stamps[0] - tolerance or stamp > stamps[-1] + tolerance:
        return None
    i = bisect.bisect_left(stamps, stamp)
    if i == 0:
        return Pose2D.interpolate(poses[0], poses[0], stamp)
    if i >= len(poses):
        return Pose2D.interpolate(poses[-1], poses[-1], stamp)
    return Pose2D.interpolate(poses[i - 1], poses[i], stamp)


def read_frames(path: str | Path, topics: BagTopics = BagTopics(), *,
                source: Literal["auto", "rgbn", "separate"] = "auto", with_labels: bool = True,
                odom_tolerance: float = 0.1) -> Iterator[Frame]:
    """Frames of a bag: image + camera_info, odometry interpolated at the image stamp, GT labels.

    ``source`` picks the 4-channel topic (``rgbn``), the rgb + NIR pair (``separate``) or
    whichever exists, preferring the 4-channel one (``auto``). A frame's pose is None when its
    stamp lies more than ``odom_tolerance`` seconds outside the odometry's time span.
    """
    path = Path(path)
    poses = read_odometry(path, topics)
    pose_stamps = [p.stamp for p in poses]
    reader = _open(path)
    try:
        present = {c.topic for c in reader.connections}
        if source == "auto":
            source = "rgbn" if topics.image in present else "separate"
        if source == "rgbn":
            image_topics, info_topic = [topics.image], topics.camera_info
        else:
            image_topics, info_topic = [topics.rgb, topics.nir], topics.rgb_camera_info
        missing = [t for t in image_topics if t not in present]
        if missing:
            raise BagError(f"{path}: no image topic {missing}; the bag has {sorted(present)}")
        wanted = [*image_topics, info_topic] + ([topics.labels] if with_labels else [])
        infos: dict[int, CameraModel] = {}
        last_info: list[CameraModel | None] = [None]
        labels: dict[int, np.ndarray] = {}
        parts: dict[int, dict[str, np.ndarray]] = {}
        ready: list[tuple[int, np.ndarray, str, str]] = []

        def finish(key: int, image: np.ndarray, topic: str, frame_id: str) -> Frame:
            stamp = key * 1e-9
            camera = infos.pop(key, None) or last_info[0]
            if camera is None:
                raise BagError(f"{path}: {info_topic} @ {stamp:.9f}: no camera_info for the image on {topic}")
            if (camera.width, camera.height) != (image.shape[1], image.shape[0]):
                raise BagError(f"{path}: {info_topic} @ {stamp:.9f}: camera_info is {camera.width}x"
                               f"{camera.height} but the image {image.shape[1]}x{image.shape[0]}")
            lab = labels.pop(key, None)
            if lab is not None and lab.shape != image.shape[:2]:
                raise BagError(f"{path}: {topics.labels} @ {stamp:.9f}: label mask {lab.shape} "
                               f"!= image {image.shape[:2]}")
            return Frame(image=image, stamp=stamp, camera=camera, labels=lab,
                         pose=_interpolate(poses, pose_stamps, stamp, odom_tolerance), frame_id=frame_id)

        for topic, bag_time, msg in _messages(reader, path, wanted):
            # a frame is complete once a later message arrives (labels/info share its stamp)
            now = int(round(bag_time * 1e9))
            while ready and ready[0][0] < now:
                yield finish(*ready.pop(0))
            key = int(round(msg_to_stamp(msg.header.stamp) * 1e9))
            if topic == info_topic:
                last_info[0] = infos[key] = msg_to_camera_model(msg)
                continue
            if topic == topics.labels:
                labels[key] = msg_to_image(msg, topic)
                continue
            got = parts.setdefault(key, {})
            got[topic] = msg_to_image(msg, topic)
            if not all(t in got for t in image_topics):
                continue
            del parts[key]
            stamp = key * 1e-9
            if source == "rgbn":
                image = got[topics.image]
                if image.ndim != 3 or image.shape[2] != 4:
                    raise BagError(f"{path}: {topic} @ {stamp:.9f}: expected a 4-channel image, "
                                   f"got {msg.encoding}")
            else:
                rgb, nir = got[topics.rgb], got[topics.nir]
                if rgb.ndim != 3 or nir.ndim != 2 or rgb.shape[:2] != nir.shape:
                    raise BagError(f"{path}: {topics.rgb} + {topics.nir} @ {stamp:.9f}: need rgb8/bgr8 "
                                   f"and mono8 of one size, got {rgb.shape} and {nir.shape}")
                image = np.concatenate([rgb, nir[..., None]], 2)
            ready.append((key, image, topic, str(msg.header.frame_id)))
        for item in ready:
            yield finish(*item)
    finally:
        reader.close()
