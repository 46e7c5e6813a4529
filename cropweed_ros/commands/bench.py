"""``cropweed bench``: latency of naive full recomputation vs cached per-frame inference, and of
every inference path side by side (``--paths``).

Naive: the whole sequence of S frames is encoded and segmented for every new frame. Cached: the
new frame is encoded once and segmented with the S-1 codes kept from earlier frames (what the node
does). The first table times both for the eager network and the fused path (the CPU default), on
random He-initialised weights of the default architecture (latency does not depend on the
weights). ``--paths`` times each path of :data:`~cropweed_ros.model.bench.PATHS` on a trained model,
cached per-frame, with its ratio against eager fp32 and its distance from eager fp32 on simulated
(synthetic) frames. The last table is the cost of a training step (forward + backward + Adam) of the
model's network at its training size, with gradients through every frame and with the past frames
under no_grad (:mod:`cropweed_ros.train.stepbench`). Figures are medians over ``--repeats`` runs
after a warm-up. The options are parsed without torch (``--help`` stays fast); the measuring is
:mod:`cropweed_ros.model.bench`.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
from pathlib import Path
from typing import Any

from .. import __version__
from ..config import parse_size
from ..errors import ConfigError

__all__ = ["add_arguments", "run", "parse_threads", "sim_frames"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sizes", default="512x384,256x192", help="comma-separated WxH input sizes")
    p.add_argument("--threads", default="1,2",
                   help="comma-separated torch intra-op thread counts, timed side by side (counts above the "
                        "machine's CPUs are left out); the first one times --paths and the training step")
    p.add_argument("--repeats", type=int, default=5, help="timed runs per measurement (median)")
    p.add_argument("--baseline", action="store_true", help="also time the single-image baseline")
    p.add_argument("--json", help="write the figures to this JSON file")
    p.add_argument("--paths", action="store_true",
                   help="also compare inference paths (fp32/bf16, channels_last, TorchScript) on a model")
    p.add_argument("--model", help="artifact for --paths and the training step (default: the shipped model)")
    p.add_argument("--train-steps", type=int, default=4,
                   help="timed training steps per variant and round (0: no training-step figure)")
    p.add_argument("--train-size",
                   help="WxH of the training step (default: the model's input size, as it was trained)")
    p.add_argument("--train-batch", type=int, default=2, help="sequences per training batch")
    p.add_argument("--arch", choices=("reference", "model"), default="reference",
                   help="network of the naive/cached and roofline tables (random weights): reference = the "
                        "default NetworkConfig(), the paper-size network of docs/performance.md; model = the "
                        "--model artifact's network")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def parse_threads(text: str | int) -> list[int]:
    """``--threads``: '1,2' -> [1, 2], counts above the machine's CPUs left out (at least one kept)."""
    try:
        counts = [int(t) for t in str(text).split(",") if t.strip()]
    except ValueError as err:
        raise ConfigError(f"--threads: expected comma-separated integers, got {text!r}") from err
    if not counts or min(counts) < 1:
        raise ConfigError(f"--threads: expected counts >= 1, got {text!r}")
    cpus = os.cpu_count() or 1
    return [n for n in dict.fromkeys(counts) if n <= cpus] or [min(counts[0], cpus)]


def sim_frames(width: int, height: int, n: int) -> list[Any]:
    """Simulated bonn2016 frames (synthetic) at the given size, for the tolerance check."""
    from ..sim.config import preset
    from ..sim.simulator import Simulator
    cfg = preset("bonn2016").with_overrides(**{"camera.width": width, "camera.height": height})
    return [f.image for f in Simulator(cfg, seed=11).frames(n)]


