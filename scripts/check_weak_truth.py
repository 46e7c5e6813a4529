"""How right is weak truth? Pseudo-labels of ``cropweed adapt`` against the simulator's ground truth.

    python scripts/check_weak_truth.py [--presets bonn2016 stuttgart bonn2017] [--frames 60] [--seed 5] [--plants]

For a simulated drive per preset (SYNTHETIC, labels known), the pseudo-labels that adapt would
train on (NDVI vegetation, rows from odometry, the crop lattice, confident pixels only) are
compared with the true labels: pixel by pixel at the model's input size (the share of pixels
labelled at all, and per pseudo-label class the share that is truly that class), and with
``--plants`` plant by plant at the frames' own size (each pseudo-labelled plant against the true
class of most of its pixels), with and without the crop lattice.
"""
from __future__ import annotations

import argparse

import cv2
import numpy as np

from cropweed_ros.train.adapt import IGNORE, AdaptConfig, pseudo_label_drive
from cropweed_ros.train.data import sim_drive
from cropweed_ros.types import CLASS_NAMES


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--presets", nargs="+", default=["bonn2016", "stuttgart", "bonn2017"])
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--width", type=int, default=128)
    p.add_argument("--height", type=int, default=96)
    p.add_argument("--plants", action="store_true", help="also count plant by plant")
    a = p.parse_args()
    for name in p.parse_args().presets:
        drive = sim_drive("realistic", name, 512, 384, None, a.seed, a.frames)
        frames = [drive.get(i) for i in range(a.frames)]
        d = pseudo_label_drive(name, frames, drive.mount, (a.width, a.height), AdaptConfig())
        truth = np.stack([cv2.resize(f.labels, (a.width, a.height), interpolation=cv2.INTER_NEAREST)
                          for f in frames if f.labels is not None])
        lab = d.labels
        used = lab != IGNORE
        parts = [f"SYNTHETIC {name}: {a.frames} frames, rows {', '.join(f'{r:+.3f}' for r in d.rows_lateral_m)} m, "
                 f"{100 * used.mean():.1f} % of pixels pseudo-labelled"]
        for c, cname in enumerate(CLASS_NAMES):
            m = lab == c
            prec = (truth[m] == c).mean() if m.any() else float("nan")
            cover = (m & (truth == c)).sum() / max(1, (truth == c).sum())
            parts.append(f"{cname}: precision {100 * prec:.1f} %, covers {100 * cover:.1f} % of the true {cname}")
        if a.plants:
            for intra in (False, True):
                full = pseudo_label_drive(name, frames, drive.mount, (512, 384), AdaptConfig(intra_row=intra))
                conf = np.zeros((3, 3), int)
                for k, f in enumerate(frames):
                    assert f.labels is not None
                    for c in (1, 2):
                        n, comp = cv2.connectedComponents((full.labels[k] == c).astype(np.uint8))
                        for j in range(1, n):
                            conf[c, np.bincount(f.labels[comp == j], minlength=3).argmax()] += 1
                rule = "crop lattice" if intra else "row band only"
                for c in (1, 2):
                    n = int(conf[c].sum())
                    parts.append(f"plants, {rule}: {n} pseudo-{CLASS_NAMES[c]}, {conf[c, c]} truly "
                                 f"{CLASS_NAMES[c]} ({100 * conf[c, c] / max(1, n):.0f} %), true soil/crop/weed "
                                 f"{conf[c].tolist()}")
        print("\n    ".join(parts))


if __name__ == "__main__":
    main()
