"""Small, fast simulator configurations for the sim tests."""
from __future__ import annotations

import pytest

from cropweed_ros.sim.config import SimConfig, preset


def tiny(mode: str = "realistic", name: str = "bonn2016", **overrides: object) -> SimConfig:
    """A preset at 128x96 (4 mm/px), non-overlapping-friendly defaults, plus dotted overrides."""
    cfg = preset(name, mode).with_overrides(**{"camera.width": 128, "camera.height": 96})  # type: ignore[arg-type]
    return cfg.with_overrides(**overrides)


@pytest.fixture
def tiny_cfg():  # noqa: ANN201 - returns the factory
    """Factory fixture: ``tiny_cfg(mode, name, **dotted_overrides)``."""
    return tiny
