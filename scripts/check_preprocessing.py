"""What the network's preprocessing does to frames with ~1 % vegetation (real and simulated).

    python scripts/check_preprocessing.py [--clip 3 8] [--width 128 --height 96]

Per frame, at the model's input size: the vegetation share (NDVI weak truth), the raw soil standard
deviation per channel (the per-image standardisation divides by the whole frame's, which soil
dominates), the median z-score of plant pixels per channel, and the share of plant pixels that the
clamp saturates at each ``clip_sigma``. Real frames: the six shipped BoniRob frames; simulated:
one frame of each preset, procedural and with real textures.
"""
from __future__ import annotations

import argparse
import dataclasses

import cv2
import numpy as np
import torch

from cropweed_ros.data.bonirob import read_bonirob_chunk
from cropweed_ros.data.samples import bonirob_sample_dir
from cropweed_ros.eval.weaktruth import vegetation_mask
from cropweed_ros.model.preprocess import Preprocess
from cropweed_ros.sim.config import PRESETS, preset
from cropweed_ros.sim.simulator import Simulator


def report(name: str, image: np.ndarray, m_per_px: float, clips: list[float], w: int, h: int) -> None:
    veg = vegetation_mask(image, m_per_px)
    small = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
    vs = cv2.resize(veg.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)
    x = torch.from_numpy(small).permute(2, 0, 1)[None].float()
    soil_std = small[~vs].reshape(-1, 4).std(0)
    parts = [f"{name:28s} veg {100 * vs.mean():4.1f} %  soil std RGBN {np.array2string(soil_std, precision=1)}"]
    for clip in clips:
        z = Preprocess(4, clip_sigma=clip)(x)[0].permute(1, 2, 0).numpy()
        plant = z[vs]
        sat = (np.abs(plant) >= 0.999).mean(0) if len(plant) else np.full(4, np.nan)
        med = np.median(plant, 0) * clip if len(plant) else np.full(4, np.nan)
        parts.append(f"clip {clip:g}: plant z median RGBN {np.array2string(med, precision=1)}, "
                     f"saturated {np.array2string(100 * sat, precision=0)} %")
    print("\n    ".join(parts))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--clip", type=float, nargs="+", default=[3.0, 8.0])
    p.add_argument("--width", type=int, default=128)
    p.add_argument("--height", type=int, default=96)
    a = p.parse_args()
    chunk = read_bonirob_chunk(bonirob_sample_dir())
    res = chunk.camera.ground_resolution(chunk.mount.height)
    for i, f in enumerate(chunk.frames):
        report(f"real BoniRob frame {i}", f.image, res, a.clip, a.width, a.height)
    for name in PRESETS:
        for real in (False, True):
            cfg = preset(name).with_overrides(**{"camera.width": 512, "camera.height": 384})
            if real:
                cfg = dataclasses.replace(cfg, render=dataclasses.replace(cfg.render, real_soil=1.0, real_plants=0.3))
            sim = Simulator(cfg, 3)
            f = sim.frame(4)
            report(f"SYNTHETIC {name}{' real tex' if real else ''}", f.image,
                   sim.camera.ground_resolution(sim.mount.height), a.clip, a.width, a.height)


if __name__ == "__main__":
    main()
