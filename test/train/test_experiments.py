"""``cropweed experiment --quick``: the three models trained, evaluated, tabulated beside the paper."""
from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest

from cropweed_ros.cli import main
from cropweed_ros.errors import ConfigError
from cropweed_ros.train.experiments import PAPER, markdown_table, recipe


@pytest.fixture(scope="module")
def quick_arrangement(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """One quick arrangement experiment for the tests of this module: its folder and what it printed."""
    out = tmp_path_factory.mktemp("arrangement")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(["experiment", "arrangement", "--out", str(out), "--quick"]) == 0
    return out, printed.getvalue()


def test_quick_arrangement_experiment(quick_arrangement: tuple[Path, str]) -> None:
    tmp_path, printed = quick_arrangement
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["synthetic"] and res["quick"]
    assert set(res["results"]["arrangement"]) == {"sequential", "baseline", "paper-baseline"}
    assert res["results"]["arrangement"]["sequential"]["intra_weed"] is not None
    for v in ("sequential", "baseline", "paper-baseline"):
        assert (tmp_path / v / "model.pt").is_file()
    assert res["runs"]["paper-baseline"]["config"]["network"]["baseline_context"] == "pointwise"
    md = (tmp_path / "results.md").read_text()
    assert "SYNTHETIC" in md and "93.6" in md and "47.3" in md and "84.2" in md
    # the paper's baseline row stands beside the variant that is the paper's baseline
    assert "| arrangement | paper-baseline | paper Table VI (simulated) | 47.3 |" in md
    assert "R intra-weed" in printed


@pytest.mark.slow
def test_quick_generalisation_experiment(tmp_path: Path) -> None:
    assert main(["experiment", "generalisation", "--out", str(tmp_path), "--quick"]) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    assert set(res["results"]) == {"bonn2016", "stuttgart", "bonn2017"}
    md = (tmp_path / "results.md").read_text()
    assert "92.4" in md and "86.6" in md and "Table II" in md


def test_markdown_table_has_paper_rows() -> None:
    fake = {"avg_f1": 0.5, "crop": {"recall": 0.4, "precision": None}, "weed": {"recall": 1.0, "precision": 0.9},
            "intra_weed": None, "mean_iou": 0.3}
    table = markdown_table("generalisation", {t: {"sequential": fake, "baseline": fake}
                                              for t in ("bonn2016", "stuttgart", "bonn2017")})
    assert "| stuttgart | sequential | SYNTHETIC (this run) | 50.0 | 40.0 | 100.0 | n/a | 90.0 |" in table
    assert f"{PAPER['stuttgart']['baseline']['avg_f1']:.1f}" in table and "intra" not in table


def test_recipe_errors() -> None:
    with pytest.raises(ConfigError, match="unknown experiment 'growth'"):
        recipe("growth", "sequential")
    with pytest.raises(ConfigError, match="unknown variant"):
        recipe("arrangement", "rf")
    assert not recipe("arrangement", "baseline").network.sequential
    assert recipe("arrangement", "baseline").network.baseline_context == "module"
    paper = recipe("arrangement", "paper-baseline")
    assert not paper.network.sequential and paper.network.baseline_context == "pointwise"
    assert paper.data == recipe("arrangement", "baseline").data and paper.optim == recipe("arrangement", "baseline").optim


def test_tight_arrangement_recipe_differs_only_in_the_position_noise() -> None:
    a, t = recipe("arrangement", "sequential"), recipe("arrangement-tight", "sequential")
    assert a.data.vary.position_noise is None and t.data.vary.position_noise == (0.020, 0.026)
    assert a.network == t.network and a.optim == t.optim and a.input == t.input
    fake = {"avg_f1": 0.5, "crop": {"recall": 0.4, "precision": None}, "weed": {"recall": 1.0, "precision": 0.9},
            "intra_weed": {"recall": 0.3, "precision": 0.2}, "mean_iou": 0.3}
    table = markdown_table("arrangement-tight", {"arrangement-tight": {"sequential": fake}})
    assert "| arrangement-tight | sequential | SYNTHETIC (this run) |" in table and "84.2" in table


def test_fine_tune_each_variant_from_its_own_weights(tmp_path: Path, quick_arrangement: tuple[Path, str]) -> None:
    from cropweed_ros.commands.experiment import split_init_from
    assert split_init_from(None) == (None, {})
    assert split_init_from("a.pt") == ("a.pt", {})
    assert split_init_from("sequential=a.pt, baseline=b.pt") == (
        None, {"sequential": {"init_from": "a.pt"}, "baseline": {"init_from": "b.pt"}})
    for bad in ("sequential=", "other=a.pt", "sequential=a.pt,b.pt"):
        with pytest.raises(ConfigError, match="--init-from"):
            split_init_from(bad)
    first = quick_arrangement[0]
    again = tmp_path / "again"
    assert main(["experiment", "arrangement", "--out", str(again), "--quick", "--data-seed", "5", "--init-from",
                 f"sequential={first / 'sequential' / 'model.pt'},baseline={first / 'baseline' / 'model.pt'}"]) == 0
    runs = json.loads((again / "results.json").read_text())["runs"]
    for v in ("sequential", "baseline"):
        assert runs[v]["config"]["init_from"] == str(first / v / "model.pt")
        assert runs[v]["config"]["data"]["seed"] == 5
