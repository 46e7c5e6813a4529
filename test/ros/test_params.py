"""Parameter defaults live in SegmenterParams; config/segmenter.yaml mirrors them exactly."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import yaml

from cropweed_ros.errors import ConfigError
from cropweed_ros.pipeline import PipelineConfig
from cropweed_ros.ros.params import PARAM_SPECS, SegmenterParams, check_params, validate_value

REPO = Path(__file__).resolve().parents[2]


def test_yaml_matches_declared_defaults() -> None:
    data = yaml.safe_load((REPO / "config" / "segmenter.yaml").read_text())
    assert list(data) == ["/**/segmenter"]
    values = data["/**/segmenter"]["ros__parameters"]
    defaults = dataclasses.asdict(SegmenterParams())
    assert values == defaults
    for name, value in values.items():  # a float written as 0 would be an integer parameter for ROS
        assert type(value) is type(defaults[name]), name


def test_every_parameter_has_a_spec() -> None:
    assert set(PARAM_SPECS) == {f.name for f in dataclasses.fields(SegmenterParams)}
    for name, spec in PARAM_SPECS.items():
        assert spec.description, name
        default = getattr(SegmenterParams(), name)
        assert validate_value(name, default) is None, name
        if spec.low is not None:
            assert spec.low <= default <= spec.high, name


def test_backend_choices_are_the_runners() -> None:
    from cropweed_ros.model.inference import BACKENDS
    assert PARAM_SPECS["backend"].choices == BACKENDS


def test_pipeline_config_follows_params() -> None:
    p = SegmenterParams(camera_height=0.5, min_target_area=1e-4, withhold_near_crop=False)
    cfg = p.pipeline_config()
    assert isinstance(cfg, PipelineConfig)
    assert (cfg.mount.height, cfg.min_weed_area_m2, cfg.withhold_near_crop) == (0.5, 1e-4, False)
    assert SegmenterParams().pipeline_config() == dataclasses.replace(PipelineConfig(),
                                                                      mount=SegmenterParams().mount())


@pytest.mark.parametrize("name,value,match", [
    ("policy", "fast", "'fast' is not one of"),
    ("input_mode", "rgb", "is not one of"),
    ("threads", 0, r"outside \[1, 64\]"),
    ("camera_height", math.nan, "not finite"),
    ("camera_height", 20.0, "outside"),
    ("pair_tolerance", "0.1", "expected float"),
    ("withhold_near_crop", 1, "expected bool"),
    ("device", "gpu", "not cpu, cuda or cuda:N"),
    ("odom_topic", "", "empty topic name"),
    ("nonsense", 1, "unknown parameter"),
])
def test_validation_rejects(name: str, value: object, match: str) -> None:
    reason = validate_value(name, value)
    assert reason is not None and __import__("re").search(match, reason), reason


def test_validation_accepts_int_for_float_and_cuda_index() -> None:
    assert validate_value("camera_height", 1) is None
    assert validate_value("device", "cuda:1") is None
    with pytest.raises(ConfigError, match="qos_depth"):
        check_params(SegmenterParams(qos_depth=0))
