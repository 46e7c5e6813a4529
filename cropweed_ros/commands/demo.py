"""``cropweed demo``: the shipped model on shipped samples, through the real node where ROS is present.

1. A short simulated drive (``bonn2016`` look, SYNTHETIC, with ground truth) is written as an MCAP
   bag, then replayed in lockstep through Fast DDS into the real ``segmenter`` node started as its
   own process (as ``ros2 run cropweed_ros segmenter`` would). Without rclpy, or with
   ``--offline``, the same bag goes through ``cropweed process`` instead: the same pipeline.
2. The masks that came back are scored against the simulator's ground truth (object-wise metric)
   and the published weed targets against the simulator's true weed positions.
3. The six real BoniRob frames shipped with the package (no labels) are segmented offline.

It prints what happened and writes pictures a person can open, plus ``summary.json``.
"""
from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from .. import strictjson
from ..bags.process import TargetTally
from ..bags.rosbag_io import read_frames, write_bag
from ..errors import CropweedError
from ..eval.metric import MetricResult, ObjectMetric, format_table
from ..model import default_model_path
from ..sim.config import preset
from ..sim.simulator import Simulator, sim_info
from ..types import CameraMount, ClassId, Frame, colour_mask

__all__ = ["add_arguments", "run", "DriveResult"]


@dataclass
class DriveResult:
    """What one front end (node or offline) produced for the simulated drive."""

    front_end: str
    masks: dict[int, np.ndarray]  # image stamp (ns) -> labels
    targets: dict[int, tuple[float, float]] = field(default_factory=dict)  # published id -> odom (x, y)
    tally: TargetTally = field(default_factory=TargetTally)  # distinct ids published / withheld
    seconds: float = 0.0
    details: dict[str, Any] = field(default_factory=dict)


if TYPE_CHECKING:  # torch stays out of `cropweed demo --help`
    from ..model.inference import ModelRunner


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("cropweed_demo"), help="output folder (default: %(default)s)")
    p.add_argument("--model", type=Path, help="model artifact (default: the shipped model)")
    p.add_argument("--frames", type=int, default=24, help="frames of the simulated drive (default: %(default)s)")
    p.add_argument("--seed", type=int, default=2024, help="simulator seed (default: %(default)s)")
    p.add_argument("--preset", default="bonn2016", help="simulator preset (default: %(default)s)")
    p.add_argument("--offline", action="store_true", help="use the offline pipeline even if ROS is present")
    p.add_argument("--timeout", type=float, default=60.0, help="seconds to wait for the node (default: %(default)s)")


def _ns(stamp: float) -> int:
    return int(round(stamp * 1e9))


def _simulate(args: argparse.Namespace, bag: Path) -> tuple[list[Frame], dict[int, tuple[float, float]]]:
    sim = Simulator(preset(args.preset), seed=args.seed)
    frames = list(sim.frames(args.frames))
    write_bag(bag, frames, sim.odometry(sim.stamp(args.frames - 1) + 0.5))
    weeds = {p.id: (p.x, p.y) for f in frames for p in sim_info(f).plants if p.cls == ClassId.WEED}
    return frames, weeds


def _via_node(bag: Path, model: Path, out: Path, timeout: float) -> DriveResult:
    """Start the real segmenter process and replay ``bag`` into it in lockstep over Fast DDS."""
    from ..ros.drive import drive_through_node

    got = drive_through_node(bag, model, out / "segmenter.log", timeout)
    return DriveResult("node (real DDS)", got.masks, got.targets, got.tally, got.seconds, got.details)


def _via_offline(bag: Path, model: Path, out: Path) -> DriveResult:
    from ..bags.rosbag_io import read_odometry
    from ..model.inference import ModelRunner
    from ..pipeline import Pipeline, PipelineConfig
    from ..pipeline.lockstep import lockstep
    pipe = Pipeline(ModelRunner.from_artifact(model), PipelineConfig())
    masks: dict[int, np.ndarray] = {}
    targets: dict[int, tuple[float, float]] = {}
    tally = TargetTally()
    t0 = time.perf_counter()
    for frame, res in lockstep(read_frames(bag, with_labels=False), read_odometry(bag), pipe):
        masks[_ns(frame.stamp)] = res.labels
        targets.update({t.id: (t.x, t.y) for t in res.targets})
        tally.add_result(res)
    seconds = time.perf_counter() - t0
    c = pipe.counters
    return DriveResult("offline pipeline", masks, targets, tally, seconds,
                       {"model latency (ms)": round(c.mean_model_ms, 1),
                        "pipeline latency (ms)": round(c.mean_total_ms, 1)})


