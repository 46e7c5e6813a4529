"""Latency measurements of the inference paths: naive full recomputation vs cached per-frame
inference, and every path of :data:`PATHS` side by side (what ``cropweed bench`` reports,
:mod:`cropweed_ros.commands.bench`).

Naive: the whole sequence of S frames is encoded and segmented for every new frame. Cached: the
new frame is encoded once and segmented with the S-1 codes kept from earlier frames (what the node
does). Figures are medians over a number of runs after a warm-up.
"""
from __future__ import annotations

import functools
import os
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import torch

from .fused import fuse_network
from .inference import InferenceOptions, ModelRunner
from .network import SequentialFCN, onednn_dilated_convs
from .profile import count_macs, roofline_counts

__all__ = ["measure", "roofline", "compare_paths", "default_path", "median_ms", "runner_step_ms", "PATHS",
           "ONEDNN_DILATED", "TOLERANCE", "BF16_MAX_ABS_PROB"]

#: inference paths compared by ``--paths``: options and intra-op threads (None: ``--threads``).
#: The first is the reference every ratio and distance is taken against.
PATHS: dict[str, tuple[InferenceOptions, int | None]] = {
    "eager-fp32": (InferenceOptions(backend="eager"), None),
    "script-fp32": (InferenceOptions(backend="script"), None),
    "fused-fp32": (InferenceOptions(backend="fused"), None),
    "eager-fp32-cl": (InferenceOptions(backend="eager", channels_last=True), None),
    "eager-bf16-cl": (InferenceOptions(backend="eager", precision="bf16", channels_last=True), None),
    "fused-fp32-2thr": (InferenceOptions(backend="fused"), 2),
    # the eager network with its dilated convs run as dilated convs (oneDNN), not as dense convs on
    # sub-grids (network.dilated_conv, the package's way): what that rewrite saves on this CPU
    "eager-fp32-dilated": (InferenceOptions(backend="eager"), None),
}
#: paths that switch the dense sub-grid form of the dilated convs off
ONEDNN_DILATED = {"eager-fp32-dilated"}
#: a path may be a default only within this distance of fp32: max |dp| and label agreement
TOLERANCE = {"max_abs_prob": 0.05, "label_agreement": 0.995}
#: the looser bound the opt-in bf16 path is tested against (labels must still agree >= 99.5 %)
BF16_MAX_ABS_PROB = 0.35


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``fn`` over ``repeats`` calls after one warm-up call, in ms."""
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1000.0)
    return statistics.median(times)


def runner_step_ms(runner: ModelRunner, images: Sequence[Any], steps: int) -> list[float]:
    """Latency (ms) of ``steps`` cached ``ModelRunner.step`` calls with a full history, cycling
    ``images``; the steps that fill the history first (and one more, a warm-up) are not timed."""
    need = max(runner.seq_len - 1, 0)
    codes: list[Any] = []
    times: list[float] = []
    for i in range(steps + need + 1):
        image = images[i % len(images)]
        t0 = time.perf_counter()
        step = runner.step(image, codes)
        ms = (time.perf_counter() - t0) * 1e3
        if i > need:
            times.append(ms)
        codes = (codes + [step.code])[-need:] if need else []
    return times


def default_path(device: str = "cpu") -> str:
    """The :data:`PATHS` name of what ``InferenceOptions()`` runs on ``device``."""
    backend = InferenceOptions().resolved(device).backend
    return f"{backend}-fp32"


def measure(net: SequentialFCN, width: int, height: int, repeats: int, path: str = "fused") -> dict[str, Any]:
    """Median latencies (ms) of the cached and naive computation of ``net`` at ``width`` x ``height``
    on the ``path`` 'eager' (the network as trained) or 'fused' (:mod:`.fused`, the CPU default)."""
    net = net.eval()
    module: Any = fuse_network(net) if path == "fused" else net
    s, c = net.seq_len, net.cfg.in_channels
    gen = torch.Generator().manual_seed(0)
    frame = torch.rand(1, c, height, width, generator=gen) * 255
    seq = torch.rand(1, s, c, height, width, generator=gen) * 255
    with torch.inference_mode():
        code = module.encode(frame)[-1]
        past = code.unsqueeze(1).expand(1, max(s - 1, 0), *code.shape[1:]).contiguous()
        cached = median_ms(lambda: module.segment(module.encode(frame), past), repeats)
        naive = median_ms(lambda: module(seq), max(1, repeats // 2)) if s > 1 else cached
    macs = count_macs(net, width, height)
    return {"path": path, "size": f"{width}x{height}", "cached_ms": cached, "naive_ms": naive,
            "naive_over_cached": naive / cached, "gmac_cached": macs["cached"] / 1e9,
            "gmac_naive": macs["naive"] / 1e9, "mac_bound_ratio": macs["naive"] / macs["cached"]}


def roofline(net: SequentialFCN, width: int, height: int, peaks: dict[str, float], fused_ms: float) -> dict[str, Any]:
    """Compute and memory bounds of one cached step against the fused path's measured time."""
    c = roofline_counts(net, width, height)
    compute_ms = c["lane_macs"] / 1e9 / peaks["gmac_per_s"] * 1e3
    memory_ms = c["bytes_min"] / 1e9 / peaks["gb_per_s"] * 1e3
    return {"size": f"{width}x{height}", **c, **peaks, "compute_ms": compute_ms, "memory_ms": memory_ms,
            "eager_memory_ms": c["bytes_eager"] / 1e9 / peaks["gb_per_s"] * 1e3,
            "fused_ms": fused_ms, "bound_ms": max(compute_ms, memory_ms)}


def compare_paths(model: Path, images: Sequence[Any], repeats: int, threads: int = 1) -> list[dict[str, Any]]:
    """Latency and distance from the first path of every path in PATHS, cached per-frame, on
    ``images`` (H x W x C frames of one size, in drive order); paths wanting more threads than the
    machine has are left out."""
    height, width = images[0].shape[:2]
    rows: list[dict[str, Any]] = []
    ref_probs: list[Any] = []
    base_ms = 0.0
    default = default_path()
    for name, (opts, want) in PATHS.items():
        n = threads if want is None else want
        if n > (os.cpu_count() or 1) or (want is not None and want == threads):
            continue
        runner = ModelRunner.from_artifact(model, options=opts)
        if name in ONEDNN_DILATED:
            onednn_dilated_convs(runner.module)
        codes: list[torch.Tensor] = []
        probs = []
        for im in images:
            step = runner.step(im, codes)
            codes = (codes + [step.code])[-(runner.seq_len - 1):] if runner.seq_len > 1 else []
            probs.append(step.probs)
        torch.set_num_threads(n)
        try:
            ms = median_ms(functools.partial(runner.step, images[-1], codes), repeats)
        finally:
            torch.set_num_threads(threads)
        if not ref_probs:
            ref_probs, base_ms = probs, ms
        diff = max(float(abs(p - q).max()) for p, q in zip(probs, ref_probs, strict=True))
        agree = sum(float((p.argmax(0) == q.argmax(0)).mean()) for p, q in zip(probs, ref_probs, strict=True)) / len(probs)
        rows.append({"path": name, "threads": n, "default": name == default and n == threads,
                     "size": f"{width}x{height}", "ms": ms, "speedup": base_ms / ms,
                     "max_abs_prob": diff, "label_agreement": agree,
                     "within": diff <= TOLERANCE["max_abs_prob"] and agree >= TOLERANCE["label_agreement"]})
    return rows
