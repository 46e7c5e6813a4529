"""What a perfect segmentation could cover at each model resolution, on real frames (weak truth).

    python scripts/resolution_bound.py [--data sample:bonirob | CHUNK] [--sizes 128x96,256x192,512x384]

The vegetation of each frame at camera resolution (NDVI, as ``cropweed evaluate`` scores weak
truth) is majority-downsampled to each size and brought back to camera resolution, nearest-
neighbour or from the bilinearly upsampled plant fraction (what the pipeline does with the class
probabilities): the printed share of vegetation pixels covered is the ceiling for any model of that
input size. Figures over all frames, pixel-weighted, for two definitions of vegetation: the weak
truth of ``cropweed evaluate`` (NDVI > 0.25, opened 1.5 mm, plants of 0.5 cm^2 or more: the paper's
smallest counted plant) and every NDVI pixel (NDVI > 0.25, opened 3x3 px, specks of any size).
"""
from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from cropweed_ros.data.bonirob import read_bonirob_chunk
from cropweed_ros.data.samples import bonirob_sample_dir
from cropweed_ros.errors import CropweedError
from cropweed_ros.eval.weaktruth import ndvi, resolution_bound, vegetation_mask


def _all_ndvi(image: np.ndarray) -> np.ndarray:
    veg = (ndvi(image) > 0.25).astype(np.uint8)
    return cv2.morphologyEx(veg, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)) > 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", default="sample:bonirob", help="sample:bonirob or a BoniRob raw-data chunk folder")
    p.add_argument("--sizes", default="128x96,256x192,512x384", help="comma-separated WxH model input sizes")
    p.add_argument("--json", help="also write the figures here")
    args = p.parse_args(argv)
    try:
        root = bonirob_sample_dir() if args.data == "sample:bonirob" else Path(args.data)
        chunk = read_bonirob_chunk(root)
        sizes = [tuple(int(v) for v in s.lower().split("x")) for s in args.sizes.split(",") if s.strip()]
    except (CropweedError, ValueError) as err:
        print(f"resolution_bound: error: {err}", file=sys.stderr)
        return 2
    h, w = chunk.frames[0].image.shape[:2]
    print(f"{len(chunk.frames)} frames of {args.data} at {w}x{h} (weak truth: NDVI, no labels)")
    print(f"{'model input':>11} {'mm/px':>6} | {'>= 0.5 cm2: nearest':>19} {'bilinear':>9} | "
          f"{'all NDVI px: nearest':>20} {'bilinear':>9}")
    definitions: dict[str, Callable[[np.ndarray], np.ndarray]] = {
        "plants_0.5cm2": lambda im: vegetation_mask(im, chunk.frames[0].camera.ground_resolution(chunk.mount.height)),
        "all_ndvi_px": _all_ndvi}
    masks = {k: [fn(f.image) for f in chunk.frames] for k, fn in definitions.items()}
    rows = []
    for sw, sh in sizes:
        mm = 1000 * chunk.frames[0].camera.scaled(sw, sh).ground_resolution(chunk.mount.height)
        row: dict[str, object] = {"size": f"{sw}x{sh}", "mm_per_px": mm}
        for k, ms in masks.items():
            total = sum(int(m.sum()) for m in ms)
            near = smooth = 0.0
            for m in ms:
                n, b = resolution_bound(m, sw, sh)
                near += n * int(m.sum())
                smooth += b * int(m.sum())
            row[k] = {"vegetation_px": total, "nearest": near / total, "bilinear": smooth / total}
        rows.append(row)
        a, b = row["plants_0.5cm2"], row["all_ndvi_px"]
        print(f"{sw:>5}x{sh:<5} {mm:>6.2f} | {100 * a['nearest']:>18.1f}% {100 * a['bilinear']:>8.1f}% | "  # type: ignore[index]
              f"{100 * b['nearest']:>19.1f}% {100 * b['bilinear']:>8.1f}%")  # type: ignore[index]
    if args.json:
        Path(args.json).write_text(json.dumps({"data": args.data, "frames": len(chunk.frames), "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
