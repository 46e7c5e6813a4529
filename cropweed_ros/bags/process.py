"""The node's pipeline offline over a bag, its outputs written to a new bag (``cropweed process``,
:mod:`cropweed_ros.commands.process`).

Each bag's frames go through exactly :class:`~cropweed_ros.pipeline.Pipeline`, fed the way the node
is fed in ``lockstep`` replay: odometry in stamp order up to the first pose at or after the image
stamp, then the frame without a pose (the pipeline looks it up), no latency check. The label masks
(mono8), weed targets (geometry_msgs/PoseArray, odom frame) and markers (visualization_msgs/
MarkerArray) go to a new bag under the node's topic names. The bag is written to a hidden temporary
directory next to OUT and renamed at the end, so a failed or interrupted run leaves no OUT. When a
bag has ground truth (``/ground_truth/label_mask``) the masks are scored with the object-wise metric.
Inputs may be ROS 2 bags or ROS 1 ``.bag`` files; see docs/processing.md.
"""
from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from tqdm import tqdm

from .. import codec
from ..atomic import staged_output
from ..errors import BagError, CropweedError
from ..eval.metric import ClassScores, MetricResult, ObjectMetric
from ..outputs import OUTPUT_TOPICS, output_messages
from ..pipeline import FrameResult, Pipeline, PipelineConfig, lockstep
from ..pipeline.feeder import DEFAULT_MAX_IMAGE_PIXELS, Rejected
from .rosbag_io import BagFrame, BagTopics, read_events, read_odometry_checked

__all__ = ["ProcessOptions", "BagReport", "process_bag", "find_bags", "merge_metrics",
           "TargetTally", "count_line", "is_bag", "count_images"]

#: how many skipped messages a report lists one by one (all are counted)
MAX_LISTED_ISSUES = 20


# ----------------------------------------------------------------------------------- processing
@dataclass(frozen=True)
class ProcessOptions:
    """Everything a worker needs to process one bag (picklable)."""

    model: Path
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    topics: BagTopics = field(default_factory=BagTopics)
    source: Literal["auto", "rgbn", "separate"] = "auto"
    namespace: str = "/segmenter"
    odom_frame: str = "odom"
    storage: Literal["mcap", "sqlite3"] = "mcap"
    overlay: bool = False
    evaluate: bool = True
    device: str = "cpu"
    threads: int | None = 1
    progress: bool = True
    position: int = 0
    strict: bool = False          # the first bad message fails the bag instead of being skipped
    pair_tolerance_s: float = 0.005
    max_image_pixels: int = DEFAULT_MAX_IMAGE_PIXELS


def count_line(published: int, withheld: int) -> str:
    """The one way every summary states the targets (demo, process, a subscriber's count)."""
    return (f"{published} weed targets (distinct ids) published to stamp, "
            f"{withheld} withheld near a crop (distinct ids)")


@dataclass
class TargetTally:
    """The one count of weed targets: distinct tracker ids published to stamp (``withheld`` 0 on
    ``~/targets``), and separately the distinct ids withheld near a crop in some frame. A weed seen
    in ten frames counts once; what a subscriber of ``~/targets`` counts by id is the same."""

    published: set[int] = field(default_factory=set)
    withheld: set[int] = field(default_factory=set)

    def add(self, targets: Iterable[Any]) -> None:
        """Targets with ``id`` and ``withheld`` (WeedTarget, the codec's parsed records)."""
        for t in targets:
            (self.withheld if t.withheld else self.published).add(int(t.id))

    def add_result(self, res: FrameResult) -> None:
        self.add(res.targets)
        self.add(res.withheld_targets)

    def line(self) -> str:
        return count_line(len(self.published), len(self.withheld))


