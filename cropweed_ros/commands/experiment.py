"""``cropweed experiment``: the paper's experiments on simulated data, one command each.

Each trains the three variants of :mod:`cropweed_ros.train.experiments` (its recipes), evaluates
them on the experiment's simulated test sets and writes results.json/.md beside the paper's
numbers. Every number this writes is on SYNTHETIC data and is labelled so. Runs are resumable:
``--resume`` continues each model from its ``last.ckpt``.
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..train.config import add_tuning_arguments, cli_overrides, config_with_overrides
from ..train.experiments import (
    EVAL_SEED,
    EVAL_SEQUENCES,
    EXPERIMENTS,
    PAPER,
    QUICK_EVAL_SEQUENCES,
    VARIANTS,
    markdown_table,
    recipe,
)

__all__ = ["run_experiment", "split_init_from", "add_arguments", "run"]


def run_experiment(experiment: str, out_dir: str | Path, *, quick: bool = False, resume: bool = False,
                   overrides: dict[str, object] | None = None, sequences: int | None = None,
                   log: Any = None, variants: tuple[str, ...] = VARIANTS,
                   variant_overrides: dict[str, dict[str, object]] | None = None) -> dict[str, Any]:
    """Train the variants (default all three), evaluate them on the experiment's test sets, write
    results.json/.md. Training one variant per process (``variants``) lets two run side by side;
    a later run with ``resume`` over all of them finds them trained and only evaluates.
    ``variant_overrides``: more overrides for one variant (e.g. its ``init_from``)."""
    from ..model.inference import ModelRunner
    from ..train.loop import train
    from .evaluate import DataSpec, evaluate
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n_eval = sequences or (QUICK_EVAL_SEQUENCES if quick else EVAL_SEQUENCES)
    say = log or (lambda _msg: None)
    runs: dict[str, Any] = {}
    results: dict[str, dict[str, dict[str, Any]]] = {t: {} for t in EXPERIMENTS[experiment]}
    t0 = time.perf_counter()
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown or not variants:
        raise ConfigError(f"unknown variant(s) {unknown}; known: {list(VARIANTS)}")
    for variant in variants:
        cfg = recipe(experiment, variant, quick)
        mine = {**(overrides or {}), **(variant_overrides or {}).get(variant, {})}
        if mine:
            cfg = config_with_overrides(cfg, mine)
        run_dir = out / variant
        say(f"[{experiment}] training {variant} -> {run_dir}")
        res = train(cfg, run_dir, resume=resume and (run_dir / "last.ckpt").is_file())
        assert res.model_path is not None
        runs[variant] = {"model": str(res.model_path), "epochs": res.epochs, "steps": res.steps,
                         "wall_s": round(res.wall_s, 1), "config": cfg.to_dict()}
        runner = ModelRunner.from_artifact(res.model_path)
        for test in EXPERIMENTS[experiment]:
            ev = evaluate(runner, DataSpec("sim", name=test, count=n_eval, seed=EVAL_SEED))
            say(f"[{experiment}] {variant} on {ev.data}: avg F1 {_pct(ev.result.avg_f1)} "
                f"({ev.n_sequences} sequences)")
            results[test][variant] = {**ev.result.to_dict(), "data": ev.data, "n_sequences": ev.n_sequences}
    suffix = "" if tuple(variants) == VARIANTS else "_" + "_".join(variants)
    curves = _learning_curves(out, experiment, variants, suffix)
    table = markdown_table(experiment, results)
    summary = {"experiment": experiment, "synthetic": True, "quick": quick,
               "note": "All results of this run are on SYNTHETIC (simulated) data.",
               "paper": {t: PAPER.get(t, {}) for t in EXPERIMENTS[experiment]},
               "runs": runs, "results": results, "learning_curves": curves,
               "wall_s": round(time.perf_counter() - t0, 1)}
    name = f"results{suffix}"
    (out / f"{name}.json").write_text(json.dumps(summary, indent=2) + "\n")
    md = (f"# Experiment: {experiment} (SYNTHETIC data)\n\n"
          "Results of this run are on simulated data; the paper's rows are shown for orientation "
          "(Tables II, III, V are on real fields).\n\n" + table + "\n")
    (out / f"{name}.md").write_text(md)
    summary["files"] = [str(out / f"{name}.json"), str(out / f"{name}.md")]
    return summary


def _learning_curves(out: Path, experiment: str, variants: tuple[str, ...], suffix: str) -> str | None:
    """One plot of every variant's validation avg F1 against steps and wall time (SYNTHETIC)."""
    from ..errors import InputError
    from ..eval.report import plot_learning_curves
    from ..train.loop import load_checkpoint
    runs = {}
    for v in variants:
        ckpt = out / v / "last.ckpt"
        if ckpt.is_file():
            runs[v] = load_checkpoint(ckpt).get("history", [])
    try:
        return str(plot_learning_curves(runs, out / f"learning_curves{suffix}.png",
                                        f"{experiment} (SYNTHETIC): validation avg F1 (object-wise)"))
    except InputError:  # no matplotlib
        return None


