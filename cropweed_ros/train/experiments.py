"""``cropweed experiment``: the paper's experiments on simulated data, one command each.

Each trains three models (:data:`VARIANTS`): the sequential FCN, the single-image baseline with the
module's convs in 2D, and the paper's baseline (no sequential module).

* ``arrangement`` (Sec. IV-F, Table VI): sequential model and baselines trained on binary blob
  sequences where only the crop/weed arrangement tells the classes apart, tested on unseen
  arrangement sequences (with intra-row weed recall). ``arrangement-tight``: the same on fields
  whose crops sit closer to their slots (position noise 2-2.6 % of the spacing, not 10 %; see
  :data:`~cropweed_ros.train.data.ARRANGEMENT_TEST_SETS`), trained and tested there.
* ``generalisation`` (Sec. IV-C, Tables II, III; V for the held-out split): all trained on the
  simulated ``bonn2016`` preset, tested on held-out ``bonn2016`` fields, ``stuttgart`` and
  ``bonn2017``.

Every number this writes is on SYNTHETIC data and is labelled so; the paper's numbers (real data,
except Table VI) are printed beside them for orientation, not as a like-for-like comparison.
Runs are resumable: ``--resume`` continues each model from its ``last.ckpt``.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any, Literal

from ..config import from_dict
from ..errors import ConfigError
from ..model.netconfig import NetworkConfig
from .config import (
    AugmentConfig,
    DataConfig,
    InputConfig,
    TrainConfig,
    add_tuning_arguments,
    cli_overrides,
    config_with_overrides,
)

__all__ = ["EXPERIMENTS", "PAPER", "recipe", "run_experiment", "markdown_table", "add_arguments", "run"]

#: ``sequential``: the paper's model. ``baseline``: single image, the sequential module's convs in
#: 2D on the current code (the module's spatial reach, no time axis). ``paper-baseline``: single
#: image, the encoder-decoder FCN without the sequential module (1x1 convs in its place, parameters
#: matched): the paper's baseline (Sec. IV), whose rows the tables print beside it.
VARIANTS = ("sequential", "baseline", "paper-baseline")
#: which of the paper's rows stands beside a variant (the paper has two models)
_PAPER_ROW = {"sequential": "sequential", "paper-baseline": "baseline"}
#: experiment -> test sets (evaluate's sim names)
EXPERIMENTS: dict[str, tuple[str, ...]] = {
    "arrangement": ("arrangement",),
    "arrangement-tight": ("arrangement-tight",),
    "generalisation": ("bonn2016", "stuttgart", "bonn2017"),
}
#: held-out evaluation seeds (training and validation seeds are derived differently)
EVAL_SEED = 777
EVAL_SEQUENCES = 100
QUICK_EVAL_SEQUENCES = 2

#: The paper's object-wise numbers in %: avg F1, recall crop/weed/intra, precision crop/weed/intra.
PAPER: dict[str, dict[str, dict[str, float | None]]] = {
    "arrangement": {  # Table VI, simulated data
        "sequential": dict(avg_f1=93.6, r_crop=95.4, r_weed=99.1, r_intra=84.2, p_crop=98.3, p_weed=99.1,
                           p_intra=85.5),
        "baseline": dict(avg_f1=47.3, r_crop=61.1, r_weed=59.3, r_intra=9.4, p_crop=75.9, p_weed=80.4,
                         p_intra=4.4),
    },
    "stuttgart": {  # Table II, real data
        "sequential": dict(avg_f1=92.4, r_crop=95.4, r_weed=87.8, p_crop=89.1, p_weed=97.9),
        "baseline": dict(avg_f1=81.9, r_crop=75.2, r_weed=80.0, p_crop=87.7, p_weed=85.9),
    },
    "bonn2017": {  # Table III, real data
        "sequential": dict(avg_f1=86.6, r_crop=91.2, r_weed=95.3, p_crop=90.3, p_weed=72.7),
        "baseline": dict(avg_f1=73.7, r_crop=82.0, r_weed=93.9, p_crop=80.6, p_weed=51.1),
    },
    "bonn2016": {  # Table V (ablation, held-out 20 %): "our" and "+ preprocessing" (no sequential module)
        "sequential": dict(avg_f1=96.9),
        "baseline": dict(avg_f1=96.5),
    },
}
PAPER["arrangement-tight"] = PAPER["arrangement"]  # the same table: its noise has no unit
_PAPER_SOURCE = {"arrangement": "paper Table VI (simulated)", "arrangement-tight": "paper Table VI (simulated)",
                 "stuttgart": "paper Table II (real)", "bonn2017": "paper Table III (real)",
                 "bonn2016": "paper Table V (real, avg F1 only)"}

_TINY_NET = dict(encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2)


def recipe(experiment: str, variant: str, quick: bool = False) -> TrainConfig:
    """The training config of ``variant`` (sequential | baseline | paper-baseline) in ``experiment``.

    The full recipes equal the shipped ``config/train_arrangement*.yaml`` / ``train_bonn2016*.yaml``.
    """
    if experiment not in EXPERIMENTS:
        raise ConfigError(f"unknown experiment {experiment!r}; known: {sorted(EXPERIMENTS)}")
    if variant not in VARIANTS:
        raise ConfigError(f"unknown variant {variant!r}; known: {list(VARIANTS)}")
    from .data import ARRANGEMENT_TEST_SETS, GENERALISATION_VARIATION
    # 128x96 at 4 mm/px with two encoder levels: a 32x24 code of 1.6 cm cells, the paper's code
    # grid and ground cell (512x384 at 1 mm/px, four levels). Four levels here gave an 8x6 code
    # (6.4 cm cells) in which intra-row weeds (+-3 cm of the row) and crops share a cell.
    context: Literal["module", "pointwise"] = "pointwise" if variant == "paper-baseline" else "module"
    net = NetworkConfig(sequential=variant == "sequential", encoder_layers=(4, 4), decoder_layers=(4, 4),
                        baseline_context=context)
    if experiment in ARRANGEMENT_TEST_SETS:
        data = DataConfig(mode="arrangement", preset="bonn2016", seed=0, sequences_per_field=1,
                          sequences_per_epoch=200, vary=ARRANGEMENT_TEST_SETS[experiment], val_sequences=40)
        # binary images: arrangement only; no vertical flip, the drive direction stays image-up
        augment = AugmentConfig(vflip=False, brightness=0.0, contrast=0.0)
    else:
        # The clamp at 8 sigma keeps NIR linear on plants (at 3 sigma it saturated ~90 % of the
        # vegetation pixels of a bonn2016 frame). Layout, plant sizes and the look are drawn per
        # field so that neither an image column, nor size, nor colour alone tells crop from weed:
        # the row arrangement is the cue that holds on a new field.
        net = dataclasses.replace(net, clip_sigma=8.0)
        data = DataConfig(mode="realistic", preset="bonn2016", seed=0, sequences_per_field=4,
                          sequences_per_epoch=200, vary=GENERALISATION_VARIATION, val_sequences=40)
        augment = AugmentConfig(vflip=False)
    cfg = TrainConfig(name=f"{experiment}_{variant}", data=data, input=InputConfig(128, 96), network=net,
                      augment=augment, epochs=40)
    if quick:
        cfg = dataclasses.replace(
            cfg, input=InputConfig(64, 48), epochs=1, steps_per_epoch=2, progress=False,
            network=from_dict(NetworkConfig, {**_TINY_NET, "sequential": variant == "sequential",
                                              "baseline_context": context}),
            data=dataclasses.replace(cfg.data, val_sequences=2, prefetch=0, sequences_per_field=1))
    return cfg


def _row(res: dict[str, Any]) -> dict[str, float | None]:
    def pct(v: float | None) -> float | None:
        return None if v is None else round(100.0 * v, 1)
    intra = res.get("intra_weed") or {}
    return {"avg_f1": pct(res["avg_f1"]), "r_crop": pct(res["crop"]["recall"]), "r_weed": pct(res["weed"]["recall"]),
            "r_intra": pct(intra.get("recall")), "p_crop": pct(res["crop"]["precision"]),
            "p_weed": pct(res["weed"]["precision"]), "p_intra": pct(intra.get("precision")),
            "mean_iou": pct(res["mean_iou"])}


_COLS = [("avg_f1", "avg. F1"), ("r_crop", "R crop"), ("r_weed", "R weed"), ("r_intra", "R intra-weed"),
         ("p_crop", "P crop"), ("p_weed", "P weed"), ("p_intra", "P intra-weed")]


def markdown_table(experiment: str, results: dict[str, dict[str, dict[str, Any]]]) -> str:
    """Markdown: per test set, this run's rows (SYNTHETIC) and the paper's rows."""
    from .data import ARRANGEMENT_TEST_SETS
    intra = all(t in ARRANGEMENT_TEST_SETS for t in EXPERIMENTS[experiment])
    cols = [c for c in _COLS if intra or "intra" not in c[0]]
    head = "| Test data | Approach | Source | " + " | ".join(n + " [%]" for _, n in cols) + " |"
    sep = "|" + "---|" * (3 + len(cols))
    lines = [head, sep]

    def cell(v: float | None) -> str:
        return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.1f}"

    for test in EXPERIMENTS[experiment]:
        for variant in VARIANTS:
            if variant not in results[test]:
                continue
            row = _row(results[test][variant])
            lines.append(f"| {test} | {variant} | SYNTHETIC (this run) | "
                         + " | ".join(cell(row[k]) for k, _ in cols) + " |")
        for variant, paper_row in _PAPER_ROW.items():
            paper = PAPER.get(test, {}).get(paper_row, {})
            lines.append(f"| {test} | {variant} | {_PAPER_SOURCE.get(test, 'paper')} | "
                         + " | ".join(cell(paper.get(k)) for k, _ in cols) + " |")
    return "\n".join(lines)


def run_experiment(experiment: str, out_dir: str | Path, *, quick: bool = False, resume: bool = False,
                   overrides: dict[str, object] | None = None, sequences: int | None = None,
                   log: Any = None, variants: tuple[str, ...] = VARIANTS,
                   variant_overrides: dict[str, dict[str, object]] | None = None) -> dict[str, Any]:
    """Train the variants (default all three), evaluate them on the experiment's test sets, write
    results.json/.md. Training one variant per process (``variants``) lets two run side by side;
    a later run with ``resume`` over all of them finds them trained and only evaluates.
    ``variant_overrides``: more overrides for one variant (e.g. its ``init_from``)."""
    from ..eval.commands import DataSpec, evaluate
    from ..model.inference import ModelRunner
    from .loop import train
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
    from .loop import load_checkpoint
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