@dataclass(frozen=True)
class BagReport:
    """What processing one bag gave: counts, speed, pipeline counters and the metric (with GT)."""

    bag: Path
    out: Path
    frames: int
    keyframes: int
    weeds_tracked: int
    targets_published: int  # distinct target ids published to stamp (TargetTally)
    withheld: int           # distinct target ids withheld near a crop in some frame
    seconds: float
    mean_model_ms: float
    mean_total_ms: float
    counters: dict[str, Any]
    metric: MetricResult | None = None
    skipped: dict[str, int] = field(default_factory=dict)   # input issue -> messages not used
    issues: tuple[str, ...] = ()                            # the first MAX_LISTED_ISSUES, bag/topic/stamp

    @property
    def n_skipped(self) -> int:
        return sum(self.skipped.values())

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0

    def summary(self) -> str:
        return (f"{self.bag.name}: {self.frames} frames ({self.keyframes} keyframes) in {self.seconds:.1f} s "
                f"({self.fps:.1f} frames/s; model {self.mean_model_ms:.1f} ms/frame, pipeline "
                f"{self.mean_total_ms:.1f} ms/frame); {self.weeds_tracked} weeds tracked (distinct ids), "
                f"{count_line(self.targets_published, self.withheld)} -> {self.out}"
                + (f"\n  skipped {self.n_skipped} bad input message(s): "
                   + ", ".join(f"{k} {v}" for k, v in sorted(self.skipped.items()))
                   + "".join(f"\n    {line}" for line in self.issues)
                   + (f"\n    ... ({self.n_skipped - len(self.issues)} more)" if self.n_skipped > len(self.issues)
                      else "") if self.skipped else ""))

    def to_dict(self) -> dict[str, Any]:
        return {"bag": str(self.bag), "out": str(self.out), "frames": self.frames, "keyframes": self.keyframes,
                "weeds_tracked": self.weeds_tracked, "targets_published": self.targets_published,
                "withheld": self.withheld, "seconds": round(self.seconds, 3), "frames_per_s": round(self.fps, 2),
                "mean_model_ms": round(self.mean_model_ms, 3), "mean_total_ms": round(self.mean_total_ms, 3),
                "counters": self.counters, "metric": None if self.metric is None else self.metric.to_dict(),
                "skipped": dict(self.skipped), "issues": list(self.issues)}


def count_images(bag: Path, topics: BagTopics) -> int | None:
    from rosbags.highlevel import AnyReader
    try:
        with AnyReader([bag], default_typestore=codec.TYPESTORE) as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
    except Exception:  # only for the progress bar: read_frames reports real problems
        return None
    return counts.get(topics.image) or counts.get(topics.nir) or counts.get(topics.rgb)


def process_bag(bag: str | Path, out: str | Path, opts: ProcessOptions) -> BagReport:
    """Process one bag into a new bag ``out`` (atomically); see the module docstring."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from ..model.inference import ModelRunner, configure_threads

    bag, out = Path(bag), Path(out)
    if out.exists():
        raise BagError(f"{out}: output exists already, not overwriting")
    configure_threads(opts.threads)
    runner = ModelRunner.from_artifact(opts.model, opts.device)
    pipe = Pipeline(runner, opts.pipeline)
    odometry, odo_bad = read_odometry_checked(bag, opts.topics)
    skipped: dict[str, int] = {}
    listed: list[str] = []

    def skip(rej: Rejected) -> None:
        """A message that is not used: fail the bag (strict), or count and list it and go on."""
        if opts.strict:
            raise BagError(f"{bag}: {rej.message} (--strict)")
        skipped[rej.issue.value] = skipped.get(rej.issue.value, 0) + 1
        if len(listed) < MAX_LISTED_ISSUES:
            listed.append(f"{rej.issue.value}: {rej.message}")

    for rej in odo_bad:
        skip(rej)
    metric = ObjectMetric() if opts.evaluate else None
    scored = 0
    tally = TargetTally()
    ns = "/" + opts.namespace.strip("/") if opts.namespace.strip("/") else ""
    names = {k: f"{ns}/{v}" for k, v in OUTPUT_TOPICS.items()}
    bar = tqdm(total=count_images(bag, opts.topics), unit="frame", desc=bag.name[-30:],
               disable=not opts.progress, position=opts.position, leave=opts.position == 0, dynamic_ncols=True)
    t0 = time.perf_counter()
    try:
        with staged_output(out, error=BagError) as tmp:  # OUT appears complete or not at all
            plugin = StoragePlugin.MCAP if opts.storage == "mcap" else StoragePlugin.SQLITE3
            try:
                writer = Writer(tmp, version=9, storage_plugin=plugin)
                writer.open()
            except Exception as err:  # rosbags' WriterError, OSError
                raise BagError(f"{out}: cannot create bag: {err}") from err
            conns: dict[str, Any] = {}

            def put(key: str, msg: Any, ns: int) -> None:
                if key not in conns:
                    conns[key] = writer.add_connection(names[key], msg.__msgtype__, typestore=codec.TYPESTORE)
                writer.write(conns[key], ns, codec.serialize(msg))

            def admitted() -> Iterator[BagFrame]:
                """The bag's frames; every message not used is skipped on the way."""
                for ev in read_events(bag, opts.topics, source=opts.source, with_labels=opts.evaluate,
                                      pair_tolerance_s=opts.pair_tolerance_s, max_image_pixels=opts.max_image_pixels):
                    if isinstance(ev, Rejected):
                        skip(ev)
                        bar.update(ev.topic in (opts.topics.image, opts.topics.rgb))
                        continue
                    assert isinstance(ev, BagFrame)
                    yield ev

            try:
                for ev, res in lockstep(admitted(), odometry, pipe, BagFrame.frame):
                    frame, t = ev.frame(), ev.stamp_ns  # the input's own stamp, to the nanosecond
                    tally.add_result(res)
                    for key, msg in output_messages(res, frame.image, t, frame.frame_id, opts.odom_frame,
                                                    overlay=opts.overlay):
                        put(key, msg, t)
                    if metric is not None and frame.labels is not None:
                        metric.update(res.labels, frame.labels, frame.camera.ground_resolution(opts.pipeline.mount.height))
                        scored += 1
                    bar.update()
            except CropweedError as err:
                if isinstance(err, BagError) and str(bag) in str(err):
                    raise
                raise BagError(f"{bag}: {err}") from err
            finally:
                writer.close()
    finally:
        bar.close()
    seconds = time.perf_counter() - t0
    c = pipe.counters
    return BagReport(bag=bag, out=out, frames=c.frames, keyframes=c.keyframes,
                     weeds_tracked=pipe.tracker.total_tracks, targets_published=len(tally.published),
                     withheld=len(tally.withheld), seconds=seconds, mean_model_ms=c.mean_model_ms,
                     mean_total_ms=c.mean_total_ms, counters=c.as_dict(),
                     metric=metric.result() if metric is not None and scored else None,
                     skipped=skipped, issues=tuple(listed))


