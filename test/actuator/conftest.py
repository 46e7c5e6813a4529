"""Fixtures of the actuator tests: a tiny random model artifact."""
from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small random sequential model artifact (64x48 input, 4 mm/px)."""
    import torch

    from cropweed_ros.model.artifact import ModelMetadata, export_model
    from cropweed_ros.model.network import NetworkConfig, SequentialFCN

    torch.manual_seed(0)
    cfg = NetworkConfig(encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2)
    path = tmp_path_factory.mktemp("model") / "tiny.pt"
    return export_model(SequentialFCN(cfg), ModelMetadata(network=cfg, input_width=64, input_height=48,
                                                          ground_resolution_m=0.004), path)
