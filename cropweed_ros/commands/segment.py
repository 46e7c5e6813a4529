"""``cropweed segment``: label a folder of images, a bag or the shipped sample, and write what it found.

    cropweed segment path/to/images --out seg/ [--report seg_report/]
    cropweed segment recording_bag/ --out seg/
    cropweed segment sample:bonirob --out seg/

INPUT is a folder of images in any layout :class:`~cropweed_ros.data.dataset.LabelledDataset`
reads (RGB + NIR pairs: a BoniRob raw chunk, ``images/rgb`` + ``images/nir``, ``rgb/`` + ``nir/``,
``007_rgb.png`` beside ``007_nir.png``; plain RGB PNGs for a 3-channel model; annotations, if any,
are not read), a ROS 2 / ROS 1 bag, or ``sample:bonirob`` (the six shipped real frames). Every frame
runs through the node's :class:`~cropweed_ros.pipeline.Pipeline`; a bag is read and admitted the way
``cropweed process`` reads it (same feeder, same lockstep with the odometry).

OUT (written atomically, must not exist) holds ``masks/FRAME.png`` (mono8: 0 soil, 1 crop, 2 weed, at
the image's size), ``overlays/FRAME.png`` (the image with the classes tinted, the weed targets
circled and a legend of what is drawn), ``targets.csv`` (one row per target per frame: frame, stamp
[s], tracker id, x, y [m, odom], area [cm^2], confidence, withheld) and ``summary.json``. Without
odometry (a folder without ``odom.txt``), frames get masks but no targets; a folder without
timestamps holds single images, each segmented on its own, its targets in its own ``base_link``.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import BagError, ConfigError, CropweedError, DatasetError, InputError
from ..types import CameraMount, ClassId, Frame, Pose2D

if TYPE_CHECKING:  # torch stays out of `cropweed segment --help`
    from ..model.inference import ModelRunner
    from ..pipeline import FrameResult, Pipeline
    from ..report import Report

__all__ = ["SegmentInput", "SegmentSummary", "open_input", "segment", "write_segment_report",
           "add_arguments", "run", "CSV_HEADER"]

CSV_HEADER = ("frame", "stamp_s", "id", "x_m", "y_m", "area_cm2", "confidence", "withheld")
#: pictures the report keeps (evenly spread over the frames)
REPORT_FRAMES = 12
_THUMB_HEIGHT = 260
#: crops seen in several frames closer than this are one crop on the map [m]
_CROP_MERGE_M = 0.03
_SAMPLE = "sample:bonirob"
_BAG_SUFFIXES = (".bag", ".mcap", ".db3")


@dataclass
class SegmentInput:
    """An opened INPUT: its frames (with ids), the odometry to feed in lockstep, the mount."""

    label: str
    kind: str                                  # 'folder' | 'bag' | 'sample'
    frames: Iterator[tuple[str, Frame]]
    mount: CameraMount
    odometry: list[Pose2D] | None              # None: frames carry no pose (no odometry)
    count: int | None
    single_images: bool = False
    rejected: list[tuple[float, str]] = field(default_factory=list)  # (stamp, reason) of bag messages
    notes: list[str] = field(default_factory=list)

    @property
    def targets_frame(self) -> str:
        return "base_link of each image" if self.single_images else "odom"


def _check_images(path: Path) -> None:
    """DatasetError for a folder without PNG images (empty, or of other image formats)."""
    pngs = [p for p in path.rglob("*") if p.suffix.lower() == ".png" and p.is_file()]
    if not pngs:
        others = sorted(p.name for p in path.rglob("*") if p.suffix.lower() in (".jpg", ".jpeg", ".tif", ".tiff",
                                                                                 ".bmp") and p.is_file())
        if others:
            raise DatasetError(f"{path}: no PNG images ({len(others)} other images, e.g. {others[0]}); the "
                               "readers take lossless PNGs: convert them, e.g. with OpenCV or ImageMagick")
        raise DatasetError(f"{path}: empty folder: no PNG images (RGB, with NIR beside them for a "
                           "4-channel model)")


def open_input(text: str, channels: int, *, model_m_per_px: float, mm_per_px: float | None = None,
               camera_height: float | None = None) -> SegmentInput:
    """Open INPUT (a folder, a bag or ``sample:bonirob``) for a model of ``channels`` channels.

    A folder without a calibration file is taken at ``mm_per_px`` (default: the model's own ground
    resolution, ``model_m_per_px``, which is said in the notes)."""
    from ..data.dataset import LabelledDataset, calibration_file
    if text.startswith("sample:"):
        if text != _SAMPLE:
            raise ConfigError(f"{text!r}: unknown sample; known: {_SAMPLE}")
        from ..data.samples import bonirob_sample_dir
        path, kind = bonirob_sample_dir(), "sample"
    else:
        path, kind = Path(text), "folder"
        if (path / "metadata.yaml").is_file() or path.suffix in _BAG_SUFFIXES and path.is_file():
            from ..bags.process import find_bags
            return _open_bag(find_bags([path])[0], camera_height)
        if not path.exists():
            raise DatasetError(f"{text}: no such folder or bag (or use {_SAMPLE})")
        if not path.is_dir():
            raise DatasetError(f"{text}: not a folder of images or a bag")
        _check_images(path)
    notes: list[str] = []
    res_m = None if mm_per_px is None else mm_per_px / 1000.0
    if res_m is None and calibration_file(path) is None:
        res_m = model_m_per_px
        notes.append(f"no calibration file: images taken at the model's ground resolution "
                     f"({1000 * res_m:.2f} mm/px); give --mm-per-px if they are not")
    try:
        from ..data.bonirob import DEFAULT_CAMERA_HEIGHT
        ds = LabelledDataset(path, ground_resolution_m=res_m, require_labels=False, read_labels=False,
                             camera_height=DEFAULT_CAMERA_HEIGHT if camera_height is None else camera_height)
    except InputError as err:
        raise DatasetError(f"{path}: {err}") from err
    ds.check_channels(channels, "the model")
    if ds.single_images:
        notes.append("no timestamps: single images, each segmented on its own; target positions are in "
                     "each image's base_link")
    elif not ds.odometry:
        notes.append("no odometry: masks and overlays only, no weed targets (targets need odom positions)")

    def frames() -> Iterator[tuple[str, Frame]]:
        for i in range(len(ds)):
            yield ds.keys[i], ds[i]
    return SegmentInput(label=text if kind == "sample" else str(path), kind=kind, frames=frames(),
                        mount=ds.mount, odometry=list(ds.odometry) if ds.odometry else None, count=len(ds),
                        single_images=ds.single_images, notes=notes)


def _open_bag(bag: Path, camera_height: float | None) -> SegmentInput:
    from ..bags.process import count_images
    from ..bags.rosbag_io import BagFrame, BagTopics, read_events, read_odometry_checked
    from ..pipeline.feeder import Rejected
    topics = BagTopics()
    odometry, odo_bad = read_odometry_checked(bag, topics)
    mount = CameraMount() if camera_height is None else CameraMount(height=camera_height)
    seg = SegmentInput(label=str(bag), kind="bag", frames=iter(()), mount=mount,
                       odometry=odometry, count=count_images(bag, topics))

    def reject(rej: Rejected) -> None:
        seg.rejected.append((math.nan if rej.stamp_ns is None else rej.stamp_ns * 1e-9, rej.issue.value))

    for rej in odo_bad:
        reject(rej)

    def frames() -> Iterator[tuple[str, Frame]]:
        n = 0
        for ev in read_events(bag, topics, with_labels=False):
            if isinstance(ev, Rejected):
                reject(ev)
                continue
            assert isinstance(ev, BagFrame)
            yield f"{n:05d}", ev.frame()
            n += 1
    seg.frames = frames()
    if not odometry:
        seg.notes.append(f"{bag}: no odometry ({topics.odometry}): masks and overlays only, no weed targets")
    return seg


@dataclass(frozen=True)
class SegmentSummary:
    """What ``segment`` found and wrote (``to_dict`` is summary.json)."""

    input: str
    kind: str
    model: str
    out: Path
    frames: int
    keyframes: int
    frames_without_pose: int
    rejected: dict[str, int]
    weeds_tracked: int
    targets: int
    withheld: int
    target_rows: int
    crop_percent: float
    weed_percent: float
    mean_total_ms: float
    max_total_ms: float
    mean_model_ms: float
    seconds: float
    image_size: tuple[int, int]
    input_size: tuple[int, int]
    m_per_px: float
    targets_frame: str
    notes: tuple[str, ...] = ()

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"input": self.input, "kind": self.kind, "model": self.model, "out": str(self.out),
                "frames": self.frames, "keyframes": self.keyframes,
                "frames_without_pose": self.frames_without_pose, "rejected_messages": dict(self.rejected),
                "weeds_tracked": self.weeds_tracked, "targets_to_stamp": self.targets, "withheld": self.withheld,
                "target_rows": self.target_rows, "crop_percent": round(self.crop_percent, 3),
                "weed_percent": round(self.weed_percent, 3), "mean_pipeline_ms": round(self.mean_total_ms, 2),
                "max_pipeline_ms": round(self.max_total_ms, 2), "mean_model_ms": round(self.mean_model_ms, 2),
                "seconds": round(self.seconds, 3), "frames_per_s": round(self.fps, 2),
                "image_size": list(self.image_size), "input_size": list(self.input_size),
                "mm_per_px_model_input": round(1000 * self.m_per_px, 4), "targets_frame": self.targets_frame,
                "outputs": {"masks": "masks/", "overlays": "overlays/", "targets": "targets.csv"},
                "notes": list(self.notes)}

    def lines(self) -> list[str]:
        rej = sum(self.rejected.values())
        w, h = self.image_size
        out = [f"{self.input}: {self.frames} frames ({w}x{h}, {self.keyframes} keyframes) in {self.seconds:.1f} s "
               f"({self.fps:.1f} frames/s; pipeline {self.mean_total_ms:.1f} ms mean, {self.max_total_ms:.1f} ms "
               f"max; model {self.mean_model_ms:.1f} ms per frame)",
               f"  pixels: crop {self.crop_percent:.2f} %, weed {self.weed_percent:.2f} %",
               f"  weeds: {self.weeds_tracked} tracked, {self.targets} to stamp, {self.withheld} withheld near crops "
               f"({self.target_rows} target rows, positions in {self.targets_frame} [m])"]
        if self.frames_without_pose:
            out.append(f"  {self.frames_without_pose} of {self.frames} frames without an odometry pose: masks only")
        if rej:
            out.append(f"  rejected {rej} input messages: "
                       + ", ".join(f"{k} {v}" for k, v in sorted(self.rejected.items())))
        out += [f"  note: {n}" for n in self.notes]
        out.append(f"  wrote {self.frames} masks and overlays, targets.csv and summary.json -> {self.out}")
        return out


@dataclass
class _ReportData:
    """What the report needs, kept small: a few thumbnails, the targets, poses and latencies."""

    thumbs: list[tuple[str, np.ndarray]] = field(default_factory=list)
    stride: int = 1
    targets: dict[int, tuple[float, float, bool]] = field(default_factory=dict)
    crops: list[list[float]] = field(default_factory=list)  # [x, y, n] merged crop positions
    drive: list[tuple[float, float]] = field(default_factory=list)
    stamps: list[float] = field(default_factory=list)
    total_ms: list[float] = field(default_factory=list)
    model_ms: list[float] = field(default_factory=list)
    rejected: list[tuple[float, str]] = field(default_factory=list)

    def keep(self, index: int, frame_id: str, overlay: np.ndarray) -> None:
        if index % self.stride:
            return
        import cv2
        h = min(_THUMB_HEIGHT, overlay.shape[0])
        w = max(1, round(overlay.shape[1] * h / overlay.shape[0]))
        self.thumbs.append((frame_id, cv2.resize(overlay, (w, h), interpolation=cv2.INTER_AREA)))
        if len(self.thumbs) >= 2 * REPORT_FRAMES:  # keep every other one, take every 2nd frame from now
            self.thumbs = self.thumbs[::2]
            self.stride *= 2

    def add_crops(self, xs: np.ndarray, ys: np.ndarray) -> None:
        for x, y in zip(xs.tolist(), ys.tolist(), strict=True):
            for c in self.crops:
                if math.hypot(c[0] - x, c[1] - y) < _CROP_MERGE_M:
                    c[0] += (x - c[0]) / (c[2] + 1)
                    c[1] += (y - c[1]) / (c[2] + 1)
                    c[2] += 1
                    break
            else:
                self.crops.append([x, y, 1.0])


def _crop_positions(labels: np.ndarray, frame: Frame, mount: CameraMount, pose: Pose2D, min_area_m2: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Odometry-frame centroids of the crop components (for the map only)."""
    import cv2
    n, _, stats, centroids = cv2.connectedComponentsWithStats((labels == ClassId.CROP).astype(np.uint8),
                                                              connectivity=8)
    px_m2 = frame.camera.ground_resolution(mount.height) ** 2
    keep = [i for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] * px_m2 >= min_area_m2]
    if not keep:
        return np.empty(0), np.empty(0)
    bx, by = mount.pixel_to_base(frame.camera, centroids[keep, 0], centroids[keep, 1])
    ox, oy = pose.base_to_odom(bx, by)
    return np.asarray(ox), np.asarray(oy)


