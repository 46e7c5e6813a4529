"""launch/segmenter.launch.py declares every node parameter as a launch argument and passes the
ones given, typed, to the node (launch/launch_ros are stubbed: their wheels are not on PyPI)."""
from __future__ import annotations

import dataclasses
import sys
import types
from pathlib import Path
from typing import Any

import pytest
from script_loader import load_module

from cropweed_ros.errors import ConfigError
from cropweed_ros.ros.params import SegmenterParams

LAUNCH_FILE = Path(__file__).resolve().parents[1] / "launch" / "segmenter.launch.py"


class _Declare:
    def __init__(self, name: str, default_value: str = "", description: str = "") -> None:
        self.name, self.default_value, self.description = name, default_value, description


class _Config:
    def __init__(self, name: str) -> None:
        self.name = name

    def perform(self, context: dict[str, str]) -> str:
        return context[self.name]


class _Record:
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


@pytest.fixture
def launch_module(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> types.ModuleType:
    stubs = {
        "launch": {"LaunchDescription": lambda entities: list(entities)},
        "launch.actions": {"DeclareLaunchArgument": _Declare, "OpaqueFunction": _Record,
                           "SetEnvironmentVariable": _Record},
        "launch.conditions": {"IfCondition": _Record},
        "launch.substitutions": {"LaunchConfiguration": _Config},
        "launch_ros": {},
        "launch_ros.actions": {"Node": _Record},
        "ament_index_python": {},
        "ament_index_python.packages": {"get_package_share_directory": lambda pkg: str(tmp_path / pkg)},
    }
    for name, attrs in stubs.items():
        mod = types.ModuleType(name)
        for key, value in attrs.items():
            setattr(mod, key, value)
        monkeypatch.setitem(sys.modules, name, mod)
    return load_module(LAUNCH_FILE, "segmenter_launch")


def _context(entities: list[Any], **given: str) -> dict[str, str]:
    ctx = {e.name: e.default_value for e in entities if isinstance(e, _Declare)}
    ctx.update(given)
    return ctx


def test_every_parameter_is_a_launch_argument(launch_module: types.ModuleType) -> None:
    entities = launch_module.generate_launch_description()
    declared = {e.name for e in entities if isinstance(e, _Declare)}
    for f in dataclasses.fields(SegmenterParams):
        assert f.name in declared, f.name
    assert {"params_file", "use_fastdds_profile"} <= declared


def test_given_arguments_reach_the_node_typed(launch_module: types.ModuleType) -> None:
    entities = launch_module.generate_launch_description()
    opaque = next(e for e in entities if isinstance(e, _Record) and "function" in e.kwargs)
    (node,) = opaque.kwargs["function"](_context(entities, camera_height="0.85", policy="lockstep",
                                                 withhold_near_crop="false", threads="2"))
    params_file, overrides = node.kwargs["parameters"]
    assert params_file.endswith("config/segmenter.yaml")
    # only what was given: the params file keeps the rest
    assert overrides == {"camera_height": 0.85, "policy": "lockstep", "withhold_near_crop": False, "threads": 2}
    (node,) = opaque.kwargs["function"](_context(entities))
    assert node.kwargs["parameters"][1] == {}


def test_a_bad_argument_is_named_before_the_node_starts(launch_module: types.ModuleType) -> None:
    entities = launch_module.generate_launch_description()
    opaque = next(e for e in entities if isinstance(e, _Record) and "function" in e.kwargs)
    with pytest.raises(ConfigError, match="camera_height"):
        opaque.kwargs["function"](_context(entities, camera_height="tall"))
