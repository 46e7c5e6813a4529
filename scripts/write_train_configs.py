"""Write config/train_*.yaml from the experiment recipes (``cropweed_ros.train.experiments.recipe``).

Each file holds a few comment lines and only the keys where its recipe differs from the defaults of
:class:`~cropweed_ros.train.config.TrainConfig`, so that it reads in a screen; a test checks that
every file loads to its recipe. Rerun this after changing a recipe or a default:
``python scripts/write_train_configs.py``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from cropweed_ros.train.config import TrainConfig
from cropweed_ros.train.experiments import recipe

ROOT = Path(__file__).resolve().parents[1]
COMMON = ("# Recipe (the defaults, not repeated below): weighted CE (1, 10, 10), Adam lr 1e-3 with 50\n"
          "# warm-up steps and a cosine decay in steps, gradient clipping 5, He init, B=2 sequences of S=5\n"
          "# (the paper's RMSprop 0.01 cut per epoch and dropout 1/3 did not learn here: docs/experiments.md).\n")
ARRANGEMENT = ("# 128x96 = 4 mm/px with two encoder levels: a 32x24 code of 1.6 cm cells, as the paper's\n"
               "# 512x384 at 1 mm/px with four. Row offset, spacings and weed pressure drawn per field.\n")
FILES = {
    "train_arrangement": ("arrangement", "sequential",
                          "# Paper Sec. IV-F / Table VI: sequential FCN on binary blob sequences (arrangement only).\n"
                          + ARRANGEMENT),
    "train_arrangement_baseline": ("arrangement", "baseline",
                                   "# Paper Sec. IV-F / Table VI: the single-image baseline on the same data.\n"),
    "train_arrangement_tight": ("arrangement-tight", "sequential",
                                "# The arrangement recipe on the arrangement-tight fields: crops within sigma = 2-2.6 % of\n"
                                "# the spacing of their slots (the paper's sigma^2 = 10 % of d read in mm; see\n"
                                "# docs/experiments.md).\n"),
    "train_arrangement_tight_baseline": ("arrangement-tight", "baseline",
                                         "# The single-image baseline on the arrangement-tight fields.\n"),
    "train_arrangement_paper_baseline": ("arrangement", "paper-baseline",
                                         "# Paper Sec. IV-F / Table VI: the paper's baseline (the encoder-decoder without the\n"
                                         "# sequential module; 1x1 convs in its place, parameters matched) on the same data.\n"),
    "train_arrangement_tight_paper_baseline": ("arrangement-tight", "paper-baseline",
                                               "# The paper's baseline (no sequential module) on the arrangement-tight fields.\n"),
    "train_bonn2016": ("generalisation", "sequential",
                       "# Paper Sec. IV-C: sequential FCN trained on the simulated bonn2016 preset "
                       "(tested on stuttgart, bonn2017).\n"),
    "train_bonn2016_baseline": ("generalisation", "baseline",
                                "# Paper Sec. IV-C: the single-image baseline trained on the simulated "
                                "bonn2016 preset.\n"),
    "train_bonn2016_paper_baseline": ("generalisation", "paper-baseline",
                                      "# Paper Sec. IV-C: the paper's baseline (the encoder-decoder without the sequential\n"
                                      "# module; 1x1 convs in its place, parameters matched) trained on the bonn2016 preset.\n"),
}
#: comments kept on a key's line
KEY_COMMENTS = {
    "  baseline_context: pointwise": "   # the paper's baseline: 1x1 convs in the module's place, no spatial reach of their own",
    "  clip_sigma: 8.0": "   # keeps NIR linear on plants (at 3 sigma it saturates most vegetation pixels)",
}


def differences(ours: dict[str, Any], defaults: dict[str, Any]) -> dict[str, Any]:
    """The keys of ``ours`` whose values differ from ``defaults`` (sections compared key by key)."""
    out: dict[str, Any] = {}
    for key, value in ours.items():
        base = defaults.get(key)
        if isinstance(value, dict) and isinstance(base, dict):
            inner = differences(value, base)
            if inner:
                out[key] = inner
        elif value != base:
            out[key] = value
    return out


def short_form(cfg: TrainConfig) -> str:
    body = yaml.safe_dump(differences(cfg.to_dict(), TrainConfig().to_dict()), sort_keys=False,
                          default_flow_style=None, width=100)
    return "\n".join(line + KEY_COMMENTS.get(line, "") for line in body.split("\n"))


def main() -> None:
    for name, (experiment, variant, head) in FILES.items():
        text = (head + COMMON + f"# cropweed train --config config/{name}.yaml --out runs/{name}\n"
                + short_form(recipe(experiment, variant)))
        (ROOT / "config" / f"{name}.yaml").write_text(text)
        print(f"wrote config/{name}.yaml")


if __name__ == "__main__":
    main()
