"""Frame admission, shared by the node and ``cropweed process``: which camera messages become frames.

:class:`FrameFeeder` takes camera messages (rclpy or rosbags, parsed by :mod:`cropweed_ros.codec`)
in arrival order and returns what became of each: an :class:`Admitted` frame for the pipeline, or
a :class:`Rejected` naming an :class:`~cropweed_ros.codec.InputIssue`, the topic and the stamp. The
rules, in order:

1. the message must parse (encoding, step, size, not empty, at most ``max_image_pixels``);
2. separate mode: an rgb and a nir image pair when their stamps differ by at most
   ``pair_tolerance_s``; an image that can no longer pair is ``unpaired``;
3. a CameraInfo must have come (the newest frame waits for the first one; an older waiting frame
   is ``no_camera_info``) and the image must have its size (``camera_mismatch``). Of the last
   ``camera_infos`` CameraInfos the one with the image's stamp is used, else the newest of the
   image's size, else the newest: one odd image's CameraInfo (another size) does not reject the
   next normal frame;
4. stamps increase: the previous stamp again is a ``duplicate``, an earlier one ``stamp_order``,
   unless it is more than ``restart_s`` earlier: then the drive restarted (a bag loop) and the frame
   is admitted with ``restart`` set (the pipeline resets its history on time going back); a stamp
   more than ``stamp_jump_s`` beyond both the previous image's and the latest odometry's is a
   ``stamp_jump`` (a wild clock: admitted, it would make every later frame a restart and, offline,
   move the odometry past the frames that follow). The check needs odometry; a second image that
   follows the jump is admitted (the camera clock really moved), as is any frame while the odometry
   lags (its stamps keep their pace).

Odometry is parsed here too (non-finite values, zero quaternion: ``odometry``), and its latest
stamp kept for rule 4: callers feed it in arrival order, the node as it comes, ``cropweed process``
in bag order. The feeder counts
everything it rejects by issue (``counts``). Not thread-safe: callers serialise the calls.
"""
from __future__ import annotations

from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, Literal, TypeVar

import numpy as np

from .. import codec
from ..codec import (
    NS,
    CodecError,
    InputIssue,
    fmt_ns,
    parse_camera_info,
    parse_odometry,
    parse_pair,
    parse_rgbn,
    stamp_ns,
)
from ..types import CameraModel, Frame, Pose2D

__all__ = ["FeederConfig", "FrameFeeder", "Admitted", "Rejected", "Event", "StampPairer",
           "DEFAULT_MAX_IMAGE_PIXELS"]

#: 4096 x 3072: three times the BoniRob JAI camera's 1296 x 966 on each side
DEFAULT_MAX_IMAGE_PIXELS = 4096 * 3072

A = TypeVar("A")
B = TypeVar("B")


@dataclass(frozen=True)
class FeederConfig:
    """Topics (for the messages' names in reports) and the admission limits."""

    input_mode: Literal["rgbn", "separate"] = "rgbn"
    image_topic: str = codec.IMAGE_TOPIC
    camera_info_topic: str = codec.CAMERA_INFO_TOPIC
    rgb_topic: str = codec.RGB_TOPIC
    nir_topic: str = codec.NIR_TOPIC
    rgb_camera_info_topic: str = codec.RGB_CAMERA_INFO_TOPIC
    odom_topic: str = codec.ODOM_TOPIC
    pair_tolerance_s: float = 0.005
    max_image_pixels: int = DEFAULT_MAX_IMAGE_PIXELS
    restart_s: float = 1.0
    stamp_jump_s: float = 2.0
    camera_infos: int = 8

    @property
    def info_topic(self) -> str:
        return self.camera_info_topic if self.input_mode == "rgbn" else self.rgb_camera_info_topic


@dataclass(frozen=True)
class Admitted:
    """A frame for the pipeline; ``stamp_ns`` is the input header's stamp, exactly."""

    stamp_ns: int
    frame_id: str
    image: np.ndarray
    camera: CameraModel
    topic: str
    restart: bool = False

    @property
    def stamp(self) -> float:
        return self.stamp_ns / NS

    def frame(self, labels: np.ndarray | None = None) -> Frame:
        return Frame(self.image, self.stamp, self.camera, labels=labels, frame_id=self.frame_id)


@dataclass(frozen=True)
class Rejected:
    """An input message (or a waiting frame) that was not used, and why."""

    issue: InputIssue
    topic: str
    stamp_ns: int | None
    message: str

    @property
    def where(self) -> str:
        return self.topic if self.stamp_ns is None else f"{self.topic} @ {fmt_ns(self.stamp_ns)}"

    @classmethod
    def of(cls, err: CodecError, topic: str = "") -> Rejected:
        return cls(err.issue, err.topic or topic, err.stamp_ns, str(err))


Event = Admitted | Rejected


