"""Fast readers for the three input messages as CDR bytes: Image, CameraInfo, Odometry.

The node subscribes with ``raw=True`` and reads the bytes here instead of letting rclpy build the
message objects (nested Python objects; the executor probe at git tag research-variants puts an odometry
callback in a node like the segmenter at 345-374 us of executor CPU typed, 286-310 us raw).
The image's pixels stay a read-only view of the received bytes (no copy). What the readers return
has the standard field names, so :mod:`cropweed_ros.codec` parses it by its usual duck-typed
rules, with the same checks and errors as an rclpy or rosbags message.

Layout: plain CDR (XCDR1) as ROS 2 middlewares send it: a 4-byte encapsulation header (0x0001 little
endian, 0x0000 big endian), then the fields, each primitive aligned to its size counted from the
end of that header; a string is a uint32 length (with the terminating NUL) and its bytes; a
sequence a uint32 count and its elements. Bytes that do not decode raise CodecError(DESERIALISE).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any, NoReturn

import numpy as np

from .codec import CodecError, InputIssue

__all__ = ["Stamp", "Header", "ImageView", "CameraInfoView", "OdometryView", "read_image",
           "read_camera_info", "read_odometry"]


@dataclass(frozen=True)
class Stamp:
    sec: int
    nanosec: int


@dataclass(frozen=True)
class Header:
    stamp: Stamp
    frame_id: str


@dataclass(frozen=True)
class ImageView:
    """sensor_msgs/Image; ``data`` is a read-only uint8 view of the received bytes."""

    header: Header
    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: np.ndarray


@dataclass(frozen=True)
class CameraInfoView:
    """sensor_msgs/CameraInfo, the fields the codec reads (size and intrinsics K)."""

    header: Header
    height: int
    width: int
    distortion_model: str
    d: tuple[float, ...]
    k: tuple[float, ...]


@dataclass(frozen=True)
class _Vec:
    x: float
    y: float
    z: float
    w: float = 1.0


@dataclass(frozen=True)
class _Pose:
    position: _Vec
    orientation: _Vec


@dataclass(frozen=True)
class _Twist:
    linear: _Vec
    angular: _Vec


@dataclass(frozen=True)
class _WithCovariance:
    pose: Any = None
    twist: Any = None


@dataclass(frozen=True)
class OdometryView:
    """nav_msgs/Odometry without the covariances: ``pose.pose`` and ``twist.twist`` as in the message."""

    header: Header
    child_frame_id: str
    pose: _WithCovariance
    twist: _WithCovariance


class _Reader:
    """A cursor over one CDR message; every read checks the length."""

    __slots__ = ("raw", "pos", "end", "what", "topic", "end_char")

    def __init__(self, raw: bytes | bytearray | memoryview, what: str, topic: str) -> None:
        self.raw = raw
        self.what = what
        self.topic = topic
        self.end = len(raw)
        if self.end < 4 or raw[0] != 0 or raw[1] not in (0, 1):
            self.fail(f"not CDR ({self.end} bytes, encapsulation {bytes(raw[:2]).hex() or 'missing'})")
        self.end_char = "<" if raw[1] == 1 else ">"
        self.pos = 4

    def fail(self, why: str) -> NoReturn:
        raise CodecError(InputIssue.DESERIALISE, f"{self.topic or self.what}: cannot read the {self.what} "
                                                 f"message: {why}", self.topic)

    def _take(self, fmt: str, size: int, align: int) -> tuple[Any, ...]:
        pos = self.pos + (-(self.pos - 4)) % align
        if pos + size > self.end:
            self.fail(f"truncated at byte {pos} of {self.end}")
        self.pos = pos + size
        return struct.unpack_from(self.end_char + fmt, self.raw, pos)

    def u32(self) -> int:
        return int(self._take("I", 4, 4)[0])

    def u8(self) -> int:
        return int(self._take("B", 1, 1)[0])

    def f64(self, n: int) -> tuple[float, ...]:
        return self._take(f"{n}d", 8 * n, 8)

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.pos + n > self.end:
            self.fail(f"bad string length {n} at byte {self.pos}")
        s = bytes(self.raw[self.pos:self.pos + n - 1])
        self.pos += n
        try:
            return s.decode()
        except UnicodeDecodeError as err:
            self.fail(f"string is not UTF-8 ({err})")

    def header(self) -> Header:
        sec, nsec = self._take("iI", 8, 4)
        return Header(Stamp(int(sec), int(nsec)), self.string())

    def u8_sequence(self) -> np.ndarray:
        n = self.u32()
        if self.pos + n > self.end:
            self.fail(f"data of {n} bytes at byte {self.pos} runs past the end ({self.end})")
        arr = np.frombuffer(self.raw, np.uint8, n, self.pos)
        self.pos += n
        return arr


def read_image(raw: bytes | bytearray | memoryview, topic: str = "") -> ImageView:
    """CDR bytes of a sensor_msgs/Image -> ImageView (pixels not copied)."""
    r = _Reader(raw, "Image", topic)
    hdr = r.header()
    height, width = r.u32(), r.u32()
    encoding = r.string()
    big = r.u8()
    step = r.u32()
    data = r.u8_sequence()
    return ImageView(hdr, height, width, encoding, big, step, data)


def read_camera_info(raw: bytes | bytearray | memoryview, topic: str = "") -> CameraInfoView:
    """CDR bytes of a sensor_msgs/CameraInfo -> CameraInfoView (R, P, binning and ROI not read)."""
    r = _Reader(raw, "CameraInfo", topic)
    hdr = r.header()
    height, width = r.u32(), r.u32()
    model = r.string()
    nd = r.u32()
    if nd > 64:
        r.fail(f"{nd} distortion coefficients")
    d = r.f64(nd) if nd else ()
    k = r.f64(9)
    return CameraInfoView(hdr, height, width, model, d, k)


def read_odometry(raw: bytes | bytearray | memoryview, topic: str = "") -> OdometryView:
    """CDR bytes of a nav_msgs/Odometry -> OdometryView (covariances skipped, the length checked)."""
    r = _Reader(raw, "Odometry", topic)
    hdr = r.header()
    child = r.string()
    px, py, pz, qx, qy, qz, qw = r.f64(7)
    r.f64(36)
    lx, ly, lz, ax, ay, az = r.f64(6)
    r.f64(36)
    pose = _Pose(_Vec(px, py, pz), _Vec(qx, qy, qz, qw))
    twist = _Twist(_Vec(lx, ly, lz), _Vec(ax, ay, az))
    return OdometryView(hdr, child, _WithCovariance(pose=pose), _WithCovariance(twist=twist))
