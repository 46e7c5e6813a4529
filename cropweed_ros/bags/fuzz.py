"""A fuzz bag: good simulated frames with malformed messages between them, for both front ends.

``write_fuzz_bag(path)`` writes ``good`` frames of a simulated drive (4-channel image + CameraInfo
per frame, odometry at 20 Hz) and, between them, one of each bad case below, each at a stamp of its
own between two good frames (so no good frame loses its place in time). :class:`FuzzBag` says what
each bad message should be rejected as: the test feeds the bag to ``cropweed process`` and, replayed
in lockstep, to the node, and compares what both did message by message.

Bad cases: an unknown encoding; a step shorter than a row; data too long and too short; a 0 x 0
image; 6000 x 4000 declared (more than the default max image pixels; the data is not sent); an
image of another size than the CameraInfo; a stamp just before the previous frame's; the previous
frame's stamp again; a CameraInfo with a zero K; odometry with NaN, with inf and with a zero
quaternion; a frame 1000 s in the future (a wild clock: rejected, the frames after it keep their
odometry and their targets); and a frame 500 s in the past (a restart: admitted, history reset).
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from .. import codec
from ..codec import InputIssue
from ..errors import BagError
from ..types import Frame, Pose2D
from .rosbag_io import BagTopics

__all__ = ["FuzzBag", "write_fuzz_bag", "BAD_CASES"]

#: the bad cases, in the order they are inserted, and the issue each must be rejected as
#: (None: admitted anyway, e.g. a restart)
BAD_CASES: tuple[tuple[str, InputIssue | None], ...] = (
    ("encoding", InputIssue.ENCODING), ("short_step", InputIssue.STEP), ("long_data", InputIssue.SIZE),
    ("short_data", InputIssue.SIZE), ("zero_size", InputIssue.EMPTY), ("huge", InputIssue.TOO_LARGE),
    ("other_size", InputIssue.CAMERA_MISMATCH), ("stamp_back", InputIssue.STAMP_ORDER),
    ("duplicate", InputIssue.DUPLICATE), ("zero_k", InputIssue.CAMERA_INFO), ("odom_nan", InputIssue.ODOMETRY),
    ("odom_inf", InputIssue.ODOMETRY), ("odom_zero_quaternion", InputIssue.ODOMETRY),
    ("future", InputIssue.STAMP_JUMP), ("restart", None),
)


@dataclass(frozen=True)
class FuzzBag:
    """What was written: the good frames' stamps (ns) and every bad message (case, topic, ns, issue)."""

    path: Path
    good_stamps: tuple[int, ...]
    bad: tuple[tuple[str, str, int, InputIssue | None], ...]

    def expected_counts(self) -> dict[str, int]:
        """Rejections by issue key that both front ends must report."""
        out: dict[str, int] = {}
        for _, _, _, issue in self.bad:
            if issue is not None:
                out[issue.value] = out.get(issue.value, 0) + 1
        return out


def write_fuzz_bag(path: str | Path, frames: list[Frame], odometry: list[Pose2D], *,
                   topics: BagTopics = BagTopics(), spacing: int = 6,
                   cases: Sequence[tuple[str, InputIssue | None]] = BAD_CASES) -> FuzzBag:
    """Write ``frames`` (in time order, one camera) and ``odometry`` with a bad case of ``cases``
    (default: all of them, in order) after every ``spacing``-th frame; needs ``len(frames) > spacing
    * len(cases)``."""
    path = Path(path)
    if len(frames) <= spacing * len(cases):
        raise BagError(f"a fuzz bag needs more than {spacing * len(cases)} frames, got {len(frames)}")
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns: dict[str, Any] = {}

    def put(topic: str, msg: Any, ns: int | None = None) -> None:
        if topic not in conns:
            conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=codec.TYPESTORE)
        stamp = codec.stamp_ns(msg.header.stamp) if ns is None else ns
        writer.write(conns[topic], stamp, codec.serialize(msg))

    stamps = [codec.sec_to_ns(f.stamp) for f in frames]
    bad: list[tuple[str, str, int, InputIssue | None]] = []
    odo = sorted(odometry, key=lambda p: p.stamp)
    at = {spacing * (k + 1): case for k, case in enumerate(cases)}
    j = 0
    try:
        for i, (f, ns) in enumerate(zip(frames, stamps, strict=True)):
            while j < len(odo) and codec.sec_to_ns(odo[j].stamp) <= ns:
                put(topics.odometry, codec.odometry_msg(odo[j], topics.odom_frame, topics.base_frame))
                j += 1
            put(topics.image, codec.rgbn_msg(f.image, ns, f.frame_id))
            put(topics.camera_info, codec.camera_info_msg(f.camera, ns, f.frame_id))
            if i in at and i + 1 < len(frames):
                name, issue = at[i]
                mid = (ns + stamps[i + 1]) // 2  # strictly between this frame and the next
                topic, stamp = _bad_case(name, f, ns, mid, put, topics)
                bad.append((name, topic, stamp, issue))
        while j < len(odo):
            put(topics.odometry, codec.odometry_msg(odo[j], topics.odom_frame, topics.base_frame))
            j += 1
    finally:
        writer.close()
    restart = [ns for name, _, ns, _ in bad if name == "restart"]
    return FuzzBag(path, tuple(sorted(stamps + restart)), tuple(bad))


