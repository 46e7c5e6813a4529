"""GPU inference benchmark (run it where a CUDA GPU exists; it exits with a message elsewhere).

Measures cached per-frame inference of the default architecture at 512x384 (and 256x192) on the GPU
for fp32, bf16 and fp16 autocast, channels_last, the fused and TorchScript fp32 paths, and CUDA graphs capture of the whole cached step,
with the distance of each path from fp32. Prints a table and writes JSON (``--json``).

    python scripts/bench_gpu.py --json bench_gpu.json [--model models/cropweed_bonn2016_seq.pt]
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch

from cropweed_ros.model.artifact import DeployModule
from cropweed_ros.model.fused import fuse_network
from cropweed_ros.model.inference import InferenceOptions, ModelRunner, to_channels_last
from cropweed_ros.model.network import NetworkConfig, SequentialFCN


def _time(fn, n: int) -> float:
    for _ in range(3):
        fn()
    torch.cuda.synchronize()
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        torch.cuda.synchronize()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts) * 1000.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, help="artifact (default: random weights of the default architecture)")
    ap.add_argument("--sizes", default="512x384,256x192")
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    if not torch.cuda.is_available():
        print("bench_gpu: no CUDA device here; run this on a GPU machine", file=sys.stderr)
        return 2
    dev = torch.device("cuda")
    torch.backends.cudnn.benchmark = True
    rows = []
    for size in args.sizes.split(","):
        w, h = (int(v) for v in size.split("x"))
        x = torch.rand(1, 4, h, w, device=dev) * 255
        ref = None
        variants = [(p, cl, "eager") for p in ("fp32", "bf16", "fp16") for cl in (False, True)]
        for prec, cl, backend in variants + [("fp32", False, "fused"), ("fp32", False, "script")]:
            opts = InferenceOptions(backend=backend, precision=prec, channels_last=cl)  # type: ignore[arg-type]
            if args.model:
                runner = ModelRunner.from_artifact(args.model, "cuda", options=opts)
                module = runner.module
            else:
                torch.manual_seed(0)
                net = SequentialFCN(NetworkConfig()).to(dev).eval()
                module = fuse_network(net) if backend == "fused" else DeployModule(net)
                if backend == "script":
                    module = torch.jit.script(module)
                if cl:
                    to_channels_last(module)
            xin = x.contiguous(memory_format=torch.channels_last) if cl else x
            dtype = {"bf16": torch.bfloat16, "fp16": torch.float16}.get(prec)

            def step(module: torch.nn.Module = module, xin: torch.Tensor = xin,
                     dtype: torch.dtype | None = dtype) -> torch.Tensor:
                with torch.inference_mode(), torch.autocast("cuda", dtype=dtype or torch.float32,
                                                            enabled=dtype is not None):
                    feats = module.encode(xin)
                    past = feats[-1].unsqueeze(1).expand(1, 4, *feats[-1].shape[1:])
                    return module.segment(feats, past)

            out = step().float()
            ref = out if ref is None else ref
            ms = _time(step, args.repeats)
            graph_ms = None
            try:
                g = torch.cuda.CUDAGraph()
                s = torch.cuda.Stream()
                s.wait_stream(torch.cuda.current_stream())
                with torch.cuda.stream(s):
                    step()
                torch.cuda.current_stream().wait_stream(s)
                with torch.cuda.graph(g):
                    step()
                graph_ms = _time(g.replay, args.repeats)
            except RuntimeError as err:  # capture can fail for some ops/versions
                print(f"  CUDA graph capture failed for {prec} cl={cl}: {err}", file=sys.stderr)
            rows.append({"size": size, "backend": backend, "precision": prec, "channels_last": cl, "ms": ms,
                         "fps": 1000.0 / ms, "graph_ms": graph_ms,
                         "graph_fps": None if graph_ms is None else 1000.0 / graph_ms,
                         "max_abs_prob": float((out - ref).abs().max())})
            r = rows[-1]
            print(f"{size:>8} {backend:>6} {prec:>5} cl={int(cl)}  {ms:7.2f} ms ({r['fps']:6.0f} fps)  "
                  f"graph {graph_ms or float('nan'):7.2f} ms  max|dp| {r['max_abs_prob']:.4f}")
    if args.json:
        args.json.write_text(json.dumps({"device": torch.cuda.get_device_name(0), "torch": torch.__version__,
                                         "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
