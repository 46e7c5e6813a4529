"""ROS 2 bag files (MCAP or sqlite3) written and read with rosbags and the Jazzy typestore.

Every message is built and parsed by :mod:`cropweed_ros.codec`, as in the node. No rclpy: rosbags
serialises CDR itself, and the bytes deserialise with rclpy as well.
"""
from __future__ import annotations

import bisect
import dataclasses
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from .. import codec
from ..codec import CodecError
from ..errors import BagError
from ..types import Frame, Pose2D

__all__ = ["BagTopics", "bag_topic_names", "BagSummary", "TYPESTORE", "write_bag", "read_frames", "read_odometry",
           "read_odometry_checked", "read_events", "BagFrame"]

#: the ROS 2 Jazzy message definitions (the codec's)
TYPESTORE = codec.TYPESTORE


@dataclass(frozen=True)
class BagTopics:
    """Topic and frame names of camera, odometry and ground truth in a bag."""

    image: str = codec.IMAGE_TOPIC
    camera_info: str = codec.CAMERA_INFO_TOPIC
    rgb: str = codec.RGB_TOPIC
    nir: str = codec.NIR_TOPIC
    rgb_camera_info: str = codec.RGB_CAMERA_INFO_TOPIC
    odometry: str = codec.ODOM_TOPIC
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

    def put(topic: str, msg: Any, stamp: float) -> None:
        if topic not in conns:
            conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=TYPESTORE)
        writer.write(conns[topic], int(round(stamp * 1e9)), codec.serialize(msg))
        counts[topic] = counts.get(topic, 0) + 1
        span[0], span[1] = min(span[0], stamp), max(span[1], stamp)

    odom_iter = iter(odometry)
    pending: Pose2D | None = next(odom_iter, None)
    n_frames = n_odom = 0
    try:
        for frame in frames:
            while pending is not None and pending.stamp <= frame.stamp:
                put(topics.odometry, codec.odometry_msg(pending, topics.odom_frame, topics.base_frame), pending.stamp)
                n_odom += 1
                pending = next(odom_iter, None)
            t, fid = frame.stamp, frame.frame_id
            ns, img = codec.sec_to_ns(t), frame.image
            if img.shape[2] == 4:
                put(topics.image, codec.rgbn_msg(img, ns, fid), t)
                put(topics.camera_info, codec.camera_info_msg(frame.camera, ns, fid), t)
            if separate_channels or img.shape[2] == 3:
                put(topics.rgb, codec.image_msg(img[..., :3], "rgb8", ns, fid), t)
                put(topics.rgb_camera_info, codec.camera_info_msg(frame.camera, ns, fid), t)
            if separate_channels and img.shape[2] == 4:
                put(topics.nir, codec.mono_msg(np.ascontiguousarray(img[..., 3]), ns, fid), t)
            if frame.labels is not None:
                put(topics.labels, codec.mono_msg(frame.labels.astype(np.uint8), ns, fid), t)
            n_frames += 1
        while pending is not None:
            put(topics.odometry, codec.odometry_msg(pending, topics.odom_frame, topics.base_frame), pending.stamp)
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


def bag_topic_names(path: str | Path) -> set[str]:
    """The topics a bag holds (a BagError when it cannot be opened)."""
    reader = _open(Path(path))
    try:
        return {c.topic for c in reader.connections}
    finally:
        reader.close()


def _messages(reader: AnyReader, path: Path, wanted: Iterable[str], *, skip_bad: bool = False
              ) -> Iterator[tuple[str, float, Any]]:
    """(topic, bag time [s], message) of the ``wanted`` topics in bag-time order.

    A message that does not deserialise raises BagError naming its topic and time or, with
    ``skip_bad``, is yielded as a :class:`~cropweed_ros.pipeline.feeder.Rejected` (issue
    ``deserialise``) in its place. When the storage itself is broken, BagError names the last
    message read (nothing after it can be read).
    """
    from ..pipeline.feeder import Rejected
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
        last = f"{conn.topic} @ {ns * 1e-9:.9f}"
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as err:
            text = f"{conn.topic} @ {ns * 1e-9:.9f}: cannot deserialise {conn.msgtype} (corrupt message): " \
                   f"{_reason(err)}"
            if not skip_bad:
                raise BagError(f"{path}: {text}") from err
            msg = Rejected(codec.InputIssue.DESERIALISE, conn.topic, int(ns), text)
        yield conn.topic, ns * 1e-9, msg


