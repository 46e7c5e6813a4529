"""Options that earlier versions had and this one does not: artifacts' metadata, checkpoints and
training configs written then still name them. A retired key that holds its neutral value (what
the option did by default, which is what this version does) is dropped silently; any other value
needs the version that had the option (git tag ``research-variants``), and is refused."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..errors import ConfigError

__all__ = ["RETIRED", "drop_retired", "drop_retired_train"]

#: section ('network', 'optim') -> retired key -> its neutral value
RETIRED: dict[str, dict[str, object]] = {
    "network": {
        "seq_module": "conv3d", "seq_gap": 0, "strip_aux": False, "seq_lattice": 0, "lattice_aux": False,
        "seq_periods": [7.0, 19.0, 49], "dropout": 0.0, "layer_order": "paper",
    },
    "optim": {
        "optimizer": "adam", "alpha": 0.9, "momentum": 0.0, "schedule": "cosine", "milestones": [],
        "gamma": 0.1, "strip_aux_weight": 0.0, "lattice_aux_weight": 0.0,
    },
}


def _plain(v: object) -> object:
    return [_plain(x) for x in v] if isinstance(v, (list, tuple)) else v


def drop_retired(data: Mapping[str, Any], section: str, where: str) -> dict[str, Any]:
    """``data`` (one section's mapping) without its retired keys; ConfigError naming ``where`` for
    a retired key that holds another value than its neutral one."""
    retired = RETIRED[section]
    out: dict[str, Any] = {}
    for key, value in data.items():
        if key not in retired:
            out[key] = value
        elif _plain(value) != retired[key]:
            raise ConfigError(f"{where}: {section}.{key} = {value!r} is an option this version of cropweed_ros "
                              f"no longer has (only {retired[key]!r}); use the version at git tag "
                              "research-variants for it")
    return out


def drop_retired_train(data: Mapping[str, Any], where: str) -> dict[str, Any]:
    """A training config's mapping with the retired keys of its sections dropped (:func:`drop_retired`)."""
    out = dict(data)
    for section in RETIRED:
        if isinstance(out.get(section), Mapping):
            out[section] = drop_retired(out[section], section, where)
    return out
