"""``cropweed replay BAG``: publish a bag's messages through rclpy, paced by the bag or in lockstep.

Messages are published as the bag's own serialized CDR (``Publisher.publish(bytes)``), so nothing
is converted on the way. ROS 1 bags are first converted to a temporary ROS 2 bag with rosbags
(Jazzy message definitions).

``--lockstep`` publishes every message in bag order, but before each camera image it waits until
the segmenter has published the ``~/label_mask`` of the previous image (matched by stamp), with a
timeout; publishers and the mask subscription are RELIABLE + KEEP_ALL. Two facts behind this:
with KEEP_LAST a fast replay overwrites messages the subscriber has not taken yet (drops), and a
BEST_EFFORT publisher never delivers to a RELIABLE subscriber.

``/clock`` (rosgraph_msgs/Clock) carries the bag time of each message before it is published
(``--no-clock`` turns it off), so a node run with ``use_sim_time:=true`` ages frames against the
bag's clock: a replay at any ``--rate`` is not "stale" against the wall clock and still gives
targets.
"""
from __future__ import annotations

import importlib
import json
import os
import struct
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image
from std_msgs.msg import String
from tqdm import tqdm

from .. import codec
from ..errors import BagError

__all__ = ["ReplayStats", "BagReplayer", "message_class", "header_stamp_ns", "ros2_bag", "spin_for", "replay_bag",
           "DEFAULT_TRIGGER_TOPICS"]

#: the image topic that paces lockstep: the first of these present in the bag
DEFAULT_TRIGGER_TOPICS = (codec.IMAGE_TOPIC, codec.RGB_TOPIC)
IMAGE_TYPE = "sensor_msgs/msg/Image"


@dataclass(frozen=True)
class ReplayStats:
    """What a replay did: messages published, lockstep images sent / answered / timed out."""

    published: int
    images: int
    masks: int
    timeouts: int
    seconds: float
    skipped_topics: tuple[str, ...] = ()
    rejected: int = 0            # images the node answered with a rejection on ~/frame_status
    without_targets: int = 0     # masks the node published with no targets (stale, no pose)

    def summary(self) -> str:
        s = f"published {self.published} messages in {self.seconds:.2f} s"
        if self.images:
            s += (f"; {self.images} images, {self.masks} masks, {self.rejected} rejected by the node, "
                  f"{self.timeouts} timeouts")
            if self.without_targets:
                s += f"; {self.without_targets} masks without targets (stale or no pose)"
        if self.skipped_topics:
            s += f"; skipped (no message class): {', '.join(self.skipped_topics)}"
        return s


def message_class(msgtype: str) -> type:
    """'pkg/msg/Type' -> the rclpy message class (rosidl_runtime_py when present, else importlib)."""
    try:
        from rosidl_runtime_py.utilities import get_message  # type: ignore[import-not-found]
    except ImportError:
        get_message = None
    if get_message is not None:
        try:
            return get_message(msgtype)
        except (AttributeError, ModuleNotFoundError, ValueError) as err:
            raise BagError(f"no message class for {msgtype}: {err}") from err
    parts = msgtype.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        raise BagError(f"{msgtype!r} is not a 'pkg/msg/Type' message type")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
    except (ImportError, AttributeError) as err:
        raise BagError(f"no message class for {msgtype}: {err}") from err


def header_stamp_ns(raw: bytes) -> int:
    """Stamp (ns) of a CDR message that starts with a std_msgs/Header (Image, CameraInfo, ...)."""
    if len(raw) < 12:
        raise BagError(f"CDR message of {len(raw)} bytes is too short for a header")
    endian = "<" if raw[1] & 1 else ">"  # encapsulation id: CDR_LE = 0x0001, CDR_BE = 0x0000
    sec, nsec = struct.unpack_from(endian + "iI", raw, 4)
    return sec * 1_000_000_000 + nsec


@contextmanager
def ros2_bag(path: Path) -> Iterator[Path]:
    """``path`` itself for a ROS 2 bag; a ROS 1 ``.bag`` converted to a temporary MCAP bag."""
    if path.suffix != ".bag":
        yield path
        return
    from rosbags.convert import ConverterError, convert
    from rosbags.typesys import Stores, get_typestore

    with tempfile.TemporaryDirectory(prefix="cropweed_replay_") as tmp:
        dst = Path(tmp) / path.stem
        try:
            convert([path], dst, "mcap", 9, None, "file", get_typestore(Stores.ROS1_NOETIC),
                    get_typestore(Stores.ROS2_JAZZY), [], [], [], [])
        except ConverterError as err:
            raise BagError(f"{path}: cannot convert the ROS 1 bag: {err}") from err
        yield dst


