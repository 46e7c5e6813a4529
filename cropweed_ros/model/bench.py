"""``cropweed bench``: latency of naive full recomputation vs cached per-frame inference.

Naive: the whole sequence of S frames is encoded and segmented for every new frame. Cached: the
new frame is encoded once and segmented with the S-1 codes kept from earlier frames (what the node
does). Figures are medians over ``--repeats`` runs after a warm-up, on random He-initialised
weights of the default architecture (latency does not depend on the weights).
"""
from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from .. import __version__
from ..errors import ConfigError
from .inference import InferenceOptions, ModelRunner, configure_threads
from .network import NetworkConfig, SequentialFCN, count_parameters
from .profile import count_macs

__all__ = ["add_arguments", "run", "measure", "compare_paths", "PATHS", "TOLERANCE", "BF16_MAX_ABS_PROB"]

#: inference paths compared by ``--paths`` (the first is the reference)
PATHS: dict[str, InferenceOptions] = {
    "script-fp32": InferenceOptions(),  # the default
    "eager-fp32": InferenceOptions(backend="eager"),
    "eager-fp32-cl": InferenceOptions(backend="eager", channels_last=True),
    "eager-bf16-cl": InferenceOptions(backend="eager", precision="bf16", channels_last=True),
}
#: a path may be a default only within this distance of fp32: max |dp| and label agreement
TOLERANCE = {"max_abs_prob": 0.05, "label_agreement": 0.995}
#: the looser bound the opt-in bf16 path is tested against (labels must still agree >= 99.5 %)
BF16_MAX_ABS_PROB = 0.35


def _parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError as err:
        raise ConfigError(f"size must look like 512x384, got {text!r}") from err
    return w, h


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sizes", default="512x384,256x192", help="comma-separated WxH input sizes")
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads (1 is fastest here)")
    p.add_argument("--repeats", type=int, default=5, help="timed runs per measurement (median)")
    p.add_argument("--baseline", action="store_true", help="also time the single-image baseline")
    p.add_argument("--json", help="write the figures to this JSON file")
    p.add_argument("--paths", action="store_true",
                   help="also compare inference paths (fp32/bf16, channels_last, TorchScript) on a model")
    p.add_argument("--model", help="artifact for --paths (default: the shipped model)")


def _median_ms(fn: Callable[[], object], repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1000.0)
    return statistics.median(times)


