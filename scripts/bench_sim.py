"""Benchmark simulator throughput (frames/s) per render mode at 512x384; prints and writes JSON.

    OMP_NUM_THREADS=1 python scripts/bench_sim.py --frames 60 --out bench_sim.json
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import cv2

from cropweed_ros.sim.config import preset
from cropweed_ros.sim.simulator import Simulator


def bench(mode: str, name: str, frames: int, width: int, height: int, seed: int) -> dict[str, object]:
    cfg = preset(name, mode).with_overrides(**{"camera.width": width, "camera.height": height})
    sim = Simulator(cfg, seed)
    sim.frame(0)  # warm-up: first tiles and caches
    t0 = time.perf_counter()
    for _f in sim.frames(frames, start=1):
        pass
    dt = time.perf_counter() - t0
    seq_t0 = time.perf_counter()
    seqs = list(sim.sequences(4, count=max(1, frames // 8), start=frames + 1))
    seq_dt = time.perf_counter() - seq_t0
    n_seq_frames = sum(len(s) for s in seqs)
    return {"mode": mode, "preset": name, "width": width, "height": height, "frames": frames,
            "fps": frames / dt, "ms_per_frame": 1e3 * dt / frames,
            "non_overlapping_fps": n_seq_frames / seq_dt, "speed_m_s": cfg.robot.speed,
            "camera_fps": cfg.camera.fps}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--width", type=int, default=512)
    p.add_argument("--height", type=int, default=384)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--presets", nargs="+", default=["bonn2016"])
    p.add_argument("--out", type=Path, default=Path("bench_sim.json"))
    args = p.parse_args()
    cv2.setNumThreads(1)
    results = [bench(mode, name, args.frames, args.width, args.height, args.seed)
               for name in args.presets for mode in ("arrangement", "realistic")]
    for r in results:
        print(f"{r['preset']:>10} {r['mode']:>11} {r['width']}x{r['height']}: {r['fps']:7.1f} frames/s "
              f"({r['ms_per_frame']:.1f} ms), non-overlapping sequences {r['non_overlapping_fps']:.1f} frames/s")
    doc = {"results": results, "threads": {"cv2": cv2.getNumThreads(),
                                           "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS")},
           "python": sys.version.split()[0], "machine": platform.machine()}
    args.out.write_text(json.dumps(doc, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
