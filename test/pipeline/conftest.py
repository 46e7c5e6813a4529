"""Shared fixtures of the pipeline tests: a tiny random sequential model (helpers: pipeline_helpers)."""
from __future__ import annotations

import pytest
import torch
from pipeline_helpers import tiny_meta

from cropweed_ros.model.artifact import DeployModule
from cropweed_ros.model.inference import ModelRunner
from cropweed_ros.model.network import NetworkConfig, SequentialFCN


@pytest.fixture(scope="session")
def tiny_runner() -> ModelRunner:
    torch.manual_seed(0)
    cfg = NetworkConfig(encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2, seq_len=3)
    net = SequentialFCN(cfg)
    return ModelRunner(DeployModule(net).eval(), tiny_meta(cfg))
