"""`evaluate(score_size=...)`: simulated drives rendered and scored above the model's input size."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from cropweed_ros.commands.evaluate import evaluate
from cropweed_ros.errors import ConfigError
from cropweed_ros.model.artifact import ModelMetadata, export_model
from cropweed_ros.model.inference import ModelRunner
from cropweed_ros.model.network import NetworkConfig, SequentialFCN

CFG = NetworkConfig(encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2, first_filters=8, seq_filters=8)


@pytest.fixture(scope="module")
def runner(tmp_path_factory: pytest.TempPathFactory) -> ModelRunner:
    torch.manual_seed(0)
    meta = ModelMetadata(network=CFG, input_width=64, input_height=48, ground_resolution_m=0.008)
    path = export_model(SequentialFCN(CFG), meta, tmp_path_factory.mktemp("m") / "m.pt")
    return ModelRunner.from_artifact(path)


def test_scores_at_the_render_size_with_the_model_at_its_own(runner: ModelRunner) -> None:
    ev = evaluate(runner, "sim:bonn2016:2:3", score_size=(128, 96))
    assert ev.input_size == (64, 48) and ev.score_size == (128, 96)
    assert ev.m_per_px == pytest.approx(0.008, rel=0.02) and ev.score_m_per_px == pytest.approx(0.004, rel=0.02)
    total = sum(sum(r) for r in ev.result.pixel_confusion)
    assert total == 2 * 128 * 96  # every pixel of the rendered labels is scored
    d = json.loads(json.dumps(ev.to_dict(), allow_nan=False))
    assert d["score_size"] == [128, 96] and isinstance(d["metrics"]["weed_by_size"], list)
    plain = evaluate(runner, "sim:bonn2016:2:3")
    assert plain.score_size is None and sum(sum(r) for r in plain.result.pixel_confusion) == 2 * 64 * 48


def test_score_size_is_for_simulated_drives_only(runner: ModelRunner, tmp_path: Path) -> None:
    from cropweed_ros.commands.evaluate import DataSpec
    with pytest.raises(ConfigError, match="applies to simulated drives"):
        evaluate(runner, DataSpec("dataset", path=str(tmp_path)), score_size=(128, 96))