def _bad_case(name: str, f: Frame, ns: int, mid: int, put: Any, topics: BagTopics) -> tuple[str, int]:
    """Write bad case ``name`` after the good frame at ``ns``; returns its topic and header stamp."""
    img = codec.rgbn_msg(f.image, mid, f.frame_id)
    if name == "encoding":
        put(topics.image, dataclasses.replace(img, encoding="yuv422"))
    elif name == "short_step":
        put(topics.image, dataclasses.replace(img, step=img.width * 2))
    elif name == "long_data":
        put(topics.image, dataclasses.replace(img, data=np.concatenate([img.data, np.zeros(7, np.uint8)])))
    elif name == "short_data":
        put(topics.image, dataclasses.replace(img, data=img.data[:-img.step]))
    elif name == "zero_size":
        put(topics.image, dataclasses.replace(img, width=0, height=0, step=0, data=np.zeros(0, np.uint8)))
    elif name == "huge":
        put(topics.image, dataclasses.replace(img, width=6000, height=4000, step=24000, data=np.zeros(16, np.uint8)))
    elif name == "other_size":
        small = np.ascontiguousarray(f.image[::2, ::2])
        put(topics.image, codec.rgbn_msg(small, mid, f.frame_id))
    elif name == "stamp_back":
        put(topics.image, codec.rgbn_msg(f.image, ns - 1000, f.frame_id), mid)  # 1 us before, recorded later
        return topics.image, ns - 1000
    elif name == "duplicate":
        put(topics.image, codec.rgbn_msg(f.image, ns, f.frame_id), mid)
        return topics.image, ns
    elif name == "zero_k":
        info = codec.camera_info_msg(f.camera, mid, f.frame_id)
        put(topics.camera_info, dataclasses.replace(info, k=np.zeros(9)))
        return topics.camera_info, mid
    elif name.startswith("odom_"):
        pose = Pose2D(mid / codec.NS, 0.0, 0.0, 0.0)
        msg = codec.odometry_msg(pose, topics.odom_frame, topics.base_frame, ns=mid)
        p = msg.pose.pose
        if name == "odom_nan":
            p = dataclasses.replace(p, position=dataclasses.replace(p.position, x=float("nan")))
        elif name == "odom_inf":
            p = dataclasses.replace(p, position=dataclasses.replace(p.position, y=float("inf")))
        else:
            p = dataclasses.replace(p, orientation=dataclasses.replace(p.orientation, z=0.0, w=0.0))
        put(topics.odometry, dataclasses.replace(msg, pose=dataclasses.replace(msg.pose, pose=p)))
        return topics.odometry, mid
    elif name == "future":
        put(topics.image, codec.rgbn_msg(f.image, mid + 1000 * codec.NS, f.frame_id), mid)
        return topics.image, mid + 1000 * codec.NS
    elif name == "restart":
        put(topics.image, codec.rgbn_msg(f.image, mid - 500 * codec.NS, f.frame_id), mid)
        return topics.image, mid - 500 * codec.NS
    else:
        raise ValueError(f"unknown bad case {name!r}")
    return topics.image, mid