def run(args: argparse.Namespace) -> int:
    import torch

    from ..model.bench import PATHS, TOLERANCE, compare_paths, default_path, measure, roofline
    from ..model.inference import configure_threads
    from ..model.network import NetworkConfig, SequentialFCN, count_parameters
    from ..model.profile import cpu_model, machine_peaks
    counts = parse_threads(args.threads)
    threads = configure_threads(counts[0])
    sizes = [parse_size(t) for t in args.sizes.split(",") if t.strip()]
    from ..model import default_model_path
    from ..model.artifact import read_metadata
    model = Path(args.model) if args.model else default_model_path()
    arch = getattr(args, "arch", "reference")
    train_steps = int(getattr(args, "train_steps", 0) or 0)
    model_meta = read_metadata(model) if arch == "model" or train_steps > 0 else None
    arch_cfg = model_meta.network if arch == "model" and model_meta is not None else NetworkConfig()
    variants = [("sequential", arch_cfg)]
    if args.baseline:
        variants.append(("baseline", dataclasses.replace(arch_cfg, sequential=False)))
    rows = []
    roof = []
    from tqdm import tqdm

    from ..train.stepbench import measure_train_step, timed_steps
    meta = model_meta if train_steps > 0 else None
    if meta is not None:
        tw, th = (parse_size(args.train_size) if getattr(args, "train_size", None)
                  else (meta.input_width, meta.input_height))
    n_train = timed_steps(meta.network, train_steps, 2) if meta is not None else 0
    bar = tqdm(total=len(counts) * len(variants) * len(sizes) * 2 + n_train, unit="step", desc="bench",
               disable=getattr(args, "no_progress", False), dynamic_ncols=True)
    peaks_at: dict[int, dict[str, float]] = {}
    for n in counts:
        torch.set_num_threads(n)
        peaks_at[n] = machine_peaks()
        torch.manual_seed(0)
        for name, cfg in variants:
            net = SequentialFCN(cfg)
            for w, h in sizes:
                for path in ("eager", "fused"):
                    bar.set_postfix_str(f"{name} {path} {w}x{h} {n} thr")
                    r = measure(net, w, h, args.repeats, path)
                    r.update(model=name, parameters=count_parameters(net), threads=n)
                    r["of_roofline"] = roofline(net, w, h, peaks_at[n], r["cached_ms"])["bound_ms"] / r["cached_ms"]
                    rows.append(r)
                    bar.update(1)
                if name == "sequential":
                    roof.append({**roofline(net, w, h, peaks_at[n], rows[-1]["cached_ms"]), "threads": n})
    torch.set_num_threads(threads)
    train: dict[str, Any] | None = None
    if meta is not None:
        bar.set_postfix_str(f"training step {tw}x{th}")
        train = measure_train_step(meta.network, tw, th, batch=args.train_batch, steps=train_steps, repeats=2,
                                   tick=lambda: bar.update(1))
        train["model"] = str(model)
    bar.close()
    print(f"cropweed bench: torch {torch.__version__}, {'/'.join(map(str, counts))} thread(s), fp32, "
          f"{os.cpu_count()} CPU(s), {cpu_model()}")
    net_text = (f"the network of {model.name}" if arch == "model"
                else f"the reference network (NetworkConfig() defaults; --arch model for {model.name}'s)")
    print(f"naive vs cached, random weights of {net_text}:")
    print(f"{'model':<11} {'path':<6} {'thr':>3} {'size':>8} {'params':>8} {'GMAC c/n':>11} {'cached ms':>10} "
          f"{'naive ms':>9} {'naive/cached':>12} {'MAC bound':>9} {'of roof':>7}")
    for r in rows:
        print(f"{r['model']:<11} {r['path']:<6} {r['threads']:>3} {r['size']:>8} {r['parameters']:>8,} "
              f"{r['gmac_cached']:>5.2f}/{r['gmac_naive']:<5.2f} {r['cached_ms']:>10.1f} {r['naive_ms']:>9.1f} "
              f"{r['naive_over_cached']:>11.2f}x {r['mac_bound_ratio']:>8.2f}x {r['of_roofline']:>7.0%}")
    roofs = ", ".join(f"{n} thr {p['gmac_per_s']:.0f} GMAC/s, {p['gb_per_s']:.1f} GB/s" for n, p in peaks_at.items())
    print(f"\nroofline (cached step, sequential model; measured here, fp32 GEMM and copy: {roofs})")
    print(f"{'thr':>3} {'size':>8} {'GMAC':>6} {'lane GMAC':>9} {'MB min':>7} {'MB eager':>8} {'compute ms':>10} "
          f"{'memory ms':>9} {'fused ms':>8} {'of max':>6} {'of sum':>6}")
    for q in roof:
        print(f"{q['threads']:>3} {q['size']:>8} {q['macs'] / 1e9:>6.2f} {q['lane_macs'] / 1e9:>9.2f} "
              f"{q['bytes_min'] / 1e6:>7.0f} "
              f"{q['bytes_eager'] / 1e6:>8.0f} {q['compute_ms']:>10.1f} {q['memory_ms']:>9.1f} {q['fused_ms']:>8.1f} "
              f"{q['bound_ms'] / q['fused_ms']:>6.0%} {(q['compute_ms'] + q['memory_ms']) / q['fused_ms']:>6.0%}")
    print("  lane GMAC: output channels rounded up to 16 (AVX-512 kernels vectorise over them; most convs "
          "here have 4-12). MB min: each conv reads its input and writes its output once. of max / of sum: "
          "the bound max(compute, memory) or compute + memory (phases that do not overlap) over the fused time; "
          "of roof (first table): the same max bound over that path's cached time.")
    if train is not None:
        b = train["s_per_step"]["backprop"]
        print(f"\ntraining step of {model.name}'s network (forward + backward + Adam, batch {train['batch']} x "
              f"S={train['seq_len']} at {train['size']}, {threads} thread(s), median of {train['timed_steps']}):")
        print(f"  gradients through every frame (backprop): {b:.3f} s/step ({1 / b:.2f} steps/s)")
        if "no_grad" in train["s_per_step"]:
            n = train["s_per_step"]["no_grad"]
            print(f"  past frames under no_grad:                {n:.3f} s/step ({1 / n:.2f} steps/s), "
                  f"{train['ratio_no_grad_to_backprop']:.2f}x the backprop step")
        if "backprop_onednn_dilated" in train["s_per_step"]:
            o = train["s_per_step"]["backprop_onednn_dilated"]
            print(f"  dilated convs as oneDNN runs them:        {o:.3f} s/step ({1 / o:.2f} steps/s), "
                  f"{train['ratio_onednn_dilated_to_backprop']:.2f}x the backprop step (which runs them as "
                  "dense convs on sub-grids)")
    paths: list[dict[str, Any]] = []
    if args.paths:
        model_net = SequentialFCN((model_meta or read_metadata(model)).network)
        for w, h in sizes:
            for r in compare_paths(model, sim_frames(w, h, 6), args.repeats, threads):
                if r["threads"] not in peaks_at:
                    torch.set_num_threads(r["threads"])
                    peaks_at[r["threads"]] = machine_peaks()
                    torch.set_num_threads(threads)
                r["of_roofline"] = roofline(model_net, w, h, peaks_at[r["threads"]], r["ms"])["bound_ms"] / r["ms"]
                paths.append(r)
        ref = next(iter(PATHS))
        print(f"\ninference paths on {model.name} (cached per-frame; speed-up and tolerance vs {ref}: "
              f"max |dp| <= {TOLERANCE['max_abs_prob']}, labels >= {TOLERANCE['label_agreement']:.1%} "
              "on synthetic frames)")
        print(f"{'path':<16} {'thr':>3} {'size':>8} {'ms':>8} {'speed-up':>9} {'of roof':>7} {'max |dp|':>9} "
              f"{'labels':>8} {'within':>6}")
        for r in paths:
            mark = "  <- default" if r["default"] else ""
            print(f"{r['path']:<16} {r['threads']:>3} {r['size']:>8} {r['ms']:>8.1f} {r['speedup']:>8.2f}x "
                  f"{r['of_roofline']:>7.0%} {r['max_abs_prob']:>9.2g} {r['label_agreement']:>7.2%} "
                  f"{'yes' if r['within'] else 'NO':>6}{mark}")
        print("  of roof: the fp32 roofline bound max(compute, memory) of the model's network at that thread "
              "count over the path's time (bf16 has other roofs: read its share as fp32-equivalent)")
        for size in dict.fromkeys(r["size"] for r in paths):
            same = [r for r in paths if r["size"] == size and r["within"] and r["threads"] == threads]
            best = min(same, key=lambda r: r["ms"])
            print(f"{size}: fastest within tolerance at {threads} thread(s): {best['path']}"
                  + ("" if best["default"] else f" (the default is {default_path()})"))
    if args.json:
        out = {"package_version": __version__, "torch": torch.__version__, "threads": threads,
               "thread_counts": counts, "peaks": {str(n): p for n, p in peaks_at.items()},
               "cpu_count": os.cpu_count(), "machine": platform.machine(), "cpu": cpu_model(),
               "results_network": str(model) if arch == "model" else "NetworkConfig()", "results": rows,
               "roofline": roof, "paths": paths, "tolerance": TOLERANCE,
               "training_step": train}
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=2))
        print(f"wrote {args.json}")
    return 0