def read_odometry_checked(path: str | Path, topics: BagTopics = BagTopics()) -> tuple[list[Pose2D], list[Any]]:
    """The usable odometry poses of a bag in stamp order, and a Rejected for every other message
    (corrupt, non-finite, zero quaternion), in bag order."""
    from ..pipeline.feeder import Rejected
    path = Path(path)
    reader = _open(path)
    poses: list[Pose2D] = []
    bad: list[Rejected] = []
    try:
        for _, _, m in _messages(reader, path, [topics.odometry], skip_bad=True):
            if isinstance(m, Rejected):
                bad.append(m)
                continue
            try:
                poses.append(codec.parse_odometry(m, topics.odometry))
            except CodecError as err:
                bad.append(Rejected.of(err, topics.odometry))
    finally:
        reader.close()
    return sorted(poses, key=lambda p: p.stamp), bad


def read_odometry(path: str | Path, topics: BagTopics = BagTopics()) -> list[Pose2D]:
    """All odometry poses of a bag, in stamp order; BagError on the first unusable message
    (:func:`read_odometry_checked` skips and reports them instead)."""
    poses, bad = read_odometry_checked(path, topics)
    if bad:
        raise BagError(f"{path}: {bad[0].message}")
    return poses


def _interpolate(poses: list[Pose2D], stamps: list[float], stamp: float, tolerance: float) -> Pose2D | None:
    if not poses or stamp < stamps[0] - tolerance or stamp > stamps[-1] + tolerance:
        return None
    i = bisect.bisect_left(stamps, stamp)
    if i == 0:
        return Pose2D.interpolate(poses[0], poses[0], stamp)
    if i >= len(poses):
        return Pose2D.interpolate(poses[-1], poses[-1], stamp)
    return Pose2D.interpolate(poses[i - 1], poses[i], stamp)


@dataclass(frozen=True)
class BagFrame:
    """A frame the feeder admitted from a bag, with its ground-truth mask when the bag has one."""

    admitted: Any  # cropweed_ros.pipeline.feeder.Admitted
    labels: np.ndarray | None

    @property
    def stamp_ns(self) -> int:
        return int(self.admitted.stamp_ns)

    def frame(self) -> Frame:
        return self.admitted.frame(self.labels)


