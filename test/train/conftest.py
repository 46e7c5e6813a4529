"""Tiny training configs for fast tests (64x48 input, 2-level network, a few steps)."""
from __future__ import annotations

from collections.abc import Callable

import pytest

from cropweed_ros.model.network import NetworkConfig
from cropweed_ros.train.config import DataConfig, InputConfig, TrainConfig

TINY_NET = NetworkConfig(encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2, growth=4,
                         first_filters=8, seq_filters=8)


def make_tiny_config(**kwargs: object) -> TrainConfig:
    base: dict[str, object] = dict(
        data=DataConfig(sequences_per_field=1, val_sequences=2, prefetch=0),
        input=InputConfig(64, 48), network=TINY_NET, epochs=2, steps_per_epoch=2, progress=False)
    base.update(kwargs)
    return TrainConfig(**base)  # type: ignore[arg-type]


@pytest.fixture(scope="session")
def tiny_config() -> Callable[..., TrainConfig]:
    """``tiny_config(**overrides)`` -> a tiny TrainConfig."""
    return make_tiny_config
