"""Train the shipped models at the paper's 512x384 (1 mm/px) on one GPU within a time budget.

One prepared run for a GPU machine: the four recipes of ``cropweed experiment``
(arrangement and generalisation, sequential and baseline) at 512x384 with the paper's four
encoder levels (a 32x24 code of 1.6 cm cells, as the CPU recipes' two levels at 128x96). The four
trainings run side by side as separate processes on the one GPU, so the CPU-side simulator
rendering of one does not stall the others. A short probe run measures each job's seconds per
step, then every job gets the steps that fit ``--minutes`` (the cosine schedule is set for that
length, not cut short). Artifacts: ``OUT/<job>/model.pt`` (+ log.csv, learning_curve.png,
result.json) and ``OUT/summary.json``.

    python scripts/train_gpu.py --out $OUT/gpu --minutes 8            # on the GPU machine
    python scripts/train_gpu.py --out /tmp/gpu_smoke --smoke          # CPU smoke test (~1 min)
    python scripts/train_gpu.py --out $OUT/gpu --minutes 8 --paper-baseline   # + the paper's baseline

Score the results afterwards with ``cropweed evaluate --model OUT/<job>/model.pt --data sim:...``.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import yaml

from cropweed_ros.config import to_dict
from cropweed_ros.train.config import InputConfig, TrainConfig
from cropweed_ros.train.experiments import recipe

JOBS = [("arrangement", "sequential"), ("arrangement", "baseline"),
        ("generalisation", "sequential"), ("generalisation", "baseline")]
#: with --paper-baseline: the paper's baseline (no sequential module) of both experiments as well
PAPER_JOBS = [("arrangement", "paper-baseline"), ("generalisation", "paper-baseline")]


def job_config(experiment: str, variant: str, *, smoke: bool, device: str, steps: int, val: int) -> TrainConfig:
    cfg = recipe(experiment, variant)
    levels = (2, 2) if smoke else (4, 4, 4, 4)
    size = InputConfig(64, 48) if smoke else InputConfig(512, 384)
    steps_per_epoch = max(1, min(100, steps))
    return dataclasses.replace(
        cfg, name=f"{experiment}_{variant}_gpu", input=size, device=device, threads=2, progress=False,
        network=dataclasses.replace(cfg.network, encoder_layers=levels, decoder_layers=levels),
        epochs=max(1, steps // steps_per_epoch), steps_per_epoch=steps_per_epoch,
        data=dataclasses.replace(cfg.data, val_sequences=val, prefetch=4))


def run_jobs(out: Path, steps: dict[str, int], *, smoke: bool, device: str, val: int,
             jobs: list[tuple[str, str]]) -> dict[str, float]:
    """Train every job in its own process (concurrently); returns wall seconds per job."""
    procs, t0 = {}, time.perf_counter()
    for experiment, variant in jobs:
        name = f"{experiment}_{variant}"
        cfg = job_config(experiment, variant, smoke=smoke, device=device, steps=steps[name], val=val)
        (out / name).mkdir(parents=True, exist_ok=True)
        path = out / name / "job.yaml"
        path.write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
        env = {**os.environ, "OMP_NUM_THREADS": "2", "OMP_WAIT_POLICY": "PASSIVE"}
        log = (out / name / "train.log").open("w")
        procs[name] = (subprocess.Popen([sys.executable, "-m", "cropweed_ros.commands.train", "--config", str(path),
                                         "--out", str(out / name), "--no-progress"], stdout=log,
                                        stderr=subprocess.STDOUT, env=env), log)
    walls = {}
    for name, (p, log) in procs.items():
        rc = p.wait()
        log.close()
        walls[name] = time.perf_counter() - t0
        if rc != 0:
            tail = (out / name / "train.log").read_text()[-2000:]
            raise SystemExit(f"train_gpu: job {name} failed (exit {rc}):\n{tail}")
    return walls


def seconds_per_step(run: Path) -> float:
    rows = list(csv.DictReader((run / "log.csv").open()))
    return max(1e-3, sum(float(r["seconds"]) for r in rows) / max(1, int(rows[-1]["step"])))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--out", type=Path, required=True, help="output folder")
    ap.add_argument("--minutes", type=float, default=8.0, help="wall-clock budget for all jobs (default %(default)s)")
    ap.add_argument("--probe-steps", type=int, default=20, help="steps of the timing probe (default %(default)s)")
    ap.add_argument("--smoke", action="store_true", help="tiny CPU run of the same code path")
    ap.add_argument("--paper-baseline", action="store_true",
                    help="also train the paper's baseline (no sequential module) of both experiments: six jobs "
                         "share the GPU and the budget instead of four")
    args = ap.parse_args()
    jobs = JOBS + (PAPER_JOBS if args.paper_baseline else [])
    import torch
    device = "cpu" if args.smoke else "cuda"
    if not args.smoke and not torch.cuda.is_available():
        print("train_gpu: no CUDA device here; use --smoke for a CPU smoke test", file=sys.stderr)
        return 2
    t_start = time.perf_counter()
    probe = args.out / "probe"
    probe_steps = 4 if args.smoke else args.probe_steps
    run_jobs(probe, {f"{e}_{v}": probe_steps for e, v in jobs}, smoke=args.smoke, device=device, val=2, jobs=jobs)
    spent = time.perf_counter() - t_start
    rates = {f"{e}_{v}": seconds_per_step(probe / f"{e}_{v}") for e, v in jobs}
    # concurrent jobs: each gets the time left, less start-up, validation and export (~15 %)
    left = max(30.0, args.minutes * 60.0 - spent) * 0.85
    steps = {k: 8 if args.smoke else max(100, int(left / s)) for k, s in rates.items()}
    print(f"probe {spent:.0f} s; s/step {json.dumps({k: round(v, 3) for k, v in rates.items()})}; "
          f"steps {json.dumps(steps)}", flush=True)
    walls = run_jobs(args.out, steps, smoke=args.smoke, device=device, val=4 if args.smoke else 16, jobs=jobs)
    summary = {"device": torch.cuda.get_device_name(0) if device == "cuda" else "cpu", "minutes": args.minutes,
               "probe_s": round(spent, 1), "seconds_per_step": rates, "steps": steps,
               "wall_s": {k: round(v, 1) for k, v in walls.items()},
               "total_s": round(time.perf_counter() - t_start, 1),
               "results": {k: json.loads((args.out / k / "result.json").read_text()) for k in steps}}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps({k: v["best_val_avg_f1"] for k, v in summary["results"].items()}), f"total {summary['total_s']} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
