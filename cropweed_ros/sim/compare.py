"""Side-by-side picture of a real BoniRob frame and the simulator (RGB and NIR rows).

    python -m cropweed_ros.sim.compare --out docs/sim_vs_real.png

Columns: the real frame, each preset with procedural textures, and bonn2016 with the real textures
of :mod:`~cropweed_ros.sim.realtex` (real soil mosaic, 30 % real plant cut-outs), which the
generalisation recipe uses on half of its fields. ``--real`` takes any folder in the Sugar Beets
2016 raw layout (camera/jai/rgb, camera/jai/nir); the default is the sample shipped in the package
(whose frames are also the source of the real textures).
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


def comparison_image(real_dir: Path | None = None, index: int = 0, seed: int = 3, frame: int = 4,
                     width: int = 512, height: int = 384) -> np.ndarray:
    """(2*height, (2+presets)*width, 3) RGB image: columns real, bonn2016, stuttgart, bonn2017,
    bonn2016 with real textures; RGB on top, NIR below."""
    if real_dir is None:
        from ..data.samples import bonirob_sample_dir
        real_dir = bonirob_sample_dir()
    rgb_path = real_dir / "camera" / "jai" / "rgb" / f"rgb_{index:05d}.png"
    nir_path = real_dir / "camera" / "jai" / "nir" / f"nir_{index:05d}.png"
    bgr, nir = cv2.imread(str(rgb_path)), cv2.imread(str(nir_path), cv2.IMREAD_GRAYSCALE)
    if bgr is None or nir is None:
        raise DatasetError(f"{rgb_path} / {nir_path}: cannot read the real frame")
    top = [_label(cv2.resize(bgr[..., ::-1], (width, height), interpolation=cv2.INTER_AREA), "real")]
    bottom = [_label(cv2.cvtColor(cv2.resize(nir, (width, height), interpolation=cv2.INTER_AREA),
                                  cv2.COLOR_GRAY2RGB), "real, NIR")]
    columns: list[tuple[str, str, dict[str, float]]] = [(name, name, {}) for name in PRESETS]
    columns.append(("bonn2016", "bonn2016, real textures", {"render.real_soil": 1.0, "render.real_plants": 0.3}))
    for name, title, extra in columns:
        cfg = preset(name).with_overrides(**{"camera.width": width, "camera.height": height, **extra})
        f = Simulator(cfg, seed).frame(frame)
        top.append(_label(np.ascontiguousarray(f.image[..., :3]), f"{title} (SYNTHETIC)"))
        bottom.append(_label(cv2.cvtColor(np.ascontiguousarray(f.image[..., 3]), cv2.COLOR_GRAY2RGB), "NIR"))
    return np.vstack([np.hstack(top), np.hstack(bottom)])


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--real", type=Path, help="real dataset folder (raw chunk layout; default: the shipped sample)")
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