def _pct(v: float) -> str:
    return "n/a" if math.isnan(v) else f"{100 * v:.1f} %"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("experiment", choices=sorted(EXPERIMENTS), help="which experiment")
    p.add_argument("--out", required=True, help="output folder (one run folder per model, results.*)")
    p.add_argument("--quick", action="store_true", help="tiny models and data (smoke test, seconds)")
    p.add_argument("--resume", action="store_true", help="continue runs from their last.ckpt")
    p.add_argument("--epochs", type=int, help="override the recipe's epochs")
    p.add_argument("--steps-per-epoch", type=int, help="override the recipe's steps per epoch")
    p.add_argument("--sequences", type=int, help=f"test sequences per test set (default {EVAL_SEQUENCES})")
    p.add_argument("--device", help="training device (auto, cpu, cuda, cuda:N)")
    add_tuning_arguments(p, init_from_help=(
        "start from these weights (a run's .ckpt or a model .pt of the same network), or per variant: "
        "sequential=A.pt,baseline=B.pt; optimiser, schedule and best score start fresh (fine-tuning)"))
    p.add_argument("--data-seed", type=int,
                   help="override data.seed (which simulated fields train: a fine-tune on fresh fields)")
    p.add_argument("--variants", default=",".join(VARIANTS),
                   help="comma-separated variants to train and evaluate (default: %(default)s); "
                        "train one per process to use two cores, then rerun with --resume for the table")


def split_init_from(value: str | None) -> tuple[str | None, dict[str, dict[str, object]]]:
    """``--init-from``: one weights file for every variant, or ``variant=PATH`` pairs, comma
    separated: (common path or None, {variant: {"init_from": PATH}})."""
    if not value or "=" not in value:
        return value, {}
    per: dict[str, dict[str, object]] = {}
    for item in value.split(","):
        name, sep, path = item.partition("=")
        name, path = name.strip(), path.strip()
        if not sep or name not in VARIANTS or not path:
            raise ConfigError(f"--init-from {value!r}: expected one PATH or VARIANT=PATH pairs, "
                              f"VARIANT one of {list(VARIANTS)}")
        per[name] = {"init_from": path}
    return None, per


def run(args: argparse.Namespace) -> int:
    common, per_variant = split_init_from(getattr(args, "init_from", None))
    args.init_from = common
    overrides = cli_overrides(args)
    if args.data_seed is not None:
        overrides["data.seed"] = args.data_seed
    variants = tuple(v.strip() for v in args.variants.split(",") if v.strip())
    summary = run_experiment(args.experiment, args.out, quick=args.quick, resume=args.resume,
                             overrides=overrides, sequences=args.sequences, log=print, variants=variants,
                             variant_overrides=per_variant)
    json_path, md_path = summary["files"]
    print()
    print(Path(md_path).read_text())
    print(f"wrote {json_path} ({summary['wall_s']:.0f} s)")
    return 0
