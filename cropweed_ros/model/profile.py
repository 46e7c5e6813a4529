"""Static cost of a network: parameters and multiply-accumulates per frame, counted with hooks."""
from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator
from typing import Any

import torch
from torch import nn

from .network import ConvLayer, DenseBlock, SequentialFCN

__all__ = ["count_macs", "roofline_counts", "machine_peaks"]


def _conv_macs(mod: nn.Module, out: torch.Tensor) -> int:
    assert isinstance(mod, (nn.Conv2d, nn.Conv3d, nn.ConvTranspose2d))
    k = math.prod(mod.kernel_size)
    if isinstance(mod, nn.ConvTranspose2d):
        # every input pixel scatters a k-tap kernel to every output channel
        return out.numel() // math.prod(mod.stride) * mod.in_channels // mod.groups * k // 1
    return out.numel() * (mod.in_channels // mod.groups) * k


_CONVS = (nn.Conv2d, nn.Conv3d, nn.ConvTranspose2d)
Hook = Callable[[nn.Module, Any, Any], None]


@contextlib.contextmanager
def _hooked(net: SequentialFCN, hooks: list[tuple[type | tuple[type, ...], Hook]]) -> Iterator[None]:
    """``net`` in eval mode without autograd, with forward hooks on the modules of the given types."""
    handles = [m.register_forward_hook(fn) for m in net.modules() for types, fn in hooks if isinstance(m, types)]
    try:
        with torch.no_grad():
            net.eval()
            yield
    finally:
        for h in handles:
            h.remove()


def _encode_blank(net: SequentialFCN, width: int, height: int) -> list[torch.Tensor]:
    return net.encode(torch.zeros(1, net.cfg.in_channels, height, width))


def _segment_blank(net: SequentialFCN, feats: list[torch.Tensor]) -> None:
    net.segment(feats, torch.zeros(1, max(net.seq_len - 1, 0), *feats[-1].shape[1:]))


def count_macs(net: SequentialFCN, width: int, height: int) -> dict[str, int]:
    """MACs of one cached step (encode + segment) and of naive recomputation over S frames."""
    total = [0]

    def hook(mod: nn.Module, _inp: object, out: torch.Tensor) -> None:
        total[0] += _conv_macs(mod, out)

    with _hooked(net, [(_CONVS, hook)]):
        feats = _encode_blank(net, width, height)
        encode = total[0]
        _segment_blank(net, feats)
        cached = total[0]
        total[0] = 0
        net(torch.zeros(1, net.seq_len, net.cfg.in_channels, height, width))
        naive = total[0]
    return {"encode": encode, "cached": cached, "naive": naive}


def roofline_counts(net: SequentialFCN, width: int, height: int) -> dict[str, float]:
    """What one cached step must compute and move, for a roofline-style bound.

    * ``macs``: multiply-accumulates of every conv.
    * ``lane_macs``: the same with each conv's output channels rounded up to 16, what AVX-512
      kernels that vectorise over output channels (oneDNN's) execute: a 4-channel conv uses a
      quarter of the lanes.
    * ``bytes_min``: fp32 bytes if every conv reads its input once and writes its output once
      (BatchNorm/ReLU fused, concatenations free): the floor of any layer-by-layer execution.
    * ``bytes_eager``: estimate for the eager network: on top of ``bytes_min`` every ReLU and
      BatchNorm reads and writes its map and every concatenation is copied (read + write).
    """
    acc = {"macs": 0, "lane_macs": 0, "bytes_min": 0, "bytes_eager": 0}

    def conv_hook(mod: nn.Module, inp: tuple[torch.Tensor, ...], out: torch.Tensor) -> None:
        macs = _conv_macs(mod, out)
        cout = out.shape[1]
        acc["macs"] += macs
        acc["lane_macs"] += macs * (math.ceil(cout / 16) * 16) // cout
        moved = 4 * (inp[0].numel() + out.numel())
        acc["bytes_min"] += moved
        acc["bytes_eager"] += moved

    def layer_hook(mod: nn.Module, inp: tuple[torch.Tensor, ...], out: torch.Tensor) -> None:
        acc["bytes_eager"] += 4 * 4 * out.numel()  # ReLU and BN: read + write each

    def block_hook(mod: nn.Module, inp: tuple[torch.Tensor, ...], out: torch.Tensor) -> None:
        # layer i's input is a fresh concatenation of the block input and i outputs; plus the output's
        assert isinstance(mod, DenseBlock)
        c, g = inp[0].shape[1], mod.out_channels - (inp[0].shape[1] if mod.keep_input else 0)
        per = inp[0].numel() // c
        g //= max(len(mod.layers), 1)
        copied = sum(c + i * g for i in range(1, len(mod.layers))) + out.shape[1]
        acc["bytes_eager"] += 2 * 4 * per * copied

    with _hooked(net, [(_CONVS, conv_hook), (ConvLayer, layer_hook), (DenseBlock, block_hook)]):
        _segment_blank(net, _encode_blank(net, width, height))
    return {k: float(v) for k, v in acc.items()}


def cpu_model() -> str:
    """The CPU's model name and vector extensions (from /proc/cpuinfo on Linux, else
    ``platform.processor()``): benchmark figures compare only on the same kind of CPU (oneDNN takes
    other paths on AVX2 than on AVX-512 / AMX machines)."""
    import platform
    fields: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                key, _, value = line.partition(":")
                fields.setdefault(key.strip(), value.strip())
                if "model name" in fields and "flags" in fields:
                    break
    except OSError:
        pass
    name = fields.get("model name") or platform.processor() or platform.machine()
    have = set(fields.get("flags", "").split())
    isa = [f for f in ("avx2", "avx512f", "avx512_bf16", "amx_bf16") if f in have]
    return f"{name} ({', '.join(isa)})" if isa else name


def machine_peaks(seconds: float = 0.5) -> dict[str, float]:
    """Measured fp32 GEMM rate (GMAC/s) and copy bandwidth (GB/s, read + write) at the current
    torch thread count: the two roofs."""
    a, b = torch.randn(1024, 1024), torch.randn(1024, 1024)
    x = torch.randn(32 * 1024 * 1024)  # 128 MB: far beyond any cache
    y = torch.empty_like(x)

    def rate(fn: Any, work: float) -> float:
        fn()
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds / 2 or n < 2:
            fn()
            n += 1
        return work * n / (time.perf_counter() - t0)

    gmac = rate(lambda: a @ b, 1024 ** 3 / 1e9)
    gbs = rate(lambda: y.copy_(x), 2 * 4 * x.numel() / 1e9)
    return {"gmac_per_s": gmac, "gb_per_s": gbs}
