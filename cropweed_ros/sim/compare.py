"""Side-by-side picture of a real BoniRob frame and each simulator preset (RGB and NIR rows).

    python -m cropweed_ros.sim.compare --real DATASET_DIR --out docs/sim_vs_real.png

``DATASET_DIR`` is a folder in the Sugar Beets 2016 raw layout (camera/jai/rgb, camera/jai/nir).
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from ..errors import DatasetError
from .config import PRESETS, preset
from .simulator import Simulator

__all__ = ["comparison_image", "main"]


def _label(img: np.ndarray, text: str) -> np.ndarray:
    out = img.copy()
    cv2.putText(out, text, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2, cv2.LINE_AA)
    return out


def comparison_image(real_dir: Path, index: int = 0, seed: int = 3, frame: int = 4,
                     width: int = 512, height: int = 384) -> np.ndarray:
    """(2*height, (1+presets)*width, 3) RGB image: columns real, bonn2016, stuttgart, bonn2017."""
    rgb_path = real_dir / "camera" / "jai" / "rgb" / f"rgb_{index:05d}.png"
    nir_path = real_dir / "camera" / "jai" / "nir" / f"nir_{index:05d}.png"
    bgr, nir = cv2.imread(str(rgb_path)), cv2.imread(str(nir_path), cv2.IMREAD_GRAYSCALE)
    if bgr is None or nir is None:
        raise DatasetError(f"{rgb_path} / {nir_path}: cannot read the real frame")
    top = [_label(cv2.resize(bgr[..., ::-1], (width, height), interpolation=cv2.INTER_AREA), "real")]
    bottom = [cv2.cvtColor(cv2.resize(nir, (width, height), interpolation=cv2.INTER_AREA),
                           cv2.COLOR_GRAY2RGB)]
    for name in PRESETS:
        cfg = preset(name).with_overrides(**{"camera.width": width, "camera.height": height})
        f = Simulator(cfg, seed).frame(frame)
        top.append(_label(np.ascontiguousarray(f.image[..., :3]), name))
        bottom.append(cv2.cvtColor(np.ascontiguousarray(f.image[..., 3]), cv2.COLOR_GRAY2RGB))
    return np.vstack([np.hstack(top), np.hstack(bottom)])


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--real", type=Path, required=True, help="real dataset folder (raw chunk layout)")
    p.add_argument("--index", type=int, default=0, help="real frame number")
    p.add_argument("--seed", type=int, default=3)
    p.add_argument("--frame", type=int, default=4, help="simulated frame number")
    p.add_argument("--out", type=Path, default=Path("docs/sim_vs_real.png"))
    args = p.parse_args(argv)
    img = comparison_image(args.real, args.index, args.seed, args.frame)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), img[..., ::-1])
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
