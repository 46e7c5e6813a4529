"""``cropweed bench`` on the command line: its options, without torch (``--help`` stays fast);
the measuring is :mod:`.bench`."""
from __future__ import annotations

import argparse

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sizes", default="512x384,256x192", help="comma-separated WxH input sizes")
    p.add_argument("--threads", default="1,2",
                   help="comma-separated torch intra-op thread counts, timed side by side (counts above the "
                        "machine's CPUs are left out); the first one times --paths and the training step")
    p.add_argument("--repeats", type=int, default=5, help="timed runs per measurement (median)")
    p.add_argument("--baseline", action="store_true", help="also time the single-image baseline")
    p.add_argument("--json", help="write the figures to this JSON file")
    p.add_argument("--paths", action="store_true",
                   help="also compare inference paths (fp32/bf16, channels_last, TorchScript) on a model")
    p.add_argument("--model", help="artifact for --paths and the training step (default: the shipped model)")
    p.add_argument("--train-steps", type=int, default=4,
                   help="timed training steps per variant and round (0: no training-step figure)")
    p.add_argument("--train-size",
                   help="WxH of the training step (default: the model's input size, as it was trained)")
    p.add_argument("--train-batch", type=int, default=2, help="sequences per training batch")
    p.add_argument("--arch", choices=("reference", "model"), default="reference",
                   help="network of the naive/cached and roofline tables (random weights): reference = the "
                        "default NetworkConfig(), the paper-size network of docs/performance.md; model = the "
                        "--model artifact's network")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from .bench import run as bench_run
    return bench_run(args)
