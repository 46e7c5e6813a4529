"""Static cost of a network: parameters and multiply-accumulates per frame, counted with hooks."""
from __future__ import annotations

import math

import torch
from torch import nn

from .network import SequentialFCN

__all__ = ["count_macs"]


def _conv_macs(mod: nn.Module, out: torch.Tensor) -> int:
    assert isinstance(mod, (nn.Conv2d, nn.Conv3d, nn.ConvTranspose2d))
    k = math.prod(mod.kernel_size)
    if isinstance(mod, nn.ConvTranspose2d):
        # every input pixel scatters a k-tap kernel to every output channel
        return out.numel() // math.prod(mod.stride) * mod.in_channels // mod.groups * k // 1
    return out.numel() * (mod.in_channels // mod.groups) * k


def count_macs(net: SequentialFCN, width: int, height: int) -> dict[str, int]:
    """MACs of one cached step (encode + segment) and of naive recomputation over S frames."""
    total = [0]

    def hook(mod: nn.Module, _inp: object, out: torch.Tensor) -> None:
        total[0] += _conv_macs(mod, out)

    handles = [m.register_forward_hook(hook) for m in net.modules()
               if isinstance(m, (nn.Conv2d, nn.Conv3d, nn.ConvTranspose2d))]
    c = net.cfg.in_channels
    try:
        with torch.no_grad():
            net.eval()
            x = torch.zeros(1, c, height, width)
            feats = net.encode(x)
            encode = total[0]
            past = torch.zeros(1, max(net.seq_len - 1, 0), *feats[-1].shape[1:])
            net.segment(feats, past)
            cached = total[0]
            total[0] = 0
            net(torch.zeros(1, net.seq_len, c, height, width))
            naive = total[0]
    finally:
        for h in handles:
            h.remove()
    return {"encode": encode, "cached": cached, "naive": naive}
