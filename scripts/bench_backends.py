"""Other inference engines against the package's own paths, cached per-frame, CPU, one run.

Answers "would OpenVINO, ONNX Runtime or torch.compile be a better default than the fused path?"
Each engine runs the same trained model (encode + segment, S-1 cached codes) at each size; the
figures are medians (and minima) of interleaved runs, ratios against eager fp32 as in
``cropweed bench --paths``; the distance from eager fp32 is measured on simulated (synthetic)
bonn2016 frames. Engines that are not installed are reported as such, not skipped silently:

    pip install openvino onnxruntime onnx onnxscript    # optional, only for this script
    python scripts/bench_backends.py --json docs/bench_backends.json [--compile]

torch.compile (inductor, freezing) needs a C++ compiler and takes minutes at 512x384, so it only
runs with ``--compile``.
"""
from __future__ import annotations

import argparse
import io
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from cropweed_ros.model import default_model_path
from cropweed_ros.model.bench import TOLERANCE, _frames
from cropweed_ros.model.inference import InferenceOptions, ModelRunner, configure_threads

Step = Callable[[np.ndarray, torch.Tensor], np.ndarray]  # (H, W, 4) uint8 frame, past codes -> probs


class _Enc(torch.nn.Module):
    def __init__(self, net: torch.nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return tuple(self.net.encode(x))


class _Seg(torch.nn.Module):
    def __init__(self, net: torch.nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, *args: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.net.segment(list(args[:-1]), args[-1]), 1)


def _tensor(img: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1).unsqueeze(0).float()


def _torch_step(module: Any) -> Step:
    def step(img: np.ndarray, past: torch.Tensor) -> np.ndarray:
        with torch.inference_mode():
            feats = module.encode(_tensor(img))
            return module.segment(feats, past)[0].numpy()
    return step


def _openvino(net: torch.nn.Module, x: torch.Tensor, past: torch.Tensor, threads: int) -> Step:
    import openvino as ov
    with torch.no_grad():
        feats = net.encode(x)
    cfg = {"INFERENCE_NUM_THREADS": threads, "PERFORMANCE_HINT": "LATENCY", "INFERENCE_PRECISION_HINT": "f32"}
    core = ov.Core()
    enc = core.compile_model(ov.convert_model(_Enc(net), example_input=(x,)), "CPU", cfg)
    seg = core.compile_model(ov.convert_model(_Seg(net), example_input=(*feats, past)), "CPU", cfg)
    er, sr = enc.create_infer_request(), seg.create_infer_request()

    def step(img: np.ndarray, past: torch.Tensor) -> np.ndarray:
        out = er.infer([_tensor(img).numpy()])
        probs = sr.infer([*(out[o] for o in enc.outputs), past.numpy()])
        return np.asarray(probs[seg.outputs[0]])[0]
    return step


def _onnxruntime(net: torch.nn.Module, x: torch.Tensor, past: torch.Tensor, threads: int) -> Step:
    import onnxruntime as ort
    with torch.no_grad():
        feats = net.encode(x)
        blobs = []
        for mod, args in ((_Enc(net), (x,)), (_Seg(net), (*feats, past))):
            buf = io.BytesIO()
            torch.onnx.export(mod, args, buf, dynamo=False, opset_version=17)
            blobs.append(buf.getvalue())
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    enc, seg = (ort.InferenceSession(b, so, providers=["CPUExecutionProvider"]) for b in blobs)
    enc_in = enc.get_inputs()[0].name
    seg_in = [i.name for i in seg.get_inputs()]

    def step(img: np.ndarray, past: torch.Tensor) -> np.ndarray:
        outs = enc.run(None, {enc_in: _tensor(img).numpy()})
        probs = seg.run(None, dict(zip(seg_in, [*outs, past.numpy()], strict=True)))[0]
        return np.asarray(probs)[0]
    return step


def _compiled(net: torch.nn.Module, x: torch.Tensor, past: torch.Tensor, threads: int) -> Step:
    import torch._inductor.config as ic
    ic.freezing = True
    ic.cpp.threads = threads
    enc, seg = torch.compile(_Enc(net).eval()), torch.compile(_Seg(net).eval())

    def step(img: np.ndarray, past: torch.Tensor) -> np.ndarray:
        with torch.no_grad():
            feats = enc(_tensor(img))
            return seg(*feats, past)[0].numpy()
    return step


def measure(model: Path, width: int, height: int, threads: int, repeats: int, with_compile: bool) -> list[dict[str, Any]]:
    frames = _frames(width, height, 4)
    eager = ModelRunner.from_artifact(model, options=InferenceOptions(backend="eager"))
    net = eager.module.net.eval()
    code = eager.encode(frames[0])[-1]
    past = eager.past_tensor([], code)  # the start-up policy: S-1 copies of this frame's code
    x = _tensor(frames[0])
    engines: dict[str, Callable[[], Step]] = {
        "eager-fp32": lambda: _torch_step(eager.module),
        "fused-fp32 (default)": lambda: _torch_step(ModelRunner.from_artifact(model).module),
        "openvino-fp32": lambda: _openvino(net, x, past, threads),
        "onnxruntime-fp32": lambda: _onnxruntime(net, x, past, threads),
    }
    if with_compile:
        engines["torch.compile-fp32"] = lambda: _compiled(net, x, past, threads)
    steps: dict[str, Step] = {}
    rows: dict[str, dict[str, Any]] = {}
    for name, make in engines.items():
        t0 = time.perf_counter()
        try:
            steps[name] = make()
            steps[name](frames[0], past)  # first call: compilation / graph optimisation
        except Exception as err:  # an optional engine missing or failing is a result, not a crash
            rows[name] = {"engine": name, "size": f"{width}x{height}", "error": f"{type(err).__name__}: {err}"[:200]}
            steps.pop(name, None)
            continue
        rows[name] = {"engine": name, "size": f"{width}x{height}", "setup_s": time.perf_counter() - t0}
        if net.training:  # an exporter that leaves the shared network in training mode would
            net.eval()    # turn dropout on for every later engine that runs it
    ref = {i: steps["eager-fp32"](f, past) for i, f in enumerate(frames)}
    for name, step in steps.items():
        got = [step(f, past) for f in frames]
        diff = max(float(np.abs(g - ref[i]).max()) for i, g in enumerate(got))
        agree = float(np.mean([(g.argmax(0) == ref[i].argmax(0)).mean() for i, g in enumerate(got)]))
        rows[name].update(max_abs_prob=diff, label_agreement=agree, times=[],
                          within=diff <= TOLERANCE["max_abs_prob"] and agree >= TOLERANCE["label_agreement"])
    for _ in range(repeats):  # interleaved: machine noise hits every engine alike
        for name, step in steps.items():
            t0 = time.perf_counter()
            step(frames[1], past)
            rows[name]["times"].append((time.perf_counter() - t0) * 1000.0)
    base = statistics.median(rows["eager-fp32"]["times"])
    out = []
    for r in rows.values():
        if "times" in r:
            ts = r.pop("times")
            r.update(ms=statistics.median(ts), min_ms=min(ts), speedup=base / statistics.median(ts))
        out.append(r)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, help="artifact (default: the shipped model)")
    ap.add_argument("--sizes", default="512x384,256x192")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--compile", action="store_true", help="also torch.compile (minutes of start-up)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    threads = configure_threads(args.threads)
    model = args.model or default_model_path()
    rows: list[dict[str, Any]] = []
    for size in args.sizes.split(","):
        w, h = (int(v) for v in size.split("x"))
        rows.extend(measure(model, w, h, threads, args.repeats, args.compile))
    print(f"bench_backends: {model.name}, {threads} thread(s), torch {torch.__version__}, "
          f"{os.cpu_count()} CPU(s); ratios vs eager fp32 in the same run; tolerance max |dp| <= "
          f"{TOLERANCE['max_abs_prob']}, labels >= {TOLERANCE['label_agreement']:.1%} (synthetic frames)")
    print(f"{'engine':<22} {'size':>8} {'ms':>8} {'min ms':>8} {'speed-up':>9} {'max |dp|':>9} {'labels':>8} "
          f"{'setup s':>8}")
    for r in rows:
        if "error" in r:
            print(f"{r['engine']:<22} {r['size']:>8}  not run: {r['error']}")
            continue
        print(f"{r['engine']:<22} {r['size']:>8} {r['ms']:>8.1f} {r['min_ms']:>8.1f} {r['speedup']:>8.2f}x "
              f"{r['max_abs_prob']:>9.2g} {r['label_agreement']:>7.2%} {r['setup_s']:>8.1f}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"torch": torch.__version__, "threads": threads, "cpu_count": os.cpu_count(),
                                         "machine": platform.machine(), "model": model.name, "results": rows},
                                        indent=2))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
