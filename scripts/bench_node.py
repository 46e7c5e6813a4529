"""Benchmark the real ``segmenter`` node over DDS: rate, end-to-end latency vs model latency, memory.

A simulated bonn2016 drive (realistic look, SYNTHETIC) is written as an MCAP bag and replayed in
lockstep into the node, started as its own process the way ``ros2 run cropweed_ros segmenter``
does (policy lockstep, publish_overlay false). Meanwhile the node's resident memory is sampled
from /proc every 0.5 s and its /diagnostics are collected. In the same run, before and after the
replay, this process times ``ModelRunner.step`` on the same resized frames with the same model,
options and thread count: the model's own latency, so that the node's overhead is a ratio from
one run (the machine may be busy; ratios travel better than milliseconds).

    OMP_NUM_THREADS=1 python scripts/bench_node.py --frames 2000 --json bench_node.json

Frames: ``--distinct`` frames (default 200) are rendered and cycled with stamps and odometry that
go on for the whole drive (continuous time and poses; the picture content repeats). Rendering
all 2000 takes minutes on a busy machine; ``--distinct 0`` does it anyway.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from cropweed_ros.bags.rosbag_io import write_bag
from cropweed_ros.config import parse_size
from cropweed_ros.errors import ConfigError, CropweedError, ModelLoadError
from cropweed_ros.imageops import resize_area
from cropweed_ros.model import default_model_path
from cropweed_ros.model.artifact import ModelMetadata, export_model, read_metadata
from cropweed_ros.model.bench import measure, runner_step_ms
from cropweed_ros.model.inference import (
    BACKENDS,
    InferenceOptions,
    ModelRunner,
    configure_threads,
    model_input_size,
)
from cropweed_ros.model.network import NetworkConfig, SequentialFCN
from cropweed_ros.model.profile import cpu_model
from cropweed_ros.ros.benchtools import (
    LatencySummary,
    RssSample,
    RssSampler,
    looped_frames,
    memory_trend,
    read_rss_mb,
    read_thread_cpu_s,
    summarise,
    thread_cpu_delta,
)
from cropweed_ros.ros.params import SegmenterParams
from cropweed_ros.sim.config import preset
from cropweed_ros.sim.simulator import Simulator
from cropweed_ros.types import CameraModel

TARGET_OVERHEAD = 1.10  # end-to-end latency <= 110 % of the model's own latency
DIAG_KEYS = {"model": "model latency (ms)", "pipeline": "pipeline latency (ms)",
             "e2e": "end-to-end latency (ms)", "queue": "queue wait (ms)", "rate": "rate (Hz)"}


def _size(text: str) -> tuple[int, int]:
    try:
        return parse_size(text)
    except ConfigError as err:
        raise argparse.ArgumentTypeError(str(err)) from err


def _args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=2000, help="frames replayed (default %(default)s)")
    p.add_argument("--width", type=int, default=512, help="camera image width (default %(default)s)")
    p.add_argument("--height", type=int, default=384, help="camera image height (default %(default)s)")
    p.add_argument("--model", type=Path, help="model artifact (default: the shipped model; a random "
                                              "untrained artifact when none is shipped yet)")
    p.add_argument("--random-size", type=_size, metavar="WxH",
                   help="time an untrained network of this input size instead of a model (e.g. 512x384: four "
                        "encoder levels, the paper's); speed does not depend on the weights")
    p.add_argument("--json", type=Path, help="write the figures to this JSON file")
    p.add_argument("--distinct", type=int, default=200,
                   help="distinct rendered frames, cycled (0 = render every frame; default %(default)s)")
    p.add_argument("--seed", type=int, default=2024, help="simulator seed (default %(default)s)")
    p.add_argument("--preset", default="bonn2016", help="simulator preset (default %(default)s)")
    p.add_argument("--threads", type=int, default=1, help="torch threads, node and model-only (default 1)")
    p.add_argument("--backend", choices=BACKENDS, default="auto",
                   help="inference path, node parameter and model alone alike (default %(default)s: the node's)")
    p.add_argument("--warmup", type=int, default=100,
                   help="frames before memory and latency statistics start (default %(default)s)")
    p.add_argument("--model-frames", type=int, default=200,
                   help="model-only timed steps, half before and half after the replay (default %(default)s)")
    p.add_argument("--tolerance", type=float, default=0.05,
                   help="memory is flat when it grows less than this after warm-up (default %(default)s)")
    p.add_argument("--odom-wait", type=float, default=SegmenterParams().odom_wait,
                   help="node parameter odom_wait: lockstep wait for the odometry past each image stamp, s "
                        "(default %(default)s, the node's)")
    p.add_argument("--timeout", type=float, default=60.0, help="seconds to wait for each mask / the node")
    p.add_argument("--work", type=Path, help="folder for the bag and the node log (default: a temporary one)")
    p.add_argument("--keep", action="store_true", help="keep the work folder (bag, log)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    args = p.parse_args(argv)
    if args.model is not None and args.random_size is not None:
        p.error("give --model or --random-size, not both")
    if args.frames < 2 or args.warmup >= args.frames:
        p.error(f"need --frames >= 2 and --warmup < --frames, got {args.frames} and {args.warmup}")
    return args


def _random_model(path: Path, width: int = 128, height: int = 96) -> Path:
    """An untrained artifact of the shipped network at ``width`` x ``height`` for the 0.51 m footprint,
    with as many encoder levels as keep the paper's 32x24 code (two at 128x96, four at 512x384)."""
    levels = int(round(math.log2(width / 32)))
    if levels < 1 or 32 * 2 ** levels != width or 24 * 2 ** levels != height:
        raise SystemExit(f"bench_node: --random-size must be 32x24 times a power of two (64x48, 128x96, "
                         f"256x192, 512x384), got {width}x{height}")
    base = NetworkConfig()
    cfg = NetworkConfig(encoder_layers=(base.encoder_layers[0],) * levels,
                        decoder_layers=(base.decoder_layers[0],) * levels)
    torch.manual_seed(0)
    meta = ModelMetadata(network=cfg, input_width=width, input_height=height, ground_resolution_m=0.512 / width,
                         training={"data": "none: random weights (bench_node placeholder)"})
    return export_model(SequentialFCN(cfg), meta, path)


