"""scripts/val_score.py: a fixed model's score on a config's validation set, as the training logs it."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from conftest import make_tiny_config
from script_loader import load_script

from cropweed_ros.train.loop import train


def test_val_score_equals_the_logged_validation(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = make_tiny_config(epochs=1, export="last")
    res = train(cfg, tmp_path / "run")
    assert res.model_path is not None
    logged = float((tmp_path / "run" / "log.csv").read_text().splitlines()[-1].split(",")[4])
    conf = tmp_path / "c.yaml"
    conf.write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    assert load_script("val_score").main(["--config", str(conf), str(res.model_path)]) == 0
    out = capsys.readouterr().out
    assert f"validation avg F1 {logged:.4f}" in out
    assert load_script("val_score").main(["--config", str(tmp_path / "none.yaml"), str(res.model_path)]) == 2
