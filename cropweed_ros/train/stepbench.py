"""The cost of one training step: forward + backward + Adam on a batch of sequences, with gradients
through every frame (``past_frames: backprop``), with the past frames under ``no_grad``, and (for a
network with dilated convs) with gradients through every frame but the dilated convs run as oneDNN
runs them rather than as dense convs on sub-grids (``backprop_onednn_dilated``: what
:func:`cropweed_ros.model.network.dilated_conv` saves).

Used by ``cropweed bench`` (beside inference) and ``scripts/bench_train_step.py``. The variants are
interleaved (``repeats`` rounds) so that a noisy machine affects both alike; the figures are medians
after two untimed warm-up steps per round. Input is random uint8-range data: the cost of a step does
not depend on the images.
"""
from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import torch
from torch import nn

from ..model.network import NetworkConfig, SequentialFCN, onednn_dilated_convs
from .loop import PastNoGrad

__all__ = ["measure_train_step", "timed_steps", "VARIANTS"]

VARIANTS = ("backprop", "no_grad", "backprop_onednn_dilated")


def measure_train_step(network: NetworkConfig, width: int, height: int, *, batch: int = 2, steps: int = 5,
                       repeats: int = 2, class_weights: tuple[float, ...] = (1.0, 10.0, 10.0),
                       tick: Callable[[], None] | None = None) -> dict[str, Any]:
    """Median seconds per step of each variant (``tick`` is called after every timed step)."""
    if steps < 1 or repeats < 1 or batch < 1:
        raise ValueError("steps, repeats and batch must be >= 1")
    torch.manual_seed(0)
    net = SequentialFCN(network).train()
    models: dict[str, nn.Module] = {"backprop": net}
    if network.sequential:
        models["no_grad"] = PastNoGrad(net)
    plain = SequentialFCN(network).train()
    if onednn_dilated_convs(plain):
        plain.load_state_dict(net.state_dict())
        models["backprop_onednn_dilated"] = plain
    opts = {name: torch.optim.Adam((plain if name == "backprop_onednn_dilated" else net).parameters(), lr=1e-4)
            for name in models}
    weights = torch.tensor(class_weights[:network.num_classes], dtype=torch.float32)
    loss_fn = nn.CrossEntropyLoss(weight=weights)
    s = network.seq_len if network.sequential else 1
    gen = torch.Generator().manual_seed(0)
    x = torch.rand(batch, s, network.in_channels, height, width, generator=gen) * 255
    y = torch.randint(0, network.num_classes, (batch, height, width), generator=gen)
    times: dict[str, list[float]] = {k: [] for k in models}
    for _ in range(repeats):
        for name, model in models.items():
            for i in range(steps + 2):
                t0 = time.perf_counter()
                opt = opts[name]
                loss = loss_fn(model(x), y)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                if i >= 2:
                    times[name].append(time.perf_counter() - t0)
                    if tick is not None:
                        tick()
    med = {k: statistics.median(v) for k, v in times.items()}
    out: dict[str, Any] = {"size": f"{width}x{height}", "batch": batch, "seq_len": s,
                           "sequential": network.sequential, "timed_steps": steps * repeats,
                           "s_per_step": med, "steps_per_s": {k: 1.0 / v for k, v in med.items()}}
    if "no_grad" in med:
        out["ratio_no_grad_to_backprop"] = med["no_grad"] / med["backprop"]
    if "backprop_onednn_dilated" in med:
        out["ratio_onednn_dilated_to_backprop"] = med["backprop_onednn_dilated"] / med["backprop"]
    return out


def timed_steps(network: NetworkConfig, steps: int, repeats: int) -> int:
    """How many ``tick`` calls :func:`measure_train_step` makes (for a progress bar)."""
    dilated = any(d > 1 for d in network.seq_dilations)
    return steps * repeats * ((2 if network.sequential else 1) + int(dilated))
