"""``cropweed train``: train a model from a YAML config (single process, or one rank under torchrun).

    cropweed train --config config/train_bonn2016.yaml --out runs/bonn2016
    torchrun --nproc-per-node 4 -m cropweed_ros.train.commands --config CFG.yaml --out RUN
"""
from __future__ import annotations

import argparse
import math
import sys

from .config import cli_overrides, config_with_overrides, load_train_config

__all__ = ["add_arguments", "run", "main"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, help="training config YAML (see config/train_*.yaml)")
    p.add_argument("--out", required=True, help="run folder (checkpoints, log.csv, model.pt)")
    p.add_argument("--resume", action="store_true", help="continue from RUN/last.ckpt")
    p.add_argument("--epochs", type=int, help="override the config's epochs")
    p.add_argument("--steps-per-epoch", type=int, help="override the config's steps per epoch")
    p.add_argument("--device", help="override the config's device (auto, cpu, cuda, cuda:N)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from .loop import train
    cfg = load_train_config(args.config)
    overrides = cli_overrides(args)
    if overrides:
        cfg = config_with_overrides(cfg, overrides)
    res = train(cfg, args.out, resume=args.resume)
    if res.world_size > 1:
        print(f"rank {res.rank}/{res.world_size}: {res.steps} steps done", file=sys.stderr)
    if res.model_path is not None:
        f1 = res.best_val_f1
        shown = "n/a" if math.isinf(f1) or math.isnan(f1) else f"{100 * f1:.1f} %"
        print(f"trained {res.epochs} epochs / {res.steps} steps in {res.wall_s:.0f} s "
              f"(world size {res.world_size}); best val avg F1 {shown}; wrote {res.model_path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point for ``python -m cropweed_ros.train.commands`` (e.g. under torchrun)."""
    from ..errors import CropweedError
    parser = argparse.ArgumentParser(prog="cropweed train")
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except CropweedError as err:
        print(f"cropweed train: error: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
