"""The stamper node's ROS-free parameter table: defaults, specs and validation."""
from __future__ import annotations

import dataclasses
import re

import pytest

from cropweed_ros.actuator.params import (
    STAMPER_SPECS,
    StamperParams,
    check_stamper_params,
    validate_stamper_value,
)
from cropweed_ros.actuator.scheduler import SchedulerConfig
from cropweed_ros.errors import ConfigError


def test_defaults_are_valid_and_match_the_scheduler() -> None:
    p = check_stamper_params(StamperParams())
    assert p.scheduler_config() == SchedulerConfig()
    assert set(STAMPER_SPECS) == {f.name for f in dataclasses.fields(StamperParams)}
    for name, (lo, hi) in SchedulerConfig.RANGES.items():
        assert (STAMPER_SPECS[name].low, STAMPER_SPECS[name].high) == (lo, hi)


@pytest.mark.parametrize("name,value,match", [
    ("tool_radius", 0.0, r"tool_radius: 0.0 outside \[0.001, 0.5\]"),
    ("tool_offset_x", "far", "expected float"),
    ("targets_topic", "", "empty topic name"),
    ("qos_depth", 0, "outside"),
    ("nope", 1, "unknown parameter 'nope'"),
    ("actuation_delay", float("inf"), "not finite"),
])
def test_bad_values(name: str, value: object, match: str) -> None:
    reason = validate_stamper_value(name, value)
    assert reason is not None and re.search(match, reason), reason
    if name in {f.name for f in dataclasses.fields(StamperParams)}:
        with pytest.raises(ConfigError, match=name):
            check_stamper_params(dataclasses.replace(StamperParams(), **{name: value}))


def test_int_accepted_for_float() -> None:
    assert validate_stamper_value("tool_offset_x", 1) is None