def _model(args: argparse.Namespace, work: Path) -> tuple[Path, str]:
    if args.model is not None:
        return args.model, "given"
    if args.random_size is not None:
        w, h = args.random_size
        return _random_model(work / f"random_{w}x{h}.pt", w, h), f"random (untrained) {w}x{h}"
    try:
        return default_model_path(), "shipped"
    except ModelLoadError as err:
        print(f"bench_node: no shipped model ({err}); using a RANDOM untrained artifact")
        return _random_model(work / "random_model.pt"), "random (untrained)"


def _write_drive(args: argparse.Namespace, bag: Path) -> tuple[list[np.ndarray], CameraModel, dict[str, Any]]:
    """Render the drive, write the bag; the distinct images (camera size) for the model-only timing."""
    cfg = preset(args.preset).with_overrides(**{"camera.width": args.width, "camera.height": args.height})
    sim = Simulator(cfg, seed=args.seed)
    n = args.frames
    distinct = n if args.distinct <= 0 else min(args.distinct, n)
    t0 = time.perf_counter()
    images = [f.image for f in tqdm(sim.frames(distinct), total=distinct, desc="render", unit="frame",
                                    disable=args.no_progress, mininterval=5.0)]
    render_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    summary = write_bag(bag, looped_frames(images, sim.camera, sim.stamp, n),
                        sim.odometry(sim.stamp(n - 1) + 0.5))
    size = sum(p.stat().st_size for p in bag.rglob("*") if p.is_file())
    info = {"preset": args.preset, "mode": cfg.mode, "seed": args.seed, "distinct_frames": distinct,
            "frames": summary.frames, "odometry": summary.odometry, "camera_fps": cfg.camera.fps,
            "render_s": round(render_s, 1), "write_s": round(time.perf_counter() - t0, 1),
            "bag_mb": round(size / 2**20, 1)}
    return images, sim.camera, info


