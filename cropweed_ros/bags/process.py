"""``cropweed process``: run the node's pipeline offline over bags and write its outputs to new bags.

Each bag's frames go through exactly :class:`~cropweed_ros.pipeline.Pipeline`, fed the way the node
is fed in ``lockstep`` replay: odometry in stamp order up to the first pose at or after the image
stamp, then the frame without a pose (the pipeline looks it up), no latency check. The label masks
(mono8), weed targets (geometry_msgs/PoseArray, odom frame) and markers (visualization_msgs/
MarkerArray) go to a new bag under the node's topic names. The bag is written to a hidden temporary
directory next to OUT and renamed at the end, so a failed or interrupted run leaves no OUT. When a
bag has ground truth (``/ground_truth/label_mask``) the masks are scored with the object-wise metric.

Several bags (or a folder of bags) run in parallel worker processes (``--jobs``); OUT is then a
folder with one output bag per input. Under ``torchrun`` each rank takes ``bags[RANK::WORLD_SIZE]``
(and ``--device cuda`` means ``cuda:LOCAL_RANK``). Inputs may be ROS 2 bags or ROS 1 ``.bag`` files;
see docs/processing.md.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from tqdm import tqdm

from .. import codec, strictjson
from ..atomic import clean_stale, staged_output, staging_dir
from ..config import from_dict, load_yaml
from ..errors import BagError, ConfigError, CropweedError
from ..eval.metric import ClassScores, MetricResult, ObjectMetric, format_table
from ..outputs import OUTPUT_TOPICS, output_messages
from ..pipeline import FrameResult, Pipeline, PipelineConfig, lockstep
from ..pipeline.feeder import DEFAULT_MAX_IMAGE_PIXELS, Rejected
from ..types import CameraMount
from .rosbag_io import BagFrame, BagTopics, read_events, read_odometry_checked

__all__ = ["add_arguments", "run", "ProcessOptions", "BagReport", "process_bag", "find_bags", "merge_metrics",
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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bags", nargs="+", type=Path, help="bag directories, or folders of bags")
    parser.add_argument("--out", type=Path, required=True,
                        help="output bag (one input) or folder of output bags (several); must not exist")
    parser.add_argument("--model", type=Path, help="model artifact (default: the shipped model)")
    parser.add_argument("--config", type=Path, help="PipelineConfig YAML (mount, thresholds, ...)")
    parser.add_argument("--camera-height", type=float, help="camera height above ground [m] (default 0.85)")
    parser.add_argument("--camera-x", type=float, help="camera forward of base_link [m]")
    parser.add_argument("--camera-y", type=float, help="camera left of base_link [m]")
    parser.add_argument("--camera-yaw", type=float, help="yaw of the image 'up' from forward [rad]")
    parser.add_argument("--source", choices=("auto", "rgbn", "separate"), default="auto",
                        help="4-channel topic, rgb + nir topics, or whichever the bag has")
    parser.add_argument("--namespace", default="/segmenter", help="output topic namespace (the node's name)")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="storage of the output bags")
    parser.add_argument("--overlay", action="store_true", help="also write <namespace>/overlay (rgb8)")
    parser.add_argument("--no-eval", action="store_true", help="skip the ground-truth evaluation")
    parser.add_argument("--json", type=Path, help="write the per-bag reports (and metrics) as JSON")
    parser.add_argument("--report", type=Path,
                        help="also write one self-contained HTML page, DIR/report.html (under torchrun DIR/rankN)")
    parser.add_argument("--jobs", type=int, default=1, help="parallel worker processes (several bags)")
    parser.add_argument("--device", default="cpu",
                        help="torch device (cpu, cuda, cuda:N); under torchrun cuda means cuda:LOCAL_RANK")
    parser.add_argument("--threads", type=int, default=1, help="torch threads per worker")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--strict", action="store_true",
                        help="fail a bag at its first bad message (default: skip it, count it by kind, list it)")
    parser.add_argument("--max-image-pixels", type=int, default=DEFAULT_MAX_IMAGE_PIXELS,
                        help="images with more pixels are skipped (too_large), as the node does")


def _pipeline_config(args: argparse.Namespace) -> PipelineConfig:
    cfg = load_yaml(PipelineConfig, args.config) if args.config else PipelineConfig()
    over = {k: v for k, v in (("height", args.camera_height), ("x", args.camera_x), ("y", args.camera_y),
                              ("yaw", args.camera_yaw)) if v is not None}
    if over:
        mount = from_dict(CameraMount, {**dataclasses.asdict(cfg.mount), **over}, "--camera-*")
        cfg = dataclasses.replace(cfg, mount=mount)
    return cfg


def _rank() -> tuple[int, int]:
    try:
        rank, world = int(os.environ.get("RANK", "0")), int(os.environ.get("WORLD_SIZE", "1"))
    except ValueError as err:
        raise ConfigError(f"RANK/WORLD_SIZE must be integers: {err}") from err
    if world < 1 or not 0 <= rank < world:
        raise ConfigError(f"RANK {rank} / WORLD_SIZE {world} out of range")
    return rank, world


def _device(device: str) -> str:
    """A bare ``cuda`` under torchrun means this rank's GPU, ``cuda:LOCAL_RANK``."""
    local = os.environ.get("LOCAL_RANK")
    if device != "cuda" or local is None:
        return device
    if not local.isdigit():
        raise ConfigError(f"LOCAL_RANK must be an integer, got {local!r}")
    return f"cuda:{int(local)}"


