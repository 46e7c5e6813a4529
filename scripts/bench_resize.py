#!/usr/bin/env python3
"""The pipeline's resizes against OpenCV's: ``resize_area`` (image down to the model) against
INTER_AREA, and ``resize_nearest`` (the label mask back up to the camera) against INTER_NEAREST;
one thread.

A benchmark, not a test: prints the median time of each per frame size and their largest and mean
difference (grey values; the masks must be equal). The frame is a smoothed random 4-channel image, or the six shipped real
BoniRob frames when ``--real DIR`` points at a BoniRob chunk at the camera's 1296x966.

    python scripts/bench_resize.py
    python scripts/bench_resize.py --real ../shared/data/bonirob_sample
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from cropweed_ros.imageops import resize_area, resize_nearest
from cropweed_ros.model.bench import median_ms, parse_size


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="1296x966:128x96,1296x966:256x192,1296x966:512x384,512x384:128x96",
                    help="comma-separated SRC:DST sizes (WxH)")
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--real", help="a BoniRob chunk of 1296x966 frames (camera/jai/rgb, nir)")
    a = ap.parse_args(argv)
    cv2.setNumThreads(1)
    real: list[np.ndarray] = []
    if a.real:
        from cropweed_ros.data.bonirob import read_rgbn
        cam = Path(a.real) / "camera" / "jai"
        real = [read_rgbn(p, cam / "nir" / p.name.replace("rgb_", "nir_")) for p in sorted((cam / "rgb").glob("rgb_*.png"))]
    rng = np.random.default_rng(0)
    print(f"one OpenCV thread, median of {a.repeats}; differences in grey values")
    print("| source -> model input | INTER_AREA ms | resize_area ms | speed-up | max diff | mean diff |")
    print("|---|---|---|---|---|---|")
    pairs = [tuple(parse_size(s) for s in item.split(":")) for item in a.sizes.split(",")]
    for (sw, sh), (dw, dh) in pairs:
        src, dst = f"{sw}x{sh}", f"{dw}x{dh}"
        imgs = [r for r in real if r.shape[:2] == (sh, sw)] or [
            cv2.GaussianBlur(rng.integers(0, 256, (sh, sw, 4), dtype=np.uint8), (7, 7), 2.0)]
        size = (dw, dh)
        direct = median_ms(lambda im=imgs[0], sz=size: cv2.resize(im, sz, interpolation=cv2.INTER_AREA), a.repeats)
        ours = median_ms(lambda im=imgs[0], sz=size: resize_area(im, *sz), a.repeats)
        diffs = [np.abs(resize_area(im, dw, dh).astype(int)
                        - cv2.resize(im, (dw, dh), interpolation=cv2.INTER_AREA).astype(int)) for im in imgs]
        kind = "real" if real and imgs[0] is real[0] else "random"
        print(f"| {src} ({kind}) -> {dst} | {direct:.2f} | {ours:.2f} | {direct / ours:.1f}x | "
              f"{max(int(d.max()) for d in diffs)} | {np.mean([d.mean() for d in diffs]):.2f} |")
    print()
    print("| model mask -> camera | INTER_NEAREST ms | resize_nearest ms | speed-up | equal |")
    print("|---|---|---|---|---|")
    for big, small in pairs:
        lab = rng.integers(0, 3, (small[1], small[0]), dtype=np.uint8)
        direct = median_ms(lambda m=lab, sz=big: cv2.resize(m, sz, interpolation=cv2.INTER_NEAREST), a.repeats)
        ours = median_ms(lambda m=lab, sz=big: resize_nearest(m, *sz), a.repeats)
        same = np.array_equal(resize_nearest(lab, *big), cv2.resize(lab, big, interpolation=cv2.INTER_NEAREST))
        print(f"| {small[0]}x{small[1]} -> {big[0]}x{big[1]} | {direct:.2f} | {ours:.2f} | {direct / ours:.1f}x | "
              f"{'yes' if same else 'NO'} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
