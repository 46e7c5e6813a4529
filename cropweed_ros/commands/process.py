"""``cropweed process``: run the node's pipeline offline over bags and write its outputs to new bags.

Each bag goes through :func:`~cropweed_ros.bags.process.process_bag` (the node's pipeline, fed as in
``lockstep`` replay; its docstring says how). Several bags (or a folder of bags) run in parallel
worker processes (``--jobs``); OUT is then a folder with one output bag per input, staged in a hidden
folder and renamed at the end. Under ``torchrun`` each rank takes ``bags[RANK::WORLD_SIZE]`` (and
``--device cuda`` means ``cuda:LOCAL_RANK``). See docs/processing.md.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from tqdm import tqdm

from .. import strictjson
from ..atomic import clean_stale, staging_dir
from ..bags.process import BagReport, ProcessOptions, find_bags, merge_metrics, process_bag
from ..config import from_dict, load_yaml
from ..errors import BagError, ConfigError
from ..eval.metric import MetricResult, format_table
from ..pipeline import PipelineConfig
from ..pipeline.feeder import DEFAULT_MAX_IMAGE_PIXELS
from ..types import CameraMount

__all__ = ["add_arguments", "run"]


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
        from ..bags.report import write_process_page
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