def _worker(job: tuple[Path, Path, ProcessOptions]) -> BagReport:
    return process_bag(*job)


def _run_jobs(jobs: list[tuple[Path, Path, ProcessOptions]], n_jobs: int,
              final: Path | None = None) -> list[BagReport]:
    """Process the jobs. Reports (and each bag's summary line) name where the output will be:
    ``final / name`` when the jobs write into a staging folder that is renamed to ``final``."""
    def done(rep: BagReport) -> None:
        reports.append(rep if final is None else dataclasses.replace(rep, out=final / rep.out.name))
        tqdm.write(reports[-1].summary())

    reports: list[BagReport] = []
    if n_jobs == 1 or len(jobs) <= 1:
        for job in jobs:
            done(_worker(job))
        return reports
    pool = ProcessPoolExecutor(max_workers=min(n_jobs, len(jobs)))
    try:
        for rep in pool.map(_worker, jobs):
            done(rep)
    finally:  # on a failure, bags not started yet are dropped instead of processed for nothing
        pool.shutdown(wait=True, cancel_futures=True)
    return reports


def run(args: argparse.Namespace) -> int:
    if args.jobs < 1:
        raise ConfigError(f"--jobs must be >= 1, got {args.jobs}")
    if args.model is None:
        from ..model import default_model_path
        args.model = default_model_path()
    bags = find_bags(args.bags)
    from ..model.artifact import blob_model_note, read_metadata
    note = blob_model_note(read_metadata(args.model)) if Path(args.model).is_file() else None
    if note:
        print(f"cropweed process: warning: {note}", file=sys.stderr)
    single = len(bags) == 1
    rank, world = _rank()
    out: Path = args.out
    # one process writing several bags stages them in a hidden folder renamed at the end;
    # torchrun ranks share OUT, each of their bags is still written atomically
    staged = not single and world == 1
    if out.exists() and (single or staged or not out.is_dir()):
        raise BagError(f"{out}: output exists already, not overwriting")
    base = ProcessOptions(model=args.model, pipeline=_pipeline_config(args), source=args.source,
                          namespace=args.namespace, storage=args.storage, overlay=args.overlay,
                          evaluate=not args.no_eval, device=_device(args.device), threads=args.threads,
                          progress=not args.no_progress, strict=args.strict,
                          max_image_pixels=args.max_image_pixels)
    if staged:
        clean_stale(out)
    target = staging_dir(out) if staged else out
    mine = bags[rank::world]
    jobs = [(b, target if single else target / b.name, dataclasses.replace(base, position=i % args.jobs))
            for i, b in enumerate(mine)]
    try:
        reports = _run_jobs(jobs, args.jobs, out if staged else None)
        if staged:
            target.rename(out)
    finally:
        if staged:
            shutil.rmtree(target, ignore_errors=True)
    scored = {r.bag.name: r.metric for r in reports if r.metric is not None}
    table: dict[str, MetricResult] = dict(scored)
    if len(scored) > 1:
        table["all"] = merge_metrics(list(scored.values()))
    if table:
        print(format_table(table))
    if getattr(args, "report", None) is not None:
        from .report import write_process_page
        page = write_process_page(args.report if world == 1 else args.report / f"rank{rank}", reports,
                                  args.namespace, str(args.model))
        print(f"report: {page}")
    if args.json:
        path = args.json if world == 1 else args.json.with_name(f"{args.json.stem}.rank{rank}{args.json.suffix}")
        doc: dict[str, Any] = {"model": str(args.model), "reports": [r.to_dict() for r in reports]}
        if "all" in table:
            doc["all"] = table["all"].to_dict()
        path.write_text(strictjson.dumps(doc, indent=2) + "\n")
    return 0