def _via_node(args: argparse.Namespace, bag: Path, model: Path, work: Path, env: dict[str, str]
              ) -> dict[str, Any]:
    """Start the node, replay ``bag`` in lockstep, sample its memory, collect diagnostics."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image

    from cropweed_ros import codec
    from cropweed_ros.ros.launcher import NodeProcess, resolve_executable
    from cropweed_ros.ros.replay import BagReplayer, header_stamp_ns, spin_for

    exe = resolve_executable("segmenter")
    print(f"starting the node: {exe.describe()}; DDS on loopback, domain {env['ROS_DOMAIN_ID']}")
    params = {"model_path": str(model.resolve()), "policy": "lockstep", "publish_overlay": False,
              "threads": args.threads, "odom_wait": float(args.odom_wait), "backend": args.backend}
    proc = NodeProcess(exe, params, env, work / "segmenter.log")
    ctx = rclpy.context.Context()
    lock = threading.Lock()
    diags: list[tuple[float, dict[str, str]]] = []
    arrivals: list[tuple[int, float]] = []  # (stamp ns, monotonic s) of each mask
    bar = tqdm(total=args.frames, desc="replay", unit="frame", disable=args.no_progress, mininterval=5.0)
    sampler: RssSampler | None = None
    samples: list[RssSample] = []
    own_rss: list[float] = []
    thread_cpu: dict[str, float] = {}
    try:
        proc.wait_ready(args.timeout)
        rss_ready = read_rss_mb(proc.proc.pid)
        rclpy.init(context=ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
        node = rclpy.create_node("cropweed_bench_node", context=ctx)
        keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)

        def on_mask(raw: bytes) -> None:  # raw CDR: no deserialising of the mask in this process
            now = time.monotonic()
            with lock:
                arrivals.append((header_stamp_ns(raw), now))
            bar.update(1)

        def on_diag(msg: Any) -> None:
            now = time.monotonic()
            for rep in codec.parse_diagnostic_array(msg):
                if rep.name.endswith("segmentation"):
                    with lock:
                        diags.append((now, dict(rep.values)))

        node.create_subscription(Image, codec.MASK_TOPIC, on_mask, keep_all, raw=True)
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, keep_all)

        def progress() -> int:
            with lock:
                return len(arrivals)

        sampler = RssSampler(proc.proc.pid, progress, 0.5).start()
        replayer = BagReplayer(node, bag, lockstep=True, keep_masks=False, timeout=args.timeout)
        own_rss.append(read_rss_mb(os.getpid()))
        cpu_before = read_thread_cpu_s(proc.proc.pid)
        stats = replayer.run()
        thread_cpu = thread_cpu_delta(cpu_before, read_thread_cpu_s(proc.proc.pid))
        own_rss.append(read_rss_mb(os.getpid()))
        spin_for(node, ctx, 1.5)  # the last /diagnostics period, for the totals
        samples = sampler.stop()
        node.destroy_node()
    finally:
        bar.close()
        if sampler is not None:
            samples = sampler.stop()
        rclpy.try_shutdown(context=ctx)
        rc = proc.stop()
    return {"executable": exe.describe(), "stats": stats, "diags": diags, "arrivals": arrivals,
            "samples": samples, "node_exit_code": rc, "thread_cpu_s": thread_cpu, "rss_ready_mb": rss_ready, "bench_rss_mb": own_rss}


def _diag_figures(diags: list[tuple[float, dict[str, str]]], warmup: int) -> dict[str, Any]:
    """Latency summaries over the diagnostics periods after warm-up in which frames were processed.

    Each period reports means over the node's last 30 frames, so these are statistics of window
    means; the run means since start-up come from the pipeline counters of the last report."""
    active: list[dict[str, str]] = []
    last = -1
    for _, d in diags:
        done = int(d.get("frames processed", "0"))
        if done > last and done >= warmup:
            active.append(d)
        last = max(last, done)
    out: dict[str, Any] = {"periods": len(active)}
    for name, key in DIAG_KEYS.items():
        out[name] = summarise([float(d[key]) for d in active if key in d])
    final = diags[-1][1] if diags else {}
    out["final"] = final
    return out


def _fmt(s: LatencySummary) -> str:
    return f"{s.mean:8.1f} {s.median:8.1f} {s.p95:8.1f}"


def main(argv: list[str] | None = None) -> int:
    args = _args(argv)
    work = args.work or Path(tempfile.mkdtemp(prefix="bench_node_"))
    work.mkdir(parents=True, exist_ok=True)
    # every process that starts rclpy: DDS on loopback, a domain of its own (the node gets the same env)
    from cropweed_ros.ros.launcher import loopback_env
    env = loopback_env(domain_id=100 + os.getpid() % 100)
    os.environ.update({k: env[k] for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID")})
    if "FASTRTPS_DEFAULT_PROFILES_FILE" in env:
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = env["FASTRTPS_DEFAULT_PROFILES_FILE"]
    threads = configure_threads(args.threads)
    load_before = os.getloadavg()
    t_start = time.perf_counter()
    try:
        model, model_kind = _model(args, work)
        meta = read_metadata(model)
        bag = work / "drive"
        if bag.exists():
            shutil.rmtree(bag)
        print(f"[1/4] {args.frames}-frame {args.preset} drive at {args.width}x{args.height} -> {bag}")
        images, camera, drive = _write_drive(args, bag)
        print(f"      {drive['distinct_frames']} distinct frames rendered in {drive['render_s']} s, bag "
              f"{drive['bag_mb']} MB written in {drive['write_s']} s")

        # the model alone, as the node runs it: the same backend, threads and resize
        runner = ModelRunner.from_artifact(model, expect_channels=4, options=InferenceOptions(backend=args.backend))
        w, h = model_input_size(camera, SegmenterParams().camera_height, meta)
        resized = [resize_area(im, w, h) for im in images]
        half = max(1, args.model_frames // 2)
        print(f"[2/4] model alone before the replay: {half} steps at {w}x{h}")
        model_before = runner_step_ms(runner, resized, half)

        print(f"[3/4] node over DDS, lockstep, {args.frames} frames")
        res = _via_node(args, bag, model, work, env)

        print(f"[4/4] model alone after the replay: {half} steps, and `cropweed bench` at {w}x{h}")
        model_after = runner_step_ms(runner, resized, half)
        bench = measure(SequentialFCN(meta.network), w, h, 20)
    except (CropweedError, AssertionError) as err:
        print(f"bench_node: {err}", file=sys.stderr)
        return 1
    finally:
        if not args.keep and args.work is None:
            shutil.rmtree(work, ignore_errors=True)
    wall = time.perf_counter() - t_start

    stats = res["stats"]
    diag = _diag_figures(res["diags"], args.warmup)
    final = diag["final"]
    model_alone = summarise(model_before + model_after)
    arr = sorted(t for _, t in res["arrivals"])
    cycle = summarise(list(np.diff(arr[args.warmup:]) * 1e3)) if len(arr) > args.warmup + 1 else summarise([])
    mem = memory_trend(res["samples"], args.warmup, args.tolerance)
    e2e, node_model, pipe = diag["e2e"], diag["model"], diag["pipeline"]
    overhead = e2e.mean / model_alone.mean if model_alone.mean else math.nan
    load_after = os.getloadavg()
    replay_rate = stats.masks / stats.seconds if stats.seconds else 0.0

    print("")
    print(f"bench_node: {stats.masks}/{args.frames} masks, {stats.timeouts} timeouts, replay {stats.seconds:.1f} s "
          f"({replay_rate:.2f} frames/s), node exit code {res['node_exit_code']}")
    print(f"  model {model.name} ({model_kind}), input {w}x{h} from {args.width}x{args.height}, {threads} "
          f"thread(s), load average {load_before[0]:.1f} -> {load_after[0]:.1f} on {os.cpu_count()} CPU(s): "
          f"{cpu_model()}")
    print(f"  {'latency (ms), after warm-up':<42} {'mean':>8} {'median':>8} {'p95':>8}")
    print(f"  {'model alone (this process, per step)':<42} {_fmt(model_alone)}")
    print(f"  {'model in the node (diagnostics windows)':<42} {_fmt(node_model)}")
    print(f"  {'pipeline in the node (diagnostics windows)':<42} {_fmt(pipe)}")
    print(f"  {'end-to-end in the node (diagnostics windows)':<42} {_fmt(e2e)}")
    print(f"  {'lockstep cycle (mask to mask, per frame)':<42} {_fmt(cycle)}")
    if diag["queue"].n:
        print(f"  {'arrival to processing (queue wait, node)':<42} {_fmt(diag['queue'])}")
    print(f"  node rate (diagnostics): mean {diag['rate'].mean:.2f} Hz; run means since start: model "
          f"{final.get('pipeline.mean_model_ms', 'n/a')} ms, pipeline {final.get('pipeline.mean_total_ms', 'n/a')} ms")
    print(f"  `cropweed bench` cached at {w}x{h} ({bench['path']} path, random weights, no softmax): "
          f"{bench['cached_ms']:.1f} ms")
    print(f"  overhead end-to-end / model alone: {overhead:.3f} (target <= {TARGET_OVERHEAD:.2f}: "
          f"{'met' if overhead <= TARGET_OVERHEAD else 'NOT met'}); node model / model alone "
          f"{node_model.mean / model_alone.mean:.3f}")
    breakdown = {"model_slowdown_in_node": node_model.mean - model_alone.mean,
                 "resize_targets": pipe.mean - node_model.mean, "node_plumbing": e2e.mean - pipe.mean}
    print("  overhead breakdown (ms of the means): model slower in the node "
          f"{breakdown['model_slowdown_in_node']:+.1f}, resize + upscale + targets "
          f"{breakdown['resize_targets']:+.1f}, queue + odometry wait + publish {breakdown['node_plumbing']:+.1f}")
    per_frame = {k: v * 1e3 / max(stats.masks, 1) for k, v in res["thread_cpu_s"].items()}
    print("  node CPU per frame over the replay, by thread (ms): " + ", ".join(
        f"{k} {v:.1f}" for k, v in list(per_frame.items())[:6]))
    m = mem.as_dict()
    print(f"  node RSS: ready {res['rss_ready_mb']:.1f} MB, after {args.warmup} frames {m['rss_warm_mb']} MB, "
          f"end {m['rss_end_mb']} MB, max {m['rss_max_mb']} MB, slope {m['slope_mb_per_1000_frames']} MB/1000 "
          f"frames, growth {mem.growth:+.2%}: {m['verdict']} (tolerance {args.tolerance:.0%})")
    print(f"  frames processed {final.get('frames processed', 'n/a')}, dropped {final.get('frames dropped', 'n/a')}, "
          f"errors {final.get('errors', 'n/a')}; total wall time {wall:.0f} s")

    if args.json:
        doc = {
            "command": " ".join([Path(sys.argv[0]).name, *(sys.argv[1:] if argv is None else argv)]),
            "frames": args.frames, "masks": stats.masks, "timeouts": stats.timeouts,
            "replay_seconds": round(stats.seconds, 2), "wall_seconds": round(wall, 1),
            "replay_rate_hz": round(replay_rate, 3), "node_rate_hz": diag["rate"].as_dict(),
            "latency_ms": {"model_alone": model_alone.as_dict(),
                           "model_alone_before": summarise(model_before).as_dict(),
                           "model_alone_after": summarise(model_after).as_dict(),
                           "node_model": node_model.as_dict(), "node_pipeline": pipe.as_dict(),
                           "node_end_to_end": e2e.as_dict(), "lockstep_cycle": cycle.as_dict(),
                           "node_queue_wait": diag["queue"].as_dict(),
                           "cropweed_bench_cached": round(bench["cached_ms"], 3),
                           "node_run_mean_model": final.get("pipeline.mean_model_ms"),
                           "node_run_mean_pipeline": final.get("pipeline.mean_total_ms"),
                           "node_run_max_pipeline": final.get("pipeline.max_total_ms")},
            "overhead_e2e_over_model": round(overhead, 4), "overhead_target": TARGET_OVERHEAD,
            "overhead_met": bool(overhead <= TARGET_OVERHEAD),
            "node_model_over_model_alone": round(node_model.mean / model_alone.mean, 4),
            "overhead_breakdown_ms": {k: round(v, 2) for k, v in breakdown.items()},
            "node_cpu_ms_per_frame_by_thread": {k: round(v, 2) for k, v in per_frame.items()},
            "memory": {**m, "rss_ready_mb": round(res["rss_ready_mb"], 1),
                       "series": [[round(s.seconds, 2), s.frames, round(s.rss_mb, 1)] for s in res["samples"]]},
            "bench_process_rss_mb": [round(v, 1) for v in res["bench_rss_mb"]],
            "diagnostics_periods": diag["periods"], "diagnostics_final": final,
            "node": {"executable": res["executable"], "exit_code": res["node_exit_code"],
                     "params": {"policy": "lockstep", "publish_overlay": False, "threads": args.threads,
                                "odom_wait": args.odom_wait, "backend": args.backend}},
            "model": {"path": str(model), "kind": model_kind, "input": f"{w}x{h}",
                      "ground_resolution_m": meta.ground_resolution_m, "seq_len": runner.seq_len,
                      "options": runner.options.name},
            "drive": drive, "camera": f"{args.width}x{args.height}",
            "host": {"cpu_count": os.cpu_count(), "load_before": [round(v, 2) for v in load_before],
                     "load_after": [round(v, 2) for v in load_after], "torch": torch.__version__,
                     "threads": threads, "python": platform.python_version(), "machine": platform.machine(), "cpu": cpu_model()},
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=2, default=str) + "\n")
        print(f"wrote {args.json}")
    return 0 if stats.masks == args.frames and stats.timeouts == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
