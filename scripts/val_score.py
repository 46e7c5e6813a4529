"""Validation avg F1 of model artifacts on a training config's validation set.

    python scripts/val_score.py --config config/train_arrangement.yaml models/cropweed_arrangement_seq.pt

The figure a training run logs every epoch (``log.csv``: ``val_avg_f1``), for a fixed model: the
same sequences (``data.val_seed``, ``data.val_sequences``), the same full recomputation and the
same object-wise metric. Curves of runs validated on one set compare with a fixed model only on
that set (``compare_curves.py --ref``); a model validated on another set scores differently.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cropweed_ros.config import load_yaml  # noqa: E402
from cropweed_ros.errors import CropweedError  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("models", nargs="+", help="model artifacts (.pt)")
    p.add_argument("--config", required=True, help="training config YAML whose validation set is used")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    a = p.parse_args(argv)
    import torch

    from cropweed_ros.model.inference import InferenceOptions, ModelRunner
    from cropweed_ros.train.config import TrainConfig
    from cropweed_ros.train.data import TrainStream
    from cropweed_ros.train.loop import evaluate_samples
    torch.set_num_threads(a.threads)
    try:
        cfg = load_yaml(TrainConfig, a.config)
        stream = TrainStream(cfg)
        val = stream.validation()
        for path in a.models:
            runner = ModelRunner.from_artifact(path, options=InferenceOptions(backend="eager"))
            res = evaluate_samples(runner.module.net, val, stream.m_per_px)
            print(f"{path}: validation avg F1 {res.avg_f1:.4f} ({len(val)} sequences of {a.config}, "
                  f"val_seed {cfg.data.val_seed})", flush=True)
    except CropweedError as err:
        print(f"val_score: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
