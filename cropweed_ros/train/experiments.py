"""The paper's experiments on simulated data: their training recipes, test sets and tables (run by
``cropweed experiment``, :mod:`cropweed_ros.commands.experiment`).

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
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal

from ..config import from_dict
from ..errors import ConfigError
from ..model.netconfig import NetworkConfig
from .config import AugmentConfig, DataConfig, InputConfig, TrainConfig

__all__ = ["VARIANTS", "EXPERIMENTS", "PAPER", "EVAL_SEED", "EVAL_SEQUENCES", "QUICK_EVAL_SEQUENCES", "recipe",
           "markdown_table"]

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
