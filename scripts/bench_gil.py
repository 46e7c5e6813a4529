"""How much a Python thread that holds the GIL part of the time slows a model step, per backend.

A benchmark, not a test. In the node the executor thread runs Python (callbacks, wait-set
rebuilds) while the worker runs the model; a backend that takes the GIL back between its ops waits
for it each time. This times ``ModelRunner.step`` (cached, full history, one torch thread) alone
and beside a thread that holds the GIL for ``chunk`` ms of every ``chunk + idle`` ms.

    python scripts/bench_gil.py --backends fused script
"""
from __future__ import annotations

import argparse
import statistics
import sys
import threading
import time
from pathlib import Path

import numpy as np

from cropweed_ros.model import default_model_path
from cropweed_ros.model.bench import runner_step_ms
from cropweed_ros.model.inference import BACKENDS, InferenceOptions, ModelRunner, configure_threads


def _steps(runner: ModelRunner, image: np.ndarray, n: int) -> float:
    """Median latency (ms) of ``n`` cached steps with a full history."""
    return statistics.median(runner_step_ms(runner, [image], n))


def _hold_gil(stop: threading.Event, chunk_ms: float, idle_ms: float) -> None:
    while not stop.is_set():
        end = time.perf_counter() + chunk_ms / 1e3
        x = 0
        while time.perf_counter() < end:  # pure Python: holds the GIL
            x += 1
        time.sleep(idle_ms / 1e3)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", type=Path, help="model artifact (default: the shipped default model)")
    p.add_argument("--backends", nargs="+", default=["fused", "script"], choices=[b for b in BACKENDS if b != "auto"])
    p.add_argument("--steps", type=int, default=60, help="timed steps per figure (default %(default)s)")
    p.add_argument("--chunk-ms", type=float, nargs="+", default=[0.3, 1.0],
                   help="GIL-holding chunks (ms); each is followed by 6.67x its length of sleep")
    args = p.parse_args(argv)
    configure_threads(1)
    model = args.model or default_model_path()
    for backend in args.backends:
        runner = ModelRunner.from_artifact(model, expect_channels=4, options=InferenceOptions(backend=backend))
        w, h = runner.meta.input_width, runner.meta.input_height
        image = np.random.default_rng(0).integers(0, 256, (h, w, 4), dtype=np.uint8)
        _steps(runner, image, 10)
        alone = _steps(runner, image, args.steps)
        row = [f"{backend}: alone {alone:.1f} ms"]
        for chunk in args.chunk_ms:
            stop = threading.Event()
            th = threading.Thread(target=_hold_gil, args=(stop, chunk, chunk * 20 / 3), daemon=True)
            th.start()
            loaded = _steps(runner, image, args.steps)
            stop.set()
            th.join()
            row.append(f"beside a thread holding the GIL {chunk} of every {chunk * 23 / 3:.1f} ms: "
                       f"{loaded:.1f} ms ({loaded / alone:.2f}x)")
        row.append(f"alone again {_steps(runner, image, args.steps):.1f} ms")
        print("; ".join(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
