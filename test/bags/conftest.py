"""Fixtures of the bag tests: a tiny random model artifact (S = 3, 64x48 at 16 mm/px)."""
from __future__ import annotations

from pathlib import Path

import pytest
import torch

from cropweed_ros.model.artifact import ModelMetadata, export_model
from cropweed_ros.model.network import NetworkConfig, SequentialFCN


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(0)
    cfg = NetworkConfig(encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2, seq_len=3)
    meta = ModelMetadata(network=cfg, input_width=64, input_height=48, ground_resolution_m=0.016)
    return export_model(SequentialFCN(cfg), meta, tmp_path_factory.mktemp("model") / "tiny.pt")
