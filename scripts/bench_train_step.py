"""Training step cost: gradients through every frame (backprop) vs past frames under no_grad.

    python scripts/bench_train_step.py [--config config/train_arrangement.yaml] [--steps 20] [--repeats 3]

Forward + backward + Adam step of the config's network at its input size and batch
(cropweed_ros.train.stepbench, which ``cropweed bench`` also runs), the two variants interleaved;
prints the median seconds per step of each and their ratio, and writes JSON with ``--json``.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from cropweed_ros.train.config import load_train_config
from cropweed_ros.train.stepbench import measure_train_step


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="config/train_arrangement.yaml")
    p.add_argument("--steps", type=int, default=20, help="timed steps per round and variant")
    p.add_argument("--repeats", type=int, default=3, help="interleaved rounds")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--json", type=Path)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    cfg = load_train_config(a.config)
    r = measure_train_step(cfg.network, cfg.input.width, cfg.input.height, batch=cfg.batch_size,
                           steps=a.steps, repeats=a.repeats, class_weights=tuple(cfg.optim.class_weights))
    print(f"{cfg.name}: {r['size']}, batch {r['batch']} x S={r['seq_len']}, {a.threads} thread(s)")
    for k, v in r["s_per_step"].items():
        print(f"  {k:9s} {v:.3f} s/step ({1 / v:.2f} steps/s)")
    if "ratio_no_grad_to_backprop" in r:
        print(f"  no_grad / backprop = {r['ratio_no_grad_to_backprop']:.2f}")
    if a.json:
        a.json.write_text(json.dumps({"config": a.config, "threads": a.threads, "median_s_per_step": r["s_per_step"],
                                      "ratio_no_grad_to_backprop": r.get("ratio_no_grad_to_backprop")},
                                     indent=2) + "\n")


if __name__ == "__main__":
    main()
