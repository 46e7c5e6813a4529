"""``cropweed fieldtest``: drive the simulator, stamp the weeds the model finds, score by the true field.

Default (offline): the node's pipeline (``pipeline.lockstep``) and the stamper's
:class:`~cropweed_ros.actuator.scheduler.Scheduler` in-process, targets reaching the scheduler
``--latency`` seconds after their image. ``--via-node``: the drive is written to a bag and replayed
over DDS (lockstep) through real ``segmenter`` and ``stamper`` processes; the triggers they publish
are scored the same way. ``--oracle``: the true weed positions as targets (scores the actuator
alone: every targeted weed should be destroyed). Prints the table, writes a picture per preset and
``fieldtest.json`` to ``--out``.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

from tqdm import tqdm

from ..actuator.fieldscore import (
    DriveData,
    FieldScore,
    Stamp,
    drive_for,
    format_table,
    oracle_batches,
    pipeline_batches,
    plot_drive,
    run_schedule,
    score_drive,
)
from ..actuator.scheduler import Scheduler, SchedulerConfig, Trigger
from ..errors import ConfigError, CropweedError, ModelLoadError
from ..sim.config import PRESETS, preset

__all__ = ["add_arguments", "run", "scheduler_config_from_args", "field_test"]

_TOOL_ARGS = ("tool_offset_x", "tool_offset_y", "tool_radius", "tool_reach", "actuation_delay")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", nargs="+", choices=sorted(PRESETS), default=["stuttgart"],
                        help="simulator preset(s); one row of the table each")
    parser.add_argument("--model", type=Path, default=None,
                        help="model artifact (default: the shipped model)")
    parser.add_argument("--oracle", action="store_true", help="true weed positions as targets (no model)")
    parser.add_argument("--via-node", action="store_true",
                        help="run real segmenter + stamper processes over DDS on a replayed bag")
    parser.add_argument("--frames", type=int, default=40, help="camera frames per drive")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the simulated fields")
    parser.add_argument("--mode", choices=("realistic", "arrangement"), default="realistic",
                        help="realistic fields, or binary blobs (arrangement only)")
    parser.add_argument("--width", type=int, help="rendered image width (default 512)")
    parser.add_argument("--height", type=int, help="rendered image height (default 384)")
    parser.add_argument("--out", type=Path, default=Path("fieldtest"), help="folder for the pictures + JSON")
    parser.add_argument("--latency", type=float, default=0.1,
                        help="offline: seconds from an image's stamp until its targets reach the scheduler")
    defaults = SchedulerConfig()
    for name in _TOOL_ARGS:
        parser.add_argument("--" + name.replace("_", "-"), type=float, default=getattr(defaults, name),
                            help=f"scheduler {name} (default {getattr(defaults, name)})")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def scheduler_config_from_args(args: argparse.Namespace, camera_x: float = 0.0, camera_y: float = 0.0
                               ) -> SchedulerConfig:
    return SchedulerConfig(camera_x=camera_x, camera_y=camera_y,
                           **{name: float(getattr(args, name)) for name in _TOOL_ARGS})


def _model_path(args: argparse.Namespace) -> Path:
    if args.model is not None:
        return Path(args.model)
    from ..model import default_model_path

    try:
        return default_model_path()
    except OSError as err:  # ament_index_python without AMENT_PREFIX_PATH
        raise ModelLoadError(f"shipped model not found ({err}); pass --model") from err


def field_test(name: str, sim: Any, n_frames: int, cfg: SchedulerConfig, *, model: Path | None,
               latency: float = 0.1, via_node: bool = False, workdir: Path | None = None,
               progress: bool = False, logs: Path | None = None, node_timeout: float = 120.0
               ) -> tuple[FieldScore, list[Stamp], DriveData]:
    """One scored drive of ``sim``: oracle targets when ``model`` is None, else the model's.

    ``logs``: with ``via_node``, where the two nodes' logs are kept (the bag's folder is removed)."""
    drive = drive_for(sim, n_frames, cfg)
    bar = tqdm(total=n_frames, unit="frame", desc=name, disable=not progress)

    def frames() -> Any:
        for f in sim.frames(n_frames):
            yield f
            bar.update()

    try:
        counters: dict[str, int] = {}
        if via_node:
            if model is None:
                raise ConfigError("--via-node needs a model (not --oracle)")
            from ..bags.rosbag_io import write_bag
            from ..ros.stamper import run_nodes_on_bag

            with tempfile.TemporaryDirectory(prefix="cropweed_fieldtest_", dir=workdir) as tmp:
                bag = Path(tmp) / "drive"
                write_bag(bag, frames(), drive.odometry)
                try:
                    triggers, counters = run_nodes_on_bag(bag, model, cfg, Path(tmp), mount=sim.mount,
                                                          timeout=node_timeout)
                except CropweedError as err:
                    if logs is None:
                        raise
                    raise type(err)(str(err).replace(str(tmp), str(logs))) from err
                finally:  # the node logs outlive the temporary folder (the error message points to them)
                    if logs is not None:
                        logs.mkdir(parents=True, exist_ok=True)
                        for log in ("segmenter.log", "stamper.log"):
                            if (Path(tmp) / log).is_file():
                                shutil.copyfile(Path(tmp) / log, logs / log)
        else:
            scheduler = Scheduler(cfg)
            if model is None:
                batches = oracle_batches(drive, latency, tool_radius=cfg.tool_radius)
            else:
                from ..model.inference import ModelRunner
                from ..pipeline import Pipeline, PipelineConfig

                pipe = Pipeline(ModelRunner.from_artifact(model, expect_channels=4),
                                PipelineConfig(mount=sim.mount))
                batches = list(pipeline_batches(frames(), drive.odometry, pipe, latency))
            triggers = run_schedule(batches, drive.odometry, scheduler)
            counters = scheduler.counters.as_dict()
    finally:
        bar.close()
    score, stamps = score_drive(name, _sorted(triggers), drive, cfg, counters)
    return score, stamps, drive


def _sorted(triggers: list[Trigger]) -> list[Trigger]:
    return sorted(triggers, key=lambda t: (t.fire_time, t.id))


def run(args: argparse.Namespace) -> int:
    from ..sim.simulator import Simulator

    if args.frames < 1:
        raise ConfigError(f"--frames must be >= 1, got {args.frames}")
    if args.latency < 0:
        raise ConfigError(f"--latency must be >= 0, got {args.latency}")
    model = None if args.oracle else _model_path(args)
    if model is not None and not model.is_file():
        raise ModelLoadError(f"{model}: no such model file")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    scores: list[FieldScore] = []
    for name in args.preset:
        overrides = {k: v for k, v in (("camera.width", args.width), ("camera.height", args.height))
                     if v is not None}
        sim = Simulator(preset(name, args.mode).with_overrides(**overrides), args.seed)
        cfg = scheduler_config_from_args(args, sim.mount.x, sim.mount.y)
        score, stamps, drive = field_test(name, sim, args.frames, cfg, model=model, latency=args.latency,
                                          via_node=args.via_node, progress=not args.no_progress,
                                          logs=out / f"logs_{name}" if args.via_node else None)
        picture = plot_drive(score, stamps, drive, cfg, out / f"fieldtest_{name}.png")
        print(f"{name}: picture {picture}")
        scores.append(score)
    print(format_table(scores))
    report = {"model": str(model) if model else "oracle", "via_node": args.via_node, "frames": args.frames,
              "seed": args.seed, "mode": args.mode, "latency": args.latency,
              "scheduler": dataclasses.asdict(scheduler_config_from_args(args)),
              "scores": [s.to_dict() for s in scores]}
    (out / "fieldtest.json").write_text(json.dumps(report, indent=2))
    print(f"wrote {out / 'fieldtest.json'}")
    return 0
