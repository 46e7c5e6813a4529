"""``cropweed simulate``: generate a synthetic field drive as a dataset folder or a ROS 2 bag."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from tqdm import tqdm

from ..config import to_dict
from ..errors import ConfigError
from ..sim.config import PRESETS, SimConfig, load_sim_config, preset
from ..sim.dataset import write_dataset
from ..sim.simulator import Simulator

__all__ = ["add_arguments", "run", "config_from_args"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mode", choices=("realistic", "arrangement"), default="realistic",
                        help="realistic fields, or binary blobs whose only cue is the row arrangement")
    parser.add_argument("--preset", choices=sorted(PRESETS), default="bonn2016", help="field look and layout")
    parser.add_argument("--config", type=Path, help="SimConfig YAML (replaces --preset/--mode)")
    parser.add_argument("--frames", type=int, default=100, help="number of camera frames")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the field and the drive")
    parser.add_argument("--out", type=Path, required=True, help="output folder (dataset or bag directory)")
    parser.add_argument("--format", choices=("dataset", "mcap", "sqlite3"), default="dataset",
                        help="a labelled dataset folder, or a ROS 2 bag (MCAP or sqlite3 storage)")
    parser.add_argument("--width", type=int, help="output image width (default 512)")
    parser.add_argument("--height", type=int, help="output image height (default 384)")
    parser.add_argument("--speed", type=float, help="robot speed [m/s]")
    parser.add_argument("--fps", type=float, help="camera frame rate [Hz]")
    parser.add_argument("--odom-rate", type=float, help="odometry rate [Hz]")
    parser.add_argument("--odom-noise", type=float, help="relative twist noise of the odometry")
    parser.add_argument("--odom-drift", type=float, help="odometry distance scale error")
    parser.add_argument("--separate-channels", action="store_true",
                        help="bags: also write rgb8 + mono8 NIR topics")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def config_from_args(args: argparse.Namespace) -> SimConfig:
    cfg = load_sim_config(args.config) if args.config else preset(args.preset, args.mode)
    overrides: dict[str, Any] = {}
    for name, key in (("width", "camera.width"), ("height", "camera.height"), ("speed", "robot.speed"),
                      ("fps", "camera.fps"), ("odom_rate", "robot.odom_rate"),
                      ("odom_noise", "robot.odom_noise"), ("odom_drift", "robot.odom_drift")):
        value = getattr(args, name)
        if value is not None:
            overrides[key] = value
    return cfg.with_overrides(**overrides)


def run(args: argparse.Namespace) -> int:
    if args.frames < 1:
        raise ConfigError(f"--frames must be >= 1, got {args.frames}")
    cfg = config_from_args(args)
    sim = Simulator(cfg, args.seed)
    n = args.frames
    last = sim.stamp(n - 1)
    odometry = sim.odometry(last + 0.5)
    bar = tqdm(total=n, unit="frame", desc="simulate", disable=args.no_progress)

    def frames() -> Any:
        for f in sim.frames(n):
            yield f
            bar.update()

    from ..atomic import staged_output
    try:
        # written beside OUT and renamed at the end: Ctrl-C or a crash never leave a complete-looking OUT
        with staged_output(args.out, error=ConfigError) as tmp:
            if args.format == "dataset":
                def plants() -> Any:  # evaluated after the frames, when the field is generated
                    yield from sim.plants_until(sim.true_pose(last).x + 1.0)

                summary = write_dataset(tmp, frames(), odometry, plants=plants(),
                                        metadata={"seed": args.seed, "config": to_dict(cfg)})
                line = (f"wrote {summary.frames} frames, {summary.odometry} odometry samples and "
                        f"{summary.plants} plants to {args.out}")
            else:
                from ..bags.rosbag_io import write_bag
                bag = write_bag(tmp, frames(), odometry, storage=args.format,
                                separate_channels=args.separate_channels)
                line = (f"wrote {bag.frames} frames and {bag.odometry} odometry messages to {args.out} "
                        f"({bag.storage}): " + ", ".join(f"{t} {c}" for t, c in bag.counts))
    finally:
        bar.close()
    print(line)
    return 0