class BagReplayer:
    """Publishes one ROS 2 bag through ``node`` (spun by the replayer in a background thread).

    ``lockstep``: wait for ``mask_topic`` after each image of the trigger topic (see module doc).
    ``keep_masks``: store every received mask message in ``masks`` (stamp ns -> Image).
    ``expect_subscribers``: topic -> the number of subscribers to be matched before the first message
    (e.g. ``{"/odom": 2}`` for a segmenter and a stamper): discovery is per pair of processes, and a
    subscriber that the graph does not show yet would miss the start of the bag.
    ``settle``: seconds the matched subscriber counts must stay what the graph shows before the
    first message (a participant discovered a little later is waited for too).
    """

    def __init__(self, node: Node, bag: str | Path, *, rate: float = 1.0, lockstep: bool = False,
                 mask_topic: str = codec.MASK_TOPIC, trigger_topic: str | None = None,
                 topics: Sequence[str] | None = None, timeout: float = 10.0, wait_subscribers: float = 30.0,
                 keep_masks: bool = False, clock: bool = True, progress: bool = False,
                 expect_subscribers: Mapping[str, int] | None = None, settle: float = 0.0) -> None:
        if not rate > 0:
            raise BagError(f"rate must be > 0, got {rate}")
        self.node = node
        self.bag = Path(bag)
        self.rate = rate
        self.lockstep = lockstep
        self.mask_topic = mask_topic
        self.trigger_topic = trigger_topic
        self.topics = set(topics) if topics else None
        self.timeout = timeout
        self.wait_subscribers = wait_subscribers
        self.keep_masks = keep_masks
        self.progress = progress
        self.expect_subscribers = dict(expect_subscribers or {})
        self.settle = max(0.0, float(settle))
        # /clock: KEEP_LAST 1 like rosbag2's player; subscribers only need the newest time
        self._clock_pub = node.create_publisher(Clock, "/clock", QoSProfile(depth=1)) if clock else None
        self.masks: dict[int, Image] = {}
        self._mask_stamps: set[int] = set()
        self._cond = threading.Condition()
        if lockstep:
            self._qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        else:
            self._qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self._mask_sub = node.create_subscription(Image, mask_topic, self._on_mask, self._qos) \
            if lockstep or keep_masks else None
        # the node's verdict on each image: a rejected one has no mask to wait for
        self.status_topic = mask_topic.rsplit("/", 1)[0] + "/frame_status"
        self._rejected: dict[int, str] = {}   # stamp ns -> reason
        self._rejected_unknown = 0           # rejections of images whose stamp the node could not read
        self._no_targets: dict[str, int] = {}  # reason -> masks without targets
        self._verdicts = 0                    # ~/frame_status messages read (one per image)
        self._warned = False
        self._status_sub = node.create_subscription(String, self.status_topic, self._on_status, self._qos) \
            if lockstep else None

    def _on_mask(self, msg: Image) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self._cond:
            self._mask_stamps.add(stamp)
            if self.keep_masks:
                self.masks[stamp] = msg
            self._cond.notify_all()

    def _on_status(self, msg: String) -> None:
        try:
            doc = json.loads(msg.data)
            stamp, accepted, reason = doc.get("stamp_ns"), bool(doc["accepted"]), str(doc.get("reason", ""))
        except (ValueError, KeyError, TypeError, AttributeError):
            return  # not a verdict this replay knows how to read
        with self._cond:
            self._verdicts += 1
            self._cond.notify_all()
        if accepted and reason in ("stale", "no_pose") and not doc.get("targets"):
            self._no_targets[reason] = self._no_targets.get(reason, 0) + 1
            if not self._warned:
                self._warned = True
                hint = ("run the node with -p use_sim_time:=true (this replay publishes the bag time on /clock) "
                        "or policy:=lockstep" if reason == "stale" else "is /odom in the bag and replayed?")
                self.node.get_logger().warning(f"the node publishes masks without targets: {doc.get('message')}; "
                                               f"{hint}")
            return
        if accepted:
            return
        with self._cond:
            if isinstance(stamp, int):
                self._rejected[stamp] = reason
            else:
                self._rejected_unknown += 1
            self._cond.notify_all()

    def _wait(self, cond: Any, timeout: float) -> bool:
        with self._cond:
            return self._cond.wait_for(cond, timeout)

    def _wait_graph(self, pubs: dict[str, Any], trigger: str | None) -> None:
        """Wait until the trigger topic (lockstep) has a subscriber and the node's mask publisher is
        matched, then until every publisher is matched with the subscribers the graph shows."""
        end = time.monotonic() + self.wait_subscribers
        log = self.node.get_logger()

        def poll(cond: Any, what: str) -> bool:
            while not cond():
                if time.monotonic() > end:
                    log.warning(f"gave up waiting for {what} after {self.wait_subscribers} s")
                    return False
                with self._cond:
                    self._cond.wait(0.02)
            return True

        hint = (f"is the segmenter running with policy:=lockstep, on this ROS_DOMAIN_ID "
                f"({os.environ.get('ROS_DOMAIN_ID', '0, the default')})?")
        if trigger is not None and trigger in pubs:  # paced replays too: no image before anyone listens
            if not poll(lambda: pubs[trigger].get_subscription_count() > 0, f"a subscriber on {trigger}") \
                    and self.lockstep:
                raise BagError(f"lockstep: nobody subscribes to {trigger} after {self.wait_subscribers} s; {hint}")
        if self.lockstep and trigger is not None:
            assert self._mask_sub is not None
            if not poll(lambda: self._mask_sub.get_publisher_count() > 0, f"a publisher on {self.mask_topic}"):
                raise BagError(f"lockstep: nobody publishes {self.mask_topic} after {self.wait_subscribers} s; "
                               f"{hint}")
        for topic, n in self.expect_subscribers.items():
            if topic in pubs:
                poll(lambda p=pubs[topic], n=n: p.get_subscription_count() >= n, f"{n} subscribers on {topic}")

        def caught_up(topic: str, pub: Any) -> bool:
            """The publisher is matched with every subscriber the graph shows on its topic."""
            return bool(pub.get_subscription_count() >= self.node.count_subscribers(topic))

        def matched() -> tuple[int, ...] | None:
            if not all(caught_up(t, p) for t, p in pubs.items()):
                return None
            return tuple(p.get_subscription_count() for p in pubs.values())

        for topic, pub in pubs.items():
            poll(lambda t=topic, p=pub: caught_up(t, p), f"the subscribers of {topic}")
        if self.settle > 0:  # the counts must hold still, all matched, for `settle` seconds
            stable_since, last = time.monotonic(), matched()
            while time.monotonic() - stable_since < self.settle and time.monotonic() < end:
                with self._cond:
                    self._cond.wait(0.05)
                now = matched()
                if now != last or now is None:
                    stable_since, last = time.monotonic(), now

    def run(self) -> ReplayStats:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        executor = SingleThreadedExecutor(context=self.node.context)
        executor.add_node(self.node)
        spinner = threading.Thread(target=executor.spin, name="replay_spin", daemon=True)
        spinner.start()
        published = images = masks = timeouts = 0
        skipped: list[str] = []
        t0 = time.monotonic()
        try:
            with ros2_bag(self.bag) as path:
                try:
                    reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
                    reader.open()
                except Exception as err:  # rosbags' AnyReaderError, OSError, ...
                    raise BagError(f"{self.bag}: cannot open bag: {err}") from err
                try:
                    conns = [c for c in reader.connections if self.topics is None or c.topic in self.topics]
                    pubs: dict[str, Any] = {}
                    for c in conns:
                        if c.topic in pubs:
                            continue
                        try:
                            pubs[c.topic] = self.node.create_publisher(message_class(c.msgtype), c.topic,
                                                                       self._qos)
                        except BagError as err:
                            skipped.append(c.topic)
                            self.node.get_logger().warning(f"{c.topic}: {err}; not replayed")
                    present = {c.topic for c in conns if c.msgtype == IMAGE_TYPE}
                    trigger = self.trigger_topic or next((t for t in DEFAULT_TRIGGER_TOPICS if t in present),
                                                         None)
                    if self.lockstep and trigger not in pubs:
                        raise BagError(f"{self.bag}: lockstep needs an image topic ({trigger or 'one of '}"
                                       f"{'' if trigger else list(DEFAULT_TRIGGER_TOPICS)}) in the bag")
                    self._wait_graph(pubs, trigger)
                    pending: int | None = None
                    unknown_mark = 0
                    start: tuple[int, float] | None = None  # (bag ns, wall time) of the first message
                    n_msgs = sum(c.msgcount for c in conns if c.topic in pubs)
                    bar = tqdm(total=n_msgs, unit="msg", desc="replay", disable=not self.progress,
                               dynamic_ncols=True)
                    for conn, bag_ns, raw in reader.messages(connections=[c for c in conns if c.topic in pubs]):
                        if self.lockstep and conn.topic == trigger:
                            if pending is not None:
                                ok = self._await_mask(pending, unknown_mark)
                                masks, timeouts = masks + (ok is True), timeouts + (ok is False)
                            pending = header_stamp_ns(raw)
                            with self._cond:
                                unknown_mark = self._rejected_unknown
                            images += 1
                        elif not self.lockstep:
                            if start is None:
                                start = (bag_ns, time.monotonic())
                            due = start[1] + (bag_ns - start[0]) * 1e-9 / self.rate
                            delay = due - time.monotonic()
                            if delay > 0:
                                time.sleep(delay)  # pacing by the bag's clock
                        if self._clock_pub is not None:
                            self._clock_pub.publish(Clock(clock=Time(sec=bag_ns // 1_000_000_000,
                                                                     nanosec=bag_ns % 1_000_000_000)))
                        pubs[conn.topic].publish(bytes(raw))
                        published += 1
                        bar.update(1)
                    if pending is not None:
                        ok = self._await_mask(pending, unknown_mark)
                        masks, timeouts = masks + (ok is True), timeouts + (ok is False)
                    if self.lockstep and self._verdicts:  # the node's verdict follows its mask: wait for the last
                        self._wait(lambda: self._verdicts >= images, min(self.timeout, 2.0))
                    bar.close()
                    for pub in pubs.values():
                        pub.wait_for_all_acked(rclpy.duration.Duration(seconds=min(self.timeout, 5.0)))
                finally:
                    reader.close()
        finally:
            executor.shutdown()
            spinner.join(5.0)
        with self._cond:
            rejected = images - masks - timeouts if self.lockstep else 0
            without = sum(self._no_targets.values())
        return ReplayStats(published, images, masks, timeouts, time.monotonic() - t0, tuple(skipped),
                           rejected=rejected, without_targets=without)

    def _await_mask(self, stamp_ns: int, unknown_mark: int = 0) -> bool | None:
        """True when the mask came, None when the node rejected the image (~/frame_status: no mask
        will come, so the replay goes on at once), False after ``timeout``."""
        def answered() -> bool:
            return (stamp_ns in self._mask_stamps or stamp_ns in self._rejected
                    or self._rejected_unknown > unknown_mark)
        ok = self._wait(answered, self.timeout)
        with self._cond:
            if ok and stamp_ns not in self._mask_stamps:
                return None
        if not ok and self._mask_sub is not None and self._mask_sub.get_publisher_count() == 0:
            raise BagError(f"lockstep: the publisher of {self.mask_topic} went away (did the segmenter stop?); "
                           f"no mask for the image at {stamp_ns * 1e-9:.9f} s")
        if not ok:
            self.node.get_logger().warning(f"no {self.mask_topic} for the image at {stamp_ns * 1e-9:.9f} s "
                                           f"within {self.timeout} s; going on")
        return ok


def replay_bag(bag: str | Path, **options: Any) -> ReplayStats | None:
    """Replay ``bag`` from a node of its own in a fresh rclpy context (``options``: those of
    :class:`BagReplayer`), with the shipped Fast DDS profile unless one is set; None when the
    replay was interrupted (Ctrl-C)."""
    from .launcher import use_shipped_dds_profile

    use_shipped_dds_profile()  # camera-sized messages need the larger shared-memory segment
    rclpy.init()
    try:
        node = rclpy.create_node("cropweed_replay")
        stats = BagReplayer(node, bag, **options).run()
        node.destroy_node()
        return stats
    except ExternalShutdownException:
        return None
    finally:
        rclpy.try_shutdown()


def spin_for(node: Node, context: Any, seconds: float) -> None:
    """Spin ``node`` alone for ``seconds`` (e.g. to receive one more /diagnostics period)."""
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()