class StampPairer(Generic[A, B]):
    """Pairs items of stream A and B whose stamps differ by at most ``tolerance`` (stamps and
    tolerance in one unit: the feeder uses integer nanoseconds).

    ``add_a``/``add_b`` return ``(a, b)`` when the new item completes a pair, else None. Unpaired
    items older than a completed pair can no longer pair; they are discarded and reported through
    ``on_discard(stream, stamp)``. At most ``depth`` unpaired items per stream are kept.
    """

    def __init__(self, tolerance: float, depth: int = 10,
                 on_discard: Callable[[str, Any], None] | None = None) -> None:
        self.tolerance = tolerance
        self._a: deque[tuple[Any, A]] = deque()
        self._b: deque[tuple[Any, B]] = deque()
        self._depth = depth
        self._on_discard = on_discard or (lambda stream, stamp: None)

    def _push(self, q: deque, name: str, stamp: Any, item: object) -> None:
        q.append((stamp, item))
        while len(q) > self._depth:
            self._on_discard(name, q.popleft()[0])

    def _match(self, other: deque, stamp: Any) -> int | None:
        best, best_dt = None, self.tolerance
        for i, (s, _) in enumerate(other):
            dt = abs(s - stamp)
            if dt <= best_dt:
                best, best_dt = i, dt
        return best

    def _prune(self, q: deque, name: str, upto: Any) -> None:
        while q and q[0][0] < upto - self.tolerance:
            self._on_discard(name, q.popleft()[0])

    def add_a(self, stamp: Any, item: A) -> tuple[A, B] | None:
        i = self._match(self._b, stamp)
        if i is None:
            self._push(self._a, "a", stamp, item)
            return None
        _, b = self._b[i]
        del self._b[i]
        self._prune(self._a, "a", stamp)
        self._prune(self._b, "b", stamp)
        return item, b

    def add_b(self, stamp: Any, item: B) -> tuple[A, B] | None:
        i = self._match(self._a, stamp)
        if i is None:
            self._push(self._b, "b", stamp, item)
            return None
        _, a = self._a[i]
        del self._a[i]
        self._prune(self._a, "a", stamp)
        self._prune(self._b, "b", stamp)
        return a, item

    def drain(self) -> list[tuple[str, Any]]:
        """Every item still waiting (the stream ended): (stream, stamp), oldest first per stream."""
        out = [("a", s) for s, _ in self._a] + [("b", s) for s, _ in self._b]
        self._a.clear()
        self._b.clear()
        return out