def read_events(path: str | Path, topics: BagTopics = BagTopics(), *,
                source: Literal["auto", "rgbn", "separate"] = "auto", with_labels: bool = True,
                pair_tolerance_s: float = 0.005, max_image_pixels: int | None = None) -> Iterator[Any]:
    """A bag's camera messages through the node's frame admission, in bag order: a
    :class:`BagFrame` per admitted frame, a :class:`~cropweed_ros.pipeline.feeder.Rejected` per
    message (or waiting frame) that was not used, with its issue, topic and stamp.

    ``source`` picks the 4-channel topic (``rgbn``), the rgb + NIR pair (``separate``) or whichever
    exists, preferring the 4-channel one (``auto``). The rules are
    :class:`~cropweed_ros.pipeline.feeder.FrameFeeder`'s, with the node's defaults.
    """
    from ..pipeline.feeder import DEFAULT_MAX_IMAGE_PIXELS, FeederConfig, FrameFeeder, Rejected
    path = Path(path)
    reader = _open(path)
    try:
        present = {c.topic for c in reader.connections}
        if source == "auto":
            source = "rgbn" if topics.image in present else "separate"
        image_topics = [topics.image] if source == "rgbn" else [topics.rgb, topics.nir]
        missing = [t for t in image_topics if t not in present]
        if missing:
            raise BagError(f"{path}: no image topic {missing}; the bag has {sorted(present)}")
        feeder = FrameFeeder(FeederConfig(
            input_mode=source, image_topic=topics.image, camera_info_topic=topics.camera_info, rgb_topic=topics.rgb,
            nir_topic=topics.nir, rgb_camera_info_topic=topics.rgb_camera_info, odom_topic=topics.odometry,
            pair_tolerance_s=pair_tolerance_s,
            max_image_pixels=DEFAULT_MAX_IMAGE_PIXELS if max_image_pixels is None else max_image_pixels))
        info_topic = feeder.cfg.info_topic
        # the odometry goes through the feeder in bag order as in the node (its stamps check the
        # images' stamps); a bad one is reported by read_odometry_checked, not here
        wanted = [*image_topics, info_topic, topics.odometry] + ([topics.labels] if with_labels else [])
        labels: dict[int, np.ndarray] = {}
        ready: list[Any] = []  # admitted, waiting for a later message (their labels share the stamp)

        def release(upto_ns: int | None) -> Iterator[Any]:
            while ready and (upto_ns is None or ready[0].stamp_ns < upto_ns):
                adm = ready.pop(0)
                lab = labels.pop(adm.stamp_ns, None)
                for k in [k for k in labels if k < adm.stamp_ns]:
                    del labels[k]  # masks of frames that were not admitted
                if lab is not None and lab.shape != adm.image.shape[:2]:
                    yield Rejected(codec.InputIssue.LABELS, topics.labels, adm.stamp_ns,
                                   f"{topics.labels} @ {adm.stamp:.9f}: label mask {lab.shape} != image "
                                   f"{adm.image.shape[:2]}; frame kept without ground truth")
                    lab = None
                yield BagFrame(adm, lab)

        for topic, bag_time, msg in _messages(reader, path, wanted, skip_bad=True):
            if topic == topics.odometry:
                if not isinstance(msg, Rejected):
                    feeder.on_odometry(msg)
                continue
            yield from release(int(round(bag_time * 1e9)))
            if isinstance(msg, Rejected):
                yield msg
                continue
            if topic == topics.labels and with_labels:
                try:
                    labels[codec.stamp_ns(msg.header.stamp, topic)] = codec.parse_mono(msg, topic)
                except CodecError as err:
                    yield Rejected(codec.InputIssue.LABELS, topic, err.stamp_ns, str(err))
                continue
            if topic == info_topic:
                events = feeder.on_camera_info(msg)
            elif source == "rgbn":
                events = feeder.on_image(msg)
            elif topic == topics.rgb:
                events = feeder.on_rgb(msg)
            else:
                events = feeder.on_nir(msg)
            for ev in events:
                if isinstance(ev, Rejected):
                    yield ev
                else:
                    ready.append(ev)
        for ev in feeder.finish():
            yield ev
        yield from release(None)
    finally:
        reader.close()


def read_frames(path: str | Path, topics: BagTopics = BagTopics(), *,
                source: Literal["auto", "rgbn", "separate"] = "auto", with_labels: bool = True,
                odom_tolerance: float = 0.1) -> Iterator[Frame]:
    """Frames of a bag: image + camera_info, odometry interpolated at the image stamp, GT labels.

    The frames :func:`read_events` admits, strictly: the first message it rejects raises BagError
    (``cropweed process`` skips and counts them instead). A frame's pose is None when its stamp
    lies more than ``odom_tolerance`` seconds outside the odometry's time span.
    """
    from ..pipeline.feeder import Rejected
    path = Path(path)
    poses = read_odometry(path, topics)
    pose_stamps = [p.stamp for p in poses]
    for ev in read_events(path, topics, source=source, with_labels=with_labels):
        if isinstance(ev, Rejected):
            raise BagError(f"{path}: {ev.message}")
        frame = ev.frame()
        yield dataclasses.replace(frame, pose=_interpolate(poses, pose_stamps, frame.stamp, odom_tolerance))