def _score(frames: list[Frame], result: DriveResult) -> MetricResult:
    metric = ObjectMetric()
    for f in frames:
        pred = result.masks.get(_ns(f.stamp))
        if pred is not None and f.labels is not None:
            info = sim_info(f)
            metric.update(pred, f.labels, f.camera.ground_resolution(CameraMount().height),
                          instances=info.instances, intra_row_ids=info.intra_row_ids)
    return metric.result()


def _target_distances(targets: dict[int, tuple[float, float]], weeds: dict[int, tuple[float, float]]
                      ) -> list[float]:
    if not weeds:
        return []
    w = np.array(list(weeds.values()))
    return [float(np.min(np.hypot(w[:, 0] - x, w[:, 1] - y))) for x, y in targets.values()]


def _tile(images: list[np.ndarray], labels: list[str], width: int) -> np.ndarray:
    row = []
    for img, text in zip(images, labels, strict=True):
        h = int(round(img.shape[0] * width / img.shape[1]))
        interp = cv2.INTER_NEAREST if img.dtype == np.uint8 and text.startswith(("mask", "truth")) else cv2.INTER_AREA
        im = cv2.resize(img, (width, h), interpolation=interp)
        cv2.putText(im, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        row.append(im)
    return np.concatenate(row, axis=1)


def _save_rgb(path: Path, rgb: np.ndarray) -> None:
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise CropweedError(f"{path}: could not write the picture")


def _sim_picture(frames: list[Frame], result: DriveResult, path: Path) -> None:
    from ..pipeline import make_overlay
    from ..pipeline.overlay import legend_strip
    picks = [frames[i] for i in np.linspace(len(frames) // 4, len(frames) - 1, 3).astype(int)]
    rows = []
    for f in picks:
        pred = result.masks.get(_ns(f.stamp))
        if pred is None:
            continue
        assert f.labels is not None
        nir = np.repeat(f.image[..., 3:4], 3, axis=2)
        rows.append(_tile([f.image[..., :3], nir, colour_mask(f.labels), colour_mask(pred),
                           make_overlay(f.image, pred)],
                          ["RGB (synthetic)", "NIR", "truth", "mask (node)" if "node" in result.front_end
                           else "mask", "overlay"], 320))
    if rows:
        _save_rgb(path, np.concatenate([*rows, legend_strip(rows[0].shape[1], masks=True)], axis=0))


def _bonirob(runner: ModelRunner, out: Path) -> dict[str, Any]:
    from ..data.bonirob import read_bonirob_chunk
    from ..data.samples import bonirob_sample_dir
    from ..eval.weaktruth import WeakTruthMetric
    from ..pipeline import Pipeline, PipelineConfig, make_overlay
    from ..pipeline.overlay import legend_strip

    chunk = read_bonirob_chunk(bonirob_sample_dir())
    pipe = Pipeline(runner, PipelineConfig(mount=chunk.mount))
    weak = WeakTruthMetric(chunk.mount)
    rows, weeds, crops = [], 0, 0
    model_ms, total_ms = [], []
    drawn: set[bool] = set()  # near_crop of every target circle drawn
    for f in chunk.frames:
        res = pipe.process(f)
        model_ms.append(res.model_ms)
        total_ms.append(res.total_ms)
        weak.update(f, res.labels)
        weeds += len(res.targets) + res.withheld
        crops += int((res.labels == ClassId.CROP).sum())
        nir = np.repeat(f.image[..., 3:4], 3, axis=2)
        rows.append(_tile([f.image[..., :3], nir, make_overlay(f.image, res.labels, res.targets)],
                          [f"RGB real {f.stamp:.0f}", "NIR", "overlay"], 360))
        drawn.update(t.near_crop for t in res.targets)
    legend = legend_strip(rows[0].shape[1], targets=False in drawn, withheld=True in drawn)
    _save_rgb(out / "bonirob_overlay.png", np.concatenate([*rows, legend], axis=0))
    result = weak.result()
    return {"frames": len(chunk.frames), "keyframes": pipe.counters.keyframes,
            "weed_detections": weeds, "crop_pixels": crops,
            "mean_model_ms": round(pipe.counters.mean_model_ms, 1),
            "median_model_ms": round(float(np.median(model_ms)), 1),
            "median_pipeline_ms": round(float(np.median(total_ms)), 1),
            "image_size": f"{chunk.frames[0].image.shape[1]}x{chunk.frames[0].image.shape[0]}",
            "input_size": f"{runner.meta.input_width}x{runner.meta.input_height}",
            "weak_truth": result.to_dict(), "weak_truth_lines": result.lines()}


def _ros_available() -> bool:
    """rclpy and the message packages are installed (looked up, not imported: rclpy is the node
    adapter's, :mod:`cropweed_ros.ros`)."""
    from importlib.util import find_spec
    try:
        return find_spec("rclpy") is not None and find_spec("sensor_msgs.msg") is not None
    except ImportError:  # sensor_msgs absent: find_spec imports the parent package
        return False


def run(args: argparse.Namespace) -> int:
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    from ..model.artifact import read_metadata
    from ..model.inference import ModelRunner, configure_threads
    threads = configure_threads(1)  # as process, evaluate and the node: 1 thread is fastest here
    model = args.model or default_model_path()
    meta = read_metadata(model)
    kind = "sequential" if meta.network.sequential else "baseline"
    data = meta.training.get("data")
    t = meta.training
    weights = f", weights of step {t['steps']}" if "steps" in t and t.get("steps") != t.get("total_steps") else ""
    trained = (f"SYNTHETIC {data.get('preset')} ({data.get('mode')}), {t.get('total_steps', '?')} steps{weights}"
               if isinstance(data, dict) and data.get("source") == "sim" else str(data or "n/a"))
    print(f"cropweed demo: model {model} ({kind}, {meta.input_width}x{meta.input_height} at "
          f"{meta.ground_resolution_m * 1000:.1f} mm/px, trained on {trained})")
    adaptation = t.get("adaptation") if isinstance(t.get("adaptation"), dict) else None
    in_sample = bool(adaptation) and "sample:bonirob" in (adaptation or {}).get("drives", [])
    if adaptation:
        print(f"  then adapted without labels (cropweed adapt, {adaptation.get('steps')} steps) on "
              f"{', '.join(adaptation.get('drives', []))}"
              + ("; the six real frames below are what it adapted on (in-sample): hold-out figures are in "
                 "docs/realfields.md" if in_sample else ""))
    bag = out / "sim_drive"
    if bag.exists():
        import shutil
        shutil.rmtree(bag)
    print(f"[1/3] simulating a {args.frames}-frame {args.preset} drive (SYNTHETIC) -> {bag}")
    frames, weeds = _simulate(args, bag)
    use_node = not args.offline and _ros_available()
    print(f"[2/3] segmenting it with the {'real node over DDS' if use_node else 'offline pipeline'}")
    result = _via_node(bag, model, out, args.timeout) if use_node else _via_offline(bag, model, out)
    metric = _score(frames, result)
    dists = _target_distances(result.targets, weeds)
    _sim_picture(frames, result, out / "sim_drive.png")
    runner = ModelRunner.from_artifact(model)
    print("[3/3] segmenting the six real BoniRob frames (no labels) offline")
    real = _bonirob(runner, out)

    n = len(frames)
    got = sum(_ns(f.stamp) in result.masks for f in frames)
    print("")
    print(f"simulated drive via {result.front_end}: {got}/{n} masks in {result.seconds:.1f} s "
          f"({got / result.seconds if result.seconds else 0:.1f} frames/s)")
    for key in ("model latency (ms)", "pipeline latency (ms)", "end-to-end latency (ms)"):
        if key in result.details:
            print(f"  {key.replace(' (ms)', '')}: {result.details[key]} ms/frame")
    near = sum(d <= 0.03 for d in dists)
    print(f"  {result.tally.line()}; of the published, {near} within 3 cm of a true weed "
          f"(median distance {np.median(dists) * 100 if dists else math.nan:.1f} cm); "
          f"{len(weeds)} true weeds in view")
    print("  object-wise metric on the SYNTHETIC drive (%):")
    print("  " + format_table({"demo drive": metric}).replace("\n", "\n  "))
    print(f"real BoniRob sample: {real['frames']} frames, {real['weed_detections']} weed detections; "
          f"median {real['median_model_ms']} ms/frame in the model, {real['median_pipeline_ms']} ms with "
          f"resizing {real['image_size']} to {real['input_size']}, mask upsampling and targets (offline, "
          f"{threads} torch thread{'s' if threads > 1 else ''}, median of the 6 frames)")
    print(f"  scored against weak truth (unlabelled frames{', in-sample for this model' if in_sample else ''}):")
    print("  " + "\n  ".join(real.pop("weak_truth_lines")))
    print(f"pictures: {out / 'sim_drive.png'}, {out / 'bonirob_overlay.png'}")
    summary = {"model": str(model), "front_end": result.front_end, "frames": n, "masks": got,
               "seconds": round(result.seconds, 2), "details": result.details,
               "targets_published": len(result.tally.published), "targets_withheld": len(result.tally.withheld),
               "targets_within_3cm": near, "weeds_in_view": len(weeds),
               "metric_synthetic": metric.to_dict(), "bonirob": real}
    (out / "summary.json").write_text(strictjson.dumps(summary, indent=2, default=str) + "\n")
    if got < n:
        print(f"cropweed demo: only {got} of {n} frames produced a mask; see {out / 'segmenter.log'}")
        return 1
    return 0