def _results(src: SegmentInput, pipe: Pipeline) -> Iterator[tuple[str, Frame, FrameResult]]:
    from ..pipeline.lockstep import lockstep
    if src.single_images:
        for fid, frame in src.frames:  # each image on its own: no history, its own base_link
            if pipe.counters.frames:
                pipe.reset("single_image")
            pose = Pose2D(frame.stamp, 0.0, 0.0, 0.0)
            yield fid, frame, pipe.process(Frame(frame.image, frame.stamp, frame.camera, pose=pose))
    elif src.odometry is not None:
        for (fid, frame), res in lockstep(src.frames, src.odometry, pipe, lambda item: item[1]):
            yield fid, frame, res
    else:
        for fid, frame in src.frames:
            yield fid, frame, pipe.process(Frame(frame.image, frame.stamp, frame.camera))


def segment(src: SegmentInput, runner: ModelRunner, out: Path, *, model_label: str = "",
            progress: bool = True) -> tuple[SegmentSummary, _ReportData]:
    """Run every frame of ``src`` through the pipeline and write OUT (atomically, see the module
    docstring); returns the summary and the data of the report."""
    import cv2
    from tqdm import tqdm

    from ..atomic import staged_output
    from ..pipeline import Pipeline, PipelineConfig
    from ..pipeline.overlay import overlay_with_legend

    cfg = PipelineConfig(mount=src.mount)
    pipe = Pipeline(runner, cfg)
    data = _ReportData()
    rows = 0
    crop_px = weed_px = all_px = 0
    image_size = input_size = (0, 0)
    m_per_px = math.nan
    t0 = time.perf_counter()
    bar = tqdm(total=src.count, unit="frame", desc="segment", disable=not progress, dynamic_ncols=True)
    try:
        with staged_output(out, error=DatasetError) as tmp:
            (tmp / "masks").mkdir(parents=True)
            (tmp / "overlays").mkdir()
            with open(tmp / "targets.csv", "w", newline="") as fh:
                writer = csv.writer(fh)
                writer.writerow(CSV_HEADER)
                try:
                    for n, (fid, frame, res) in enumerate(_results(src, pipe)):
                        drawn = (*res.targets, *res.withheld_targets)
                        picture = overlay_with_legend(frame.image, res.labels, drawn)
                        _write_png(tmp / "masks" / f"{fid}.png", res.labels)
                        _write_png(tmp / "overlays" / f"{fid}.png", cv2.cvtColor(picture, cv2.COLOR_RGB2BGR))
                        for t in sorted(drawn, key=lambda t: t.id):
                            held = t in res.withheld_targets
                            writer.writerow((fid, f"{res.stamp:.6f}", t.id, f"{t.x:.4f}", f"{t.y:.4f}",
                                             f"{t.area_m2 * 1e4:.2f}", f"{t.confidence:.3f}", int(held)))
                            data.targets[t.id] = (t.x, t.y, held or data.targets.get(t.id, (0, 0, False))[2])
                            rows += 1
                        crop_px += int((res.labels == ClassId.CROP).sum())
                        weed_px += int((res.labels == ClassId.WEED).sum())
                        all_px += res.labels.size
                        if res.pose is not None and not src.single_images:
                            data.drive.append((res.pose.x, res.pose.y))
                            data.add_crops(*_crop_positions(res.labels, frame, src.mount, res.pose,
                                                            cfg.min_weed_area_m2))
                        data.keep(n, fid, picture)
                        data.stamps.append(res.stamp)
                        data.total_ms.append(res.total_ms)
                        data.model_ms.append(res.model_ms)
                        if n == 0:
                            image_size = (frame.image.shape[1], frame.image.shape[0])
                            input_size = res.input_size
                            m_per_px = frame.camera.scaled(*res.input_size).ground_resolution(src.mount.height)
                        bar.update()
                except CropweedError as err:
                    if src.kind == "bag" and not isinstance(err, BagError):
                        raise BagError(f"{src.label}: {err}") from err
                    raise
            c = pipe.counters
            if c.frames == 0:
                raise DatasetError(f"{src.label}: no frames to segment"
                                   + (f" ({len(src.rejected)} input messages rejected)" if src.rejected else ""))
            data.rejected = list(src.rejected)
            rejected: dict[str, int] = {}
            for _, reason in src.rejected:
                rejected[reason] = rejected.get(reason, 0) + 1
            held_ids = sum(1 for v in data.targets.values() if v[2])
            summary = SegmentSummary(
                input=src.label, kind=src.kind, model=model_label, out=out, frames=c.frames, keyframes=c.keyframes,
                frames_without_pose=c.frames_without_pose, rejected=rejected,
                weeds_tracked=len(data.targets), targets=len(data.targets) - held_ids, withheld=held_ids,
                target_rows=rows, crop_percent=100.0 * crop_px / max(all_px, 1),
                weed_percent=100.0 * weed_px / max(all_px, 1), mean_total_ms=c.mean_total_ms,
                max_total_ms=c.max_total_ms, mean_model_ms=c.mean_model_ms, seconds=time.perf_counter() - t0,
                image_size=image_size, input_size=input_size, m_per_px=m_per_px,
                targets_frame=src.targets_frame, notes=tuple(src.notes))
            (tmp / "summary.json").write_text(json.dumps(summary.to_dict(), indent=2) + "\n")
    finally:
        bar.close()
    return summary, data


