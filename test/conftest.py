"""Shared test settings: one torch thread (fast and deterministic on the 2-core CI machine)."""
from __future__ import annotations

import torch

torch.set_num_threads(1)


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def fuzz_drive() -> tuple[list, list]:
    """100 simulated 128x96 frames (4 mm/px) and their odometry, for fuzz bags (cropweed_ros.bags.fuzz)."""
    from cropweed_ros.sim.config import preset
    from cropweed_ros.sim.simulator import Simulator
    cfg = preset("bonn2016", "realistic").with_overrides(**{"camera.width": 128, "camera.height": 96})
    sim = Simulator(cfg, seed=3)
    frames = list(sim.frames(100))
    return frames, sim.odometry(sim.stamp(99) + 0.5)