class FrameFeeder:
    """Admission of camera messages in arrival order (module docstring)."""

    def __init__(self, cfg: FeederConfig = FeederConfig()) -> None:
        self.cfg = cfg
        self.counts: Counter[InputIssue] = Counter()
        self.restarts = 0
        self.admitted = 0
        self.frames_in = 0  # frames offered: 4-channel images, or completed rgb/nir pairs
        self.camera: CameraModel | None = None  # the newest CameraInfo's
        self._infos: deque[tuple[int, CameraModel]] = deque(maxlen=max(cfg.camera_infos, 1))  # (stamp, camera)
        self._waiting: tuple[int, str, np.ndarray, str] | None = None  # before the first CameraInfo
        self._last_ns: int | None = None  # the last admitted frame's stamp
        self._prev_ns: int | None = None  # the last image's stamp, admitted or not (rule 4)
        self._odom_ns: int | None = None  # the latest odometry's stamp (rule 4)
        self._events: list[Event] = []
        self._pairer: StampPairer[Any, Any] = StampPairer(int(round(cfg.pair_tolerance_s * NS)),
                                                          on_discard=self._unpaired)

    # --- configuration that may change while running (node parameters) ----------------------------
    def set_pair_tolerance(self, seconds: float) -> None:
        self._pairer.tolerance = int(round(seconds * NS))

    # --- inputs -------------------------------------------------------------------------------------
    def on_camera_info(self, msg: Any) -> list[Event]:
        """A CameraInfo; returns the frame that waited for it, if any (or the rejection of the info)."""
        try:
            self.camera = parse_camera_info(msg, self.cfg.info_topic)
        except CodecError as err:
            return self._reject(Rejected.of(err, self.cfg.info_topic))
        self._infos.append((stamp_ns(msg.header.stamp), self.camera))
        waiting, self._waiting = self._waiting, None
        return self._admit(*waiting) if waiting is not None else []

    def on_image(self, msg: Any) -> list[Event]:
        """A 4-channel image (input_mode rgbn)."""
        topic = self.cfg.image_topic
        self.frames_in += 1
        try:
            image = parse_rgbn(msg, topic, max_pixels=self.cfg.max_image_pixels)
            ns = stamp_ns(msg.header.stamp, topic)
        except CodecError as err:
            return self._reject(Rejected.of(err, topic))
        return self._admit(ns, str(msg.header.frame_id), image, topic)

    def on_rgb(self, msg: Any) -> list[Event]:
        return self._on_half(msg, self.cfg.rgb_topic, self._pairer.add_a)

    def on_nir(self, msg: Any) -> list[Event]:
        return self._on_half(msg, self.cfg.nir_topic, self._pairer.add_b)

    def on_odometry(self, msg: Any) -> Pose2D | Rejected:
        try:
            pose = parse_odometry(msg, self.cfg.odom_topic)
        except CodecError as err:
            self.counts[err.issue] += 1
            return Rejected.of(err, self.cfg.odom_topic)
        self._odom_ns = stamp_ns(msg.header.stamp)
        return pose

    def finish(self) -> list[Event]:
        """The input ended: what still waits can no longer be used (unpaired halves, a frame that
        never got a CameraInfo)."""
        self._events = []
        for stream, ns in self._pairer.drain():
            self._unpaired(stream, ns)
        if self._waiting is not None:
            ns, _, _, topic = self._waiting
            self._waiting = None
            self._reject(Rejected(InputIssue.NO_CAMERA_INFO, topic, ns, f"{topic} @ {fmt_ns(ns)}: no "
                                  f"CameraInfo on {self.cfg.info_topic} came for this frame"))
        out, self._events = self._events, []
        return out

    # --- internals ----------------------------------------------------------------------------------
    def _on_half(self, msg: Any, topic: str, add: Callable[[Any, Any], tuple[Any, Any] | None]) -> list[Event]:
        self._events = []
        try:
            ns = stamp_ns(msg.header.stamp, topic)
        except CodecError as err:
            return self._reject(Rejected.of(err, topic))
        pair = add(ns, msg)
        out, self._events = self._events, []  # unpaired halves discarded by this one
        if pair is None:
            return out
        rgb, nir = pair
        self.frames_in += 1
        try:
            image = parse_pair(rgb, nir, self.cfg.rgb_topic, self.cfg.nir_topic, max_pixels=self.cfg.max_image_pixels)
        except CodecError as err:
            return out + self._reject(Rejected.of(err, self.cfg.rgb_topic))
        return out + self._admit(stamp_ns(rgb.header.stamp), str(rgb.header.frame_id), image, self.cfg.rgb_topic)

    def _unpaired(self, stream: str, ns: Any) -> None:
        topic = self.cfg.rgb_topic if stream == "a" else self.cfg.nir_topic
        other = self.cfg.nir_topic if stream == "a" else self.cfg.rgb_topic
        rej = Rejected(InputIssue.UNPAIRED, topic, int(ns), f"{topic} @ {fmt_ns(int(ns))}: no image on "
                       f"{other} within {self.cfg.pair_tolerance_s} s; dropped")
        self.counts[rej.issue] += 1
        self._events.append(rej)

    def _reject(self, rej: Rejected) -> list[Event]:
        self.counts[rej.issue] += 1
        return [rej]

    def _camera_for(self, ns: int, width: int, height: int) -> CameraModel | None:
        """The CameraInfo of the image at ``ns``: the one with its stamp, else the newest of its size,
        else the newest (rule 3)."""
        for s, cam in reversed(self._infos):
            if s == ns:
                return cam
        for _, cam in reversed(self._infos):
            if (cam.width, cam.height) == (width, height):
                return cam
        return self.camera

    def _admit(self, ns: int, frame_id: str, image: np.ndarray, topic: str) -> list[Event]:
        cam = self._camera_for(ns, image.shape[1], image.shape[0])
        out: list[Event] = []
        if cam is None:
            older, self._waiting = self._waiting, (ns, frame_id, image, topic)
            if older is not None:
                out += self._reject(Rejected(InputIssue.NO_CAMERA_INFO, older[3], older[0],
                                             f"{older[3]} @ {fmt_ns(older[0])}: frame skipped: no CameraInfo "
                                             f"received on {self.cfg.info_topic} yet"))
            return out
        h, w = image.shape[:2]
        if (cam.width, cam.height) != (w, h):
            return self._reject(Rejected(InputIssue.CAMERA_MISMATCH, topic, ns,
                                         f"{topic} @ {fmt_ns(ns)}: image is {w}x{h} but CameraInfo says "
                                         f"{cam.width}x{cam.height}; frame skipped"))
        restart = False
        last, prev, self._prev_ns = self._last_ns, self._prev_ns, ns
        jump = int(round(self.cfg.stamp_jump_s * NS))
        odom = self._odom_ns
        if odom is not None and ns - odom > jump and (prev is None or ns - prev > jump):
            also = "" if prev is None else f" and {(ns - prev) / NS:.3f} s beyond the previous image's"
            return self._reject(Rejected(InputIssue.STAMP_JUMP, topic, ns,
                                         f"{topic} @ {fmt_ns(ns)}: stamp is {(ns - odom) / NS:.3f} s beyond the "
                                         f"latest odometry's{also}; frame skipped"))
        if last is not None and ns <= last:
            if ns == last:
                return self._reject(Rejected(InputIssue.DUPLICATE, topic, ns, f"{topic} @ {fmt_ns(ns)}: the "
                                             "previous frame's stamp again; frame skipped"))
            if last - ns < self.cfg.restart_s * NS:
                return self._reject(Rejected(InputIssue.STAMP_ORDER, topic, ns,
                                             f"{topic} @ {fmt_ns(ns)}: stamp is {(last - ns) / NS:.6f} s before "
                                             "the previous frame's; frame skipped"))
            restart = True
            self.restarts += 1
        self._last_ns = ns
        self.admitted += 1
        return [*out, Admitted(ns, frame_id, image, cam, topic, restart)]