def _write_png(path: Path, img: np.ndarray) -> None:
    import cv2
    if not cv2.imwrite(str(path), img):
        raise DatasetError(f"{path}: cannot write the picture")


def write_segment_report(out_dir: str | Path, summary: SegmentSummary, data: _ReportData) -> Path:
    """The HTML report of a ``segment`` run: overlays, the map of the targets, the summary table and
    the diagnostics over time; returns the page's path."""
    from ..report import MapTarget, Report, Table, diagnostics_figure, target_map
    page: Report = Report(f"cropweed segment: {summary.input}",
                          f"model {summary.model}; {summary.frames} frames; outputs in {summary.out}")
    page.strip("Overlays", data.thumbs,
               note=f"{len(data.thumbs)} of {summary.frames} frames, by frame id; circles: weed targets with "
                    "their tracker ids")
    if summary.targets_frame == "odom":
        targets = [MapTarget(i, x, y, held) for i, (x, y, held) in sorted(data.targets.items())]
        page.figure("Weed targets on the map", target_map(targets, [(c[0], c[1]) for c in data.crops], data.drive),
                    caption="positions in the odometry frame [m]; crops merged across frames within "
                            f"{100 * _CROP_MERGE_M:.0f} cm")
    else:
        page.text("Weed targets on the map", f"No map: target positions are in {summary.targets_frame} "
                  "(no odometry), see targets.csv.")
    d = summary.to_dict()
    rows = [("frames", str(summary.frames)), ("keyframes", str(summary.keyframes)),
            ("frames without a pose (masks only)", str(summary.frames_without_pose)),
            ("rejected input messages", str(sum(summary.rejected.values()))),
            ("weeds tracked", str(summary.weeds_tracked)), ("targets to stamp", str(summary.targets)),
            ("withheld near crops", str(summary.withheld)),
            ("crop pixels", f"{summary.crop_percent:.2f} %"), ("weed pixels", f"{summary.weed_percent:.2f} %"),
            ("pipeline per frame, mean / max", f"{summary.mean_total_ms:.1f} / {summary.max_total_ms:.1f} ms"),
            ("model per frame, mean", f"{summary.mean_model_ms:.1f} ms"),
            ("frames per second", f"{summary.fps:.1f}"),
            ("image size", f"{summary.image_size[0]} x {summary.image_size[1]} px"),
            ("model input", f"{summary.input_size[0]} x {summary.input_size[1]} px at "
                            f"{d['mm_per_px_model_input']:.2f} mm/px")]
    rows += [(f"rejected: {k}", str(v)) for k, v in sorted(summary.rejected.items())]
    page.table(Table("Summary", ("quantity", "value"), tuple(rows), note=" ".join(summary.notes)))
    rejected = [(t, r) for t, r in data.rejected if math.isfinite(t)]
    page.figure("Diagnostics over time", diagnostics_figure(data.stamps, data.total_ms, data.model_ms, rejected),
                caption="time in message stamps; rejected input messages at their stamps")
    return page.write(out_dir)


