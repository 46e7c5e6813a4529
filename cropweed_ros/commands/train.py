"""``cropweed train``: train a model from a YAML config (single process, or one rank under torchrun).

    cropweed train --config config/train_bonn2016.yaml --out runs/bonn2016
    cropweed train --config config/train_bonn2016_baseline.yaml --data my_images/ --mm-per-px 1.0 \
        --in-channels 3 --out runs/mine
    torchrun --nproc-per-node 4 -m cropweed_ros.commands.train --config CFG.yaml --out RUN

``--data``, ``--mm-per-px``, ``--val-fraction``, ``--in-channels`` and ``--classes`` override
``data.source`` (``dataset``) / ``data.path``, ``data.mm_per_px``, ``data.val_fraction``,
``network.in_channels`` and ``data.classes`` of the config: a labelled folder of one's own (single RGB images without a
calibration included, see :class:`~cropweed_ros.data.dataset.LabelledDataset`) trains without
editing a config. ``--folds K`` cross-validates the recipe on such a folder (:func:`cross_validate`).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import strictjson
from ..errors import ConfigError
from ..train.config import (
    TrainConfig,
    add_tuning_arguments,
    cli_overrides,
    config_with_overrides,
    load_train_config,
)

if TYPE_CHECKING:
    from ..train.loop import TrainResult

__all__ = ["add_arguments", "data_overrides", "run", "main", "FoldScore", "cross_validate", "cross_validation_summary"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, help="training config YAML (see config/train_*.yaml)")
    p.add_argument("--out", required=True, help="run folder (checkpoints, log.csv, model.pt)")
    p.add_argument("--resume", action="store_true", help="continue from RUN/last.ckpt")
    p.add_argument("--epochs", type=int, help="override the config's epochs")
    p.add_argument("--steps-per-epoch", type=int, help="override the config's steps per epoch")
    p.add_argument("--device", help="override the config's device (auto, cpu, cuda, cuda:N)")
    add_tuning_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--data", metavar="PATH", help="train on this labelled dataset folder (data.source: dataset)")
    p.add_argument("--mm-per-px", type=float,
                   help="ground resolution of the dataset's images in mm per pixel (needed without a "
                        "calibration file; overrides one)")
    p.add_argument("--val-fraction", type=float, help="hold out this fraction of the dataset for validation")
    p.add_argument("--classes", metavar="MAP",
                   help="what the masks' values mean (data.classes): class indices in any order, e.g. "
                        "0:soil,1:weed,2:crop, or colours, e.g. #000000:soil,#00ff00:crop,#ff0000:weed")
    p.add_argument("--folds", type=int, metavar="K",
                   help="k-fold cross-validation of the recipe on a dataset folder: train K models, each "
                        "validated on another seeded random K-th of the images (OUT/fold_1 ... fold_K), and "
                        "print their validation scores with mean and spread (OUT/cross_validation.json)")
    p.add_argument("--in-channels", type=int, choices=(1, 3, 4),
                   help="network input channels: 4 R,G,B,NIR; 3 RGB only (a folder without NIR images)")


def data_overrides(args: argparse.Namespace) -> dict[str, object]:
    """Dotted overrides from ``--data``, ``--mm-per-px``, ``--val-fraction``, ``--in-channels`` and
    ``--classes``."""
    overrides: dict[str, object] = {}
    if getattr(args, "data", None):
        overrides["data.source"] = "dataset"
        overrides["data.path"] = args.data
    for opt, key in (("mm_per_px", "data.mm_per_px"), ("val_fraction", "data.val_fraction"),
                     ("in_channels", "network.in_channels"), ("classes", "data.classes")):
        value = getattr(args, opt, None)
        if value is not None:
            overrides[key] = value
    return overrides


def best_summary(res: TrainResult) -> str:
    """'best val avg F1 X %', or under ``select: avg_f1_intra`` the score with its two parts."""
    from ..train.loop import pct
    if not math.isfinite(res.best_val_f1):
        return "no validation score: the last weights exported"
    if res.select == "avg_f1_intra":
        return (f"best val score {pct(res.best_val_f1)} (mean of avg F1 {pct(res.best_val_avg_f1)} and "
                f"intra-row weed recall {pct(res.best_val_intra_recall)})")
    return f"best val avg F1 {pct(res.best_val_f1)}"


@dataclass(frozen=True)
class FoldScore:
    """One fold's validation avg F1: of the exported (best) epoch, chosen on this same fold, and of
    the last epoch, which no choice has seen (the fairer estimate of the recipe)."""

    fold: int
    images: int
    best: float
    last: float


def cross_validate(cfg: TrainConfig, out: Path, folds: int, resume: bool = False) -> list[FoldScore]:
    """Train ``cfg`` once per fold into ``out/fold_I``; each run's validation is its fold."""
    from ..train.loop import train
    if cfg.data.source != "dataset":
        raise ConfigError("--folds cross-validates a labelled dataset folder (--data PATH or data.source: dataset)")
    scores = []
    for k in range(folds):
        print(f"== fold {k + 1} of {folds}", flush=True)
        fold_cfg = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, folds=folds, fold=k))
        res = train(fold_cfg, out / f"fold_{k + 1}", resume=resume)
        last = res.final_val.get("avg_f1")
        n_val = int(res.final_val.get("n_images") or 0)
        scores.append(FoldScore(k + 1, n_val, res.best_val_f1,
                                math.nan if last is None else float(last)))
    return scores


