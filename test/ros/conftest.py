"""Fixtures of the ROS tests: DDS kept on loopback with a domain of its own, a tiny model artifact,
and an initialised rclpy context for in-process tests. Tests here skip when rclpy is absent."""
from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

#: every process that starts rclpy, this one and its children, stays on loopback in its own domain
DOMAIN_ID = 100 + os.getpid() % 100
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def ros_env() -> dict[str, str]:
    """Environment for child processes that start rclpy."""
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(DOMAIN_ID),
               FASTRTPS_DEFAULT_PROFILES_FILE=str(REPO / "config" / "fastdds_shm.xml"), RMW_FASTRTPS_USE_QOS_FROM_XML="1",
               OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    return env


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small random sequential model artifact (64x48 input, 4 mm/px)."""
    from cropweed_ros.model.artifact import ModelMetadata, export_model
    from cropweed_ros.model.network import NetworkConfig, SequentialFCN

    cfg = NetworkConfig(encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2)
    path = tmp_path_factory.mktemp("model") / "tiny.pt"
    import torch
    torch.manual_seed(0)
    return export_model(SequentialFCN(cfg), ModelMetadata(network=cfg, input_width=64, input_height=48,
                                                          ground_resolution_m=0.004), path)


@pytest.fixture()
def rclpy_context() -> Iterator[object]:
    """An initialised rclpy context of its own, shut down after the test."""
    rclpy = pytest.importorskip("rclpy")
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)