# ----------------------------------------------------------------------------------------- CLI
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", help=f"a folder of images (RGB+NIR PNG pairs, or RGB for a 3-channel model), "
                                      f"a bag, or {_SAMPLE} (the shipped real frames)")
    parser.add_argument("--out", type=Path, required=True,
                        help="output folder (masks/, overlays/, targets.csv, summary.json); must not exist")
    parser.add_argument("--model", type=Path, help="model artifact (default: the shipped model)")
    parser.add_argument("--report", type=Path, help="also write one self-contained HTML page, DIR/report.html")
    parser.add_argument("--mm-per-px", type=float,
                        help="ground resolution of a folder's images (mm per pixel), needed without a "
                             "calibration file (overrides one it has; default without one: the model's)")
    parser.add_argument("--camera-height", type=float, help="camera height above ground [m] (default 0.85)")
    parser.add_argument("--device", default="cpu", help="torch device (cpu, cuda, cuda:N)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from ..model.inference import ModelRunner, configure_threads
    if args.mm_per_px is not None and not (math.isfinite(args.mm_per_px) and args.mm_per_px > 0):
        raise ConfigError(f"--mm-per-px must be > 0, got {args.mm_per_px}")
    configure_threads(args.threads)
    if args.model is None:
        from ..model import default_model_path
        args.model = default_model_path()
    runner = ModelRunner.from_artifact(args.model, args.device)
    from ..model.artifact import blob_model_note
    note = blob_model_note(runner.meta)
    if note:
        print(f"cropweed segment: warning: {note}", file=sys.stderr)
    src = open_input(args.input, runner.channels, model_m_per_px=runner.meta.ground_resolution_m,
                     mm_per_px=args.mm_per_px, camera_height=args.camera_height)
    summary, data = segment(src, runner, args.out, model_label=str(args.model), progress=not args.no_progress)
    print("\n".join(summary.lines()))
    if args.report is not None:
        print(f"  report: {write_segment_report(args.report, summary, data)}")
    return 0