def measure(net: SequentialFCN, width: int, height: int, repeats: int) -> dict[str, Any]:
    """Median latencies (ms) of the cached and naive paths of ``net`` at ``width`` x ``height``."""
    net = net.eval()
    s, c = net.seq_len, net.cfg.in_channels
    gen = torch.Generator().manual_seed(0)
    frame = torch.rand(1, c, height, width, generator=gen) * 255
    seq = torch.rand(1, s, c, height, width, generator=gen) * 255
    with torch.inference_mode():
        code = net.encode(frame)[-1]
        past = code.unsqueeze(1).expand(1, max(s - 1, 0), *code.shape[1:]).contiguous()
        cached = _median_ms(lambda: net.segment(net.encode(frame), past), repeats)
        naive = _median_ms(lambda: net(seq), max(1, repeats // 2)) if s > 1 else cached
    macs = count_macs(net, width, height)
    return {"size": f"{width}x{height}", "cached_ms": cached, "naive_ms": naive,
            "naive_over_cached": naive / cached, "gmac_cached": macs["cached"] / 1e9,
            "gmac_naive": macs["naive"] / 1e9, "mac_bound_ratio": macs["naive"] / macs["cached"]}


def run(args: argparse.Namespace) -> int:
    threads = configure_threads(args.threads)
    sizes = [_parse_size(t) for t in args.sizes.split(",") if t.strip()]
    variants = [("sequential", NetworkConfig())]
    if args.baseline:
        variants.append(("baseline", NetworkConfig(sequential=False)))
    rows = []
    torch.manual_seed(0)
    for name, cfg in variants:
        net = SequentialFCN(cfg)
        for w, h in sizes:
            r = measure(net, w, h, args.repeats)
            r.update(model=name, parameters=count_parameters(net))
            rows.append(r)
    print(f"cropweed bench: torch {torch.__version__}, {threads} thread(s), fp32 eager, "
          f"{os.cpu_count()} CPU(s), {platform.processor() or platform.machine()}")
    print(f"{'model':<11} {'size':>8} {'params':>8} {'GMAC c/n':>11} {'cached ms':>10} {'naive ms':>9} "
          f"{'naive/cached':>12} {'MAC bound':>9}")
    for r in rows:
        print(f"{r['model']:<11} {r['size']:>8} {r['parameters']:>8,} "
              f"{r['gmac_cached']:>5.2f}/{r['gmac_naive']:<5.2f} {r['cached_ms']:>10.1f} {r['naive_ms']:>9.1f} "
              f"{r['naive_over_cached']:>11.2f}x {r['mac_bound_ratio']:>8.2f}x")
    paths: list[dict[str, Any]] = []
    if args.paths:
        from . import default_model_path
        model = Path(args.model) if args.model else default_model_path()
        for w, h in sizes:
            paths.extend(compare_paths(model, w, h, args.repeats))
        print(f"\ninference paths on {model.name} (cached per-frame; tolerance vs script-fp32: "
              f"max |dp| <= {TOLERANCE['max_abs_prob']}, labels >= {TOLERANCE['label_agreement']:.1%})")
        print(f"{'path':<15} {'size':>8} {'ms':>8} {'speed-up':>9} {'max |dp|':>9} {'labels':>8} {'ok':>4}")
        for r in paths:
            print(f"{r['path']:<15} {r['size']:>8} {r['ms']:>8.1f} {r['speedup']:>8.2f}x "
                  f"{r['max_abs_prob']:>9.4f} {r['label_agreement']:>7.2%} {'yes' if r['within'] else 'NO':>4}")
    if args.json:
        out = {"package_version": __version__, "torch": torch.__version__, "threads": threads,
               "cpu_count": os.cpu_count(), "machine": platform.machine(), "results": rows,
               "paths": paths, "tolerance": TOLERANCE}
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=2))
        print(f"wrote {args.json}")
    return 0


def _frames(width: int, height: int, n: int) -> list[Any]:
    """Simulated bonn2016 frames (synthetic) at the given size, for the tolerance check."""
    from ..sim.config import preset
    from ..sim.simulator import Simulator
    cfg = preset("bonn2016").with_overrides(**{"camera.width": width, "camera.height": height})
    return [f.image for f in Simulator(cfg, seed=11).frames(n)]


def compare_paths(model: Path, width: int, height: int, repeats: int) -> list[dict[str, Any]]:
    """Latency and distance from fp32 of every path in PATHS, cached per-frame, at one size."""
    images = _frames(width, height, 6)
    rows: list[dict[str, Any]] = []
    ref_probs: list[Any] = []
    base_ms = 0.0
    for name, opts in PATHS.items():
        runner = ModelRunner.from_artifact(model, options=opts)
        codes: list[torch.Tensor] = []
        probs = []
        for im in images:
            step = runner.step(im, codes)
            codes = (codes + [step.code])[-(runner.seq_len - 1):] if runner.seq_len > 1 else []
            probs.append(step.probs)
        ms = _median_ms(functools.partial(runner.step, images[-1], codes), repeats)
        if not ref_probs:
            ref_probs, base_ms = probs, ms
        diff = max(float(abs(p - q).max()) for p, q in zip(probs, ref_probs, strict=True))
        agree = sum(float((p.argmax(0) == q.argmax(0)).mean()) for p, q in zip(probs, ref_probs, strict=True)) / len(probs)
        rows.append({"path": name, "size": f"{width}x{height}", "ms": ms, "speedup": base_ms / ms,
                     "max_abs_prob": diff, "label_agreement": agree,
                     "within": diff <= TOLERANCE["max_abs_prob"] and agree >= TOLERANCE["label_agreement"]})
    return rows
