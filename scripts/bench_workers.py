"""The fused cached step in one or more worker processes at once: what a second core gives as a
second worker on other frames, against intra-op threads (``cropweed bench --threads 1,2``).

    python scripts/bench_workers.py --workers 1,2 --size 512x384 --seconds 10

Each worker is a process with one torch thread that times the fused cached step of the reference
network (``NetworkConfig()`` defaults, random weights: the latency does not depend on them) for
``--seconds``; the printed throughput is the sum of the workers' frames per second.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import statistics
import time
from pathlib import Path


def _worker(size: tuple[int, int], seconds: float, out: mp.Queue) -> None:  # type: ignore[type-arg]
    import torch

    from cropweed_ros.model.fused import fuse_network
    from cropweed_ros.model.network import NetworkConfig, SequentialFCN
    torch.set_num_threads(1)
    torch.manual_seed(0)
    net = fuse_network(SequentialFCN(NetworkConfig()).eval())
    w, h = size
    x = torch.rand(1, 4, h, w) * 255
    times: list[float] = []
    with torch.inference_mode():
        code = net.encode(x)[-1]
        past = code.unsqueeze(1).expand(1, 4, *code.shape[1:]).contiguous()
        for _ in range(2):
            net.segment(net.encode(x), past)
        end = time.perf_counter() + seconds
        while time.perf_counter() < end or len(times) < 3:
            t0 = time.perf_counter()
            net.segment(net.encode(x), past)
            times.append(time.perf_counter() - t0)
    out.put(statistics.median(times))


def measure(workers: int, size: tuple[int, int], seconds: float) -> list[float]:
    """Median seconds per frame of each of ``workers`` concurrent worker processes."""
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    procs = [ctx.Process(target=_worker, args=(size, seconds, q)) for _ in range(workers)]
    for p in procs:
        p.start()
    res = [q.get() for _ in procs]
    for p in procs:
        p.join()
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--workers", default="1,2", help="comma-separated worker counts, run one after the other")
    p.add_argument("--size", default="512x384", help="WxH input size")
    p.add_argument("--seconds", type=float, default=10.0, help="timed seconds per worker")
    p.add_argument("--json", help="also write the figures here")
    args = p.parse_args(argv)
    w, h = (int(v) for v in args.size.lower().split("x"))
    rows = []
    print(f"fused cached step at {w}x{h}, one torch thread per worker process")
    print(f"{'workers':>7} {'ms / frame per worker':>30} {'frames/s in all':>16}")
    for n in (int(v) for v in args.workers.split(",") if v.strip()):
        per = measure(n, (w, h), args.seconds)
        fps = sum(1.0 / t for t in per)
        rows.append({"workers": n, "s_per_frame": per, "frames_per_s": fps})
        print(f"{n:>7} {', '.join(f'{1000 * t:.0f}' for t in per):>30} {fps:>16.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps({"size": f"{w}x{h}", "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
