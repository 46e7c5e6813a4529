"""Declaring a parameter dataclass on a node: one descriptor (text, range, read-only) per field.

Both nodes keep their defaults in a frozen dataclass and their ranges in a spec table (ROS-free
modules); this turns them into declared ROS parameters.
"""
from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping, Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.node import Node

from ..errors import ConfigError

__all__ = ["descriptor", "declare_dataclass", "coerce", "check_unknown", "unknown_message", "FOREIGN_PREFIXES"]

#: overrides rclpy itself reads (QoS overriding) rather than the node's own parameters
FOREIGN_PREFIXES = ("qos_overrides.",)
_FOREIGN_PREFIXES = FOREIGN_PREFIXES

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}


def descriptor(name: str, default: Any, spec: Any) -> ParameterDescriptor:
    """``spec`` has ``description``, ``low``, ``high``, ``read_only`` and optionally ``choices``."""
    desc = ParameterDescriptor(name=name, description=spec.description, read_only=spec.read_only)
    choices = getattr(spec, "choices", ())
    if choices:
        desc.additional_constraints = "one of: " + ", ".join(choices)
    if spec.low is not None and spec.high is not None and not isinstance(default, bool):
        if isinstance(default, int):
            desc.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)]
        else:
            desc.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                            to_value=float(spec.high), step=0.0)]
    desc.type = _TYPES[type(default)]
    return desc


def coerce(default: Any, value: Any) -> Any:
    """An integer given for a float parameter (``-p x:=1``) becomes a float."""
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def declare_dataclass(node: Node, cls: type, specs: Mapping[str, Any]) -> dict[str, Any]:
    """Declare every field of dataclass ``cls`` on ``node``; the values after overrides."""
    defaults = cls()
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        default = getattr(defaults, f.name)
        try:
            param = node.declare_parameter(f.name, default, descriptor(f.name, default, specs[f.name]))
        except Exception as err:  # rclpy raises several types for bad overrides
            raise ConfigError(f"parameter {f.name}: {err}") from err
        values[f.name] = coerce(default, param.value)
    check_unknown(node)
    return values


def check_unknown(node: Node) -> None:
    """A ConfigError naming every parameter given to ``node`` (``-p``, a params file) that it never
    declared: a typo such as ``camera_heigth`` would otherwise be ignored without a word.

    A params file shared by several nodes should give each its own section (``segmenter:``,
    ``stamper:``) rather than put one node's keys under ``/**``, which every node receives.
    """
    overrides = getattr(node, "_parameter_overrides", None)  # rclpy keeps the node's overrides here
    if not isinstance(overrides, Mapping):
        return
    unknown = sorted(n for n in overrides
                     if not node.has_parameter(n) and not n.startswith(_FOREIGN_PREFIXES))
    if not unknown:
        return
    known = sorted(node._parameters) if isinstance(getattr(node, "_parameters", None), Mapping) else []
    raise ConfigError(unknown_message(unknown, known, node.get_name()))


def unknown_message(unknown: Sequence[str], known: Sequence[str], node_name: str) -> str:
    """``unknown parameter X (did you mean Y?)``; the node's parameters listed when a name has no
    close match. Shared by the node and the check before it starts (:mod:`.entry`)."""
    known = sorted(known)
    close = {n: difflib.get_close_matches(n, known, n=1, cutoff=0.75) for n in unknown}
    listed = ", ".join(f"{n} (did you mean {close[n][0]}?)" if close[n] else n for n in unknown)
    rest = "" if all(close.values()) else f"; {node_name} has: " + ", ".join(known)
    return f"unknown parameter{'s' if len(unknown) > 1 else ''} {listed}{rest}"
