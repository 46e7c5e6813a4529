"""Training step cost: gradients through every frame (backprop) vs past frames under no_grad.

    python scripts/bench_train_step.py [--config config/train_arrangement.yaml] [--steps 20] [--repeats 3]

Forward + backward + Adam step of the config's network at its input size and batch, on random
uint8-range input, the two variants interleaved (``--repeats`` rounds) so that a noisy machine
affects both alike; prints the median seconds per step of each and their ratio, and writes JSON
with ``--json``.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import torch
from torch import nn

from cropweed_ros.model.network import SequentialFCN
from cropweed_ros.train.config import load_train_config
from cropweed_ros.train.loop import PastNoGrad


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
    torch.manual_seed(0)
    net = SequentialFCN(cfg.network).train()
    variants = {"backprop": net, "no_grad": PastNoGrad(net)}
    opt = torch.optim.Adam(net.parameters(), lr=1e-4)
    loss_fn = nn.CrossEntropyLoss()
    s = cfg.seq_len
    x = torch.rand(cfg.batch_size, s, cfg.network.in_channels, cfg.input.height, cfg.input.width) * 255
    y = torch.randint(0, cfg.network.num_classes, (cfg.batch_size, cfg.input.height, cfg.input.width))
    times: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(a.repeats):
        for name, model in variants.items():
            for i in range(a.steps + 2):
                t0 = time.perf_counter()
                loss = loss_fn(model(x), y)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                if i >= 2:   # warm-up steps are not timed
                    times[name].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"{cfg.name}: {cfg.input.width}x{cfg.input.height}, batch {cfg.batch_size} x S={s}, "
          f"{a.threads} thread(s)")
    for k, v in med.items():
        print(f"  {k:9s} {v:.3f} s/step ({1 / v:.2f} steps/s)")
    ratio = med["no_grad"] / med["backprop"]
    print(f"  no_grad / backprop = {ratio:.2f}")
    if a.json:
        a.json.write_text(json.dumps({"config": a.config, "threads": a.threads, "median_s_per_step": med,
                                      "ratio_no_grad_to_backprop": ratio}, indent=2) + "\n")


if __name__ == "__main__":
    main()