def merge_metrics(results: Sequence[MetricResult]) -> MetricResult:
    """Sum the object and pixel counts of several bags' results (the metric over all of them)."""
    if not results:
        raise ValueError("merge_metrics needs at least one result")

    def add(a: ClassScores, b: ClassScores) -> ClassScores:
        return ClassScores(a.tp + b.tp, a.fp + b.fp, a.fn + b.fn)

    def addm(a: tuple[tuple[int, ...], ...], b: tuple[tuple[int, ...], ...]) -> tuple[tuple[int, ...], ...]:
        return tuple(tuple(x + y for x, y in zip(ra, rb, strict=True)) for ra, rb in zip(a, b, strict=True))

    out = results[0]
    for r in results[1:]:
        intra = out.intra_weed if r.intra_weed is None else r.intra_weed if out.intra_weed is None \
            else add(out.intra_weed, r.intra_weed)
        sizes = r.weed_by_size if not out.weed_by_size else out.weed_by_size if not r.weed_by_size else tuple(
            dataclasses.replace(a, found=a.found + b.found, total=a.total + b.total)
            for a, b in zip(out.weed_by_size, r.weed_by_size, strict=True))
        out = MetricResult(add(out.crop, r.crop), add(out.weed, r.weed), intra,
                           addm(out.pixel_confusion, r.pixel_confusion),
                           addm(out.object_confusion, r.object_confusion), out.n_images + r.n_images,
                           out.n_ignored + r.n_ignored, out.min_area_m2, sizes)
    return out


# ----------------------------------------------------------------------------------------- CLI
#: single-file bags: ROS 1, and ROS 2 storage files without their metadata.yaml
_BAG_FILE_SUFFIXES = (".bag", ".mcap", ".db3")


def is_bag(p: Path) -> bool:
    return (p / "metadata.yaml").is_file() or p.suffix in _BAG_FILE_SUFFIXES and p.is_file()


def find_bags(paths: Sequence[str | Path]) -> list[Path]:
    """Bags among ``paths``: ROS 2 bag directories (with metadata.yaml), ROS 1 ``.bag`` files and bare
    ``.mcap``/``.db3`` files; a folder of bags expands to its (non-hidden) bags, sorted by name."""
    bags: list[Path] = []
    for p in map(Path, paths):
        if is_bag(p):
            bags.append(p)
        elif p.is_dir():
            inner = sorted(d for d in p.iterdir() if not d.name.startswith(".") and is_bag(d))
            if not inner:
                raise BagError(f"{p}: neither a bag (no metadata.yaml) nor a folder of bags "
                               f"(ROS 2 bag directories, {', '.join(_BAG_FILE_SUFFIXES)} files)")
            bags.extend(inner)
        elif p.exists():
            raise BagError(f"{p}: not a bag (expected a ROS 2 bag directory with metadata.yaml, or a "
                           f"{', '.join(_BAG_FILE_SUFFIXES)} file)")
        else:
            raise BagError(f"{p}: no such bag")
    names = [b.name for b in bags]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise BagError(f"several input bags are named {dup}; their outputs would collide")
    return bags