def cross_validation_summary(scores: list[FoldScore]) -> tuple[list[str], dict[str, Any]]:
    """Printed lines and the JSON of the fold scores: each fold, their mean and standard deviation."""
    from ..train.loop import pct

    def stats(vals: list[float]) -> tuple[float, float]:
        v = np.array([x for x in vals if math.isfinite(x)], dtype=np.float64)
        if v.size == 0:
            return math.nan, math.nan
        return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0

    lines = ["cross-validation, validation avg F1 per fold (best: the exported epoch, chosen on that fold; "
             "last: the last epoch)"]
    lines += [f"  fold {s.fold}: {s.images} images, best {pct(s.best)}, last {pct(s.last)}" for s in scores]
    out: dict[str, Any] = {"folds": [dataclasses.asdict(s) for s in scores]}
    for key in ("best", "last"):
        mean, sd = stats([getattr(s, key) for s in scores])
        out[key] = {"mean": mean, "sd": sd}
        sd_txt = "n/a" if not math.isfinite(sd) else f"{100 * sd:.1f}"
        lines.append(f"  {key}: mean {pct(mean)}, standard deviation {sd_txt} points over {len(scores)} folds")
    return lines, out


def run(args: argparse.Namespace) -> int:
    from ..train.loop import train
    cfg = load_train_config(args.config)
    overrides = {**cli_overrides(args), **data_overrides(args)}
    if overrides:
        cfg = config_with_overrides(cfg, overrides)
    if getattr(args, "folds", None) is not None:
        out = Path(args.out)
        lines, summary = cross_validation_summary(cross_validate(cfg, out, args.folds, resume=args.resume))
        print("\n".join(lines))
        out.mkdir(parents=True, exist_ok=True)
        (out / "cross_validation.json").write_text(strictjson.dumps(summary, indent=2) + "\n")
        print(f"wrote {out / 'cross_validation.json'}")
        return 0
    res = train(cfg, args.out, resume=args.resume)
    if res.world_size > 1:
        print(f"rank {res.rank}/{res.world_size}: {res.steps} steps done", file=sys.stderr)
    if res.model_path is not None:
        print(f"trained {res.epochs} epochs / {res.steps} steps in {res.wall_s:.0f} s "
              f"(world size {res.world_size}); {best_summary(res)}; wrote {res.model_path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point for ``python -m cropweed_ros.commands.train`` (e.g. under torchrun)."""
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
