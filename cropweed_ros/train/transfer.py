"""Weights of one model as the start of another with other input channels or class order.

What may differ between the two networks (everything else must match): the input channels
(``in_channels``: R, G, B, NIR or R, G, B) and the classes, matched by name. The input size is
no part of a network (it is fully convolutional), so a model of another size needs no mapping.

- **Channels**, in the first convolution: a channel both have keeps its weights; NIR, when the new
  model has none, is **folded into G** (its weights added to G's). The network standardises every
  channel of every image on its own, and on vegetation standardised NIR and standardised G are both
  high, so the folded filter responds to a plant in RGB as the old one did to a plant in RGB+NIR:
  the mapped model on an RGB image equals the old one on R, G, B, NIR=G exactly (tested). A channel
  only the new model has starts at zero weights (the old model's output is kept).
- **Classes**, in the last 1x1 convolution (the head): rows are taken by class name; a class only
  the new model has keeps its fresh initialisation.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch

from ..errors import ConfigError
from ..types import CHANNELS, CLASS_NAMES

__all__ = ["FIRST_CONV", "PREPROCESS_PREFIX", "head_key", "map_state_dict"]

FIRST_CONV = "encoder.first.conv.weight"
#: the preprocessing's per-channel blur kernels: fixed, taken from the new network
PREPROCESS_PREFIX = "encoder.pre."


def head_key(state: Mapping[str, torch.Tensor]) -> str:
    """The prefix of the head (the last ``merge.N`` convolution) in a SequentialFCN state dict."""
    heads = sorted((int(k.split(".")[1]), k.rsplit(".", 1)[0]) for k in state
                   if k.startswith("merge.") and k.endswith(".weight") and state[k].ndim == 4)
    if not heads:
        raise ConfigError("init_from: no head (merge.N convolution) in the weights")
    return heads[-1][1]


def _channel_names(n: int) -> tuple[str, ...]:
    if n == len(CHANNELS):
        return CHANNELS
    if n == 3:
        return CHANNELS[:3]
    raise ConfigError(f"init_from: cannot map {n} input channels by name (R, G, B[, NIR])")


def map_state_dict(src: Mapping[str, torch.Tensor], dst: Mapping[str, torch.Tensor], *,
                   src_classes: Sequence[str] = CLASS_NAMES, dst_classes: Sequence[str] = CLASS_NAMES,
                   source: str = "init_from") -> tuple[dict[str, torch.Tensor], list[str]]:
    """``src`` weights reshaped into the new network's ``dst`` (its fresh state dict): channels and
    classes mapped as the module docstring says. Returns the state dict and what was mapped, in words."""
    out: dict[str, torch.Tensor] = {}
    notes: list[str] = []
    head = head_key(dst)
    missing = sorted(set(dst) - set(src))
    if missing:
        raise ConfigError(f"{source}: its weights lack {len(missing)} of the network's ({missing[0]}, ...)")
    for key, fresh in dst.items():
        old = src[key]
        if key.startswith(PREPROCESS_PREFIX):
            out[key] = fresh.clone()
        elif key == FIRST_CONV and old.shape[1] != fresh.shape[1]:
            out[key], note = _map_channels(old, fresh)
            notes.append(note)
        elif key.startswith(head + ".") and list(src_classes) != list(dst_classes):
            out[key] = _map_classes(old, fresh, src_classes, dst_classes)
        elif old.shape != fresh.shape:
            raise ConfigError(f"{source}: {key} is {tuple(old.shape)} there but {tuple(fresh.shape)} here")
        else:
            out[key] = old.clone()
    if list(src_classes) != list(dst_classes):
        kept = [c for c in dst_classes if c in src_classes]
        notes.append(f"head rows by class name: {', '.join(f'{c} <- row {list(src_classes).index(c)}' for c in kept)}"
                     + "".join(f"; {c} fresh" for c in dst_classes if c not in src_classes))
    return out, notes


def _map_channels(old: torch.Tensor, fresh: torch.Tensor) -> tuple[torch.Tensor, str]:
    have, want = _channel_names(old.shape[1]), _channel_names(fresh.shape[1])
    w = torch.zeros_like(fresh)
    for j, name in enumerate(want):
        if name in have:
            w[:, j] = old[:, have.index(name)]
    dropped = [n for n in have if n not in want]
    if "NIR" in dropped:
        w[:, want.index("G")] += old[:, have.index("NIR")]
    added = [n for n in want if n not in have]
    note = f"first convolution {'+'.join(have)} -> {'+'.join(want)}"
    if dropped:
        note += ": NIR weights folded into G"
    if added:
        note += f": {', '.join(added)} start at zero"
    return w, note


def _map_classes(old: torch.Tensor, fresh: torch.Tensor, src: Sequence[str], dst: Sequence[str]) -> torch.Tensor:
    out = fresh.clone()
    for i, name in enumerate(dst):
        if name in src:
            out[i] = old[list(src).index(name)]
    return out
