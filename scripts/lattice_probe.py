#!/usr/bin/env python3
"""How well can the crop lattice be carried into the current frame at all? (SYNTHETIC, no network)

A measurement for the training issue: the arrangement model's in-row errors might be the
network's fault or the data's. This probe takes the arrangement stream's sequences (the same
simulator, variation and keyframes as ``config/train_arrangement.yaml``), lays the earlier
keyframes out below the current one at their odometry offsets (as the ``strip`` module does), and
fits a lattice per image column with no learning: the Fourier coefficient of the plant evidence
along the drive for candidate spacings 14-26 cm, the strongest spacing, its phase. Every
current-frame plant (ground-truth component) gets the phase agreement cos(2 pi (y - slot) / d) of
its pixels; "crop" when it exceeds a threshold. Printed per variant: crop recall and intra-row
weed recall at each threshold, and the threshold that maximises their mean.

Variants (cumulative knowledge):
  past-veg        the earlier frames' plants (crop and weed alike: what the network sees)
  past-veg+cur    and the current frame's plants
  past-crops      only the earlier frames' *crops* (their labels: more than any model knows)
  past-crops+d    and the field's true crop spacing (only the phase is fitted)
  past-crops+d+gt and the true poses instead of odometry

    python scripts/lattice_probe.py --sequences 300
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import replace

import cv2
import numpy as np

VARIANTS = ("past-veg", "past-veg+cur", "past-crops", "past-crops+d", "past-crops+d+gt")
THRESHOLDS = (-0.5, 0.0, 0.3, 0.5, 0.7, 0.9)


def lattice_agreement(strip: np.ndarray, h: int, periods_px: np.ndarray, blur_px: int) -> np.ndarray:
    """(h, W) phase agreement in the strip's first ``h`` rows of the best spacing per column."""
    rows, w = strip.shape
    ev = cv2.blur(strip, (blur_px, 1))  # the row is a few cm wide and drifts
    y = np.arange(rows, dtype=np.float64)[:, None]
    om = 2 * np.pi / periods_px[None, :]
    ac = ev.T.astype(np.float64) @ np.cos(om * y)  # W, K
    asn = ev.T.astype(np.float64) @ np.sin(om * y)
    k = np.hypot(ac, asn).argmax(1)
    cols = np.arange(w)
    phi = np.arctan2(asn[cols, k], ac[cols, k])
    yy = np.arange(h, dtype=np.float64)[:, None]
    return np.cos(2 * np.pi / periods_px[k][None, :] * yy - phi[None, :])


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default="config/train_arrangement.yaml")
    ap.add_argument("--sequences", type=int, default=300)
    ap.add_argument("--seed", type=int, default=4711, help="field seeds (not the training or validation ones)")
    ap.add_argument("--blur-cm", type=float, default=12.0, help="column smoothing of the evidence")
    ap.add_argument("--position-noise", type=float, default=None,
                    help="the simulator's crop position noise (sigma / spacing; default: the config's, 0.10)")
    a = ap.parse_args(argv)

    from cropweed_ros.config import load_yaml
    from cropweed_ros.sim.simulator import SIM_EXTRAS_KEY, Simulator
    from cropweed_ros.train.config import TrainConfig
    from cropweed_ros.train.data import START_SPREAD_FRAMES, field_seed, pose_offsets, sim_config_for

    cfg = load_yaml(TrainConfig, a.config)
    d, i = cfg.data, cfg.input
    vary = None if d.vary.empty else d.vary
    agree: dict[str, dict[str, list[float]]] = {v: {"crop": [], "intra": []} for v in VARIANTS}
    m_per_px = None
    for k in range(a.sequences):
        seed = field_seed(a.seed, k)
        sc = sim_config_for(d.mode, d.preset, i.width, i.height, vary, seed)
        if a.position_noise is not None:
            sc = replace(sc, field=replace(sc.field, position_noise=a.position_noise))
        sim = Simulator(sc, seed)
        start = int(np.random.default_rng([seed, 79]).integers(0, START_SPREAD_FRAMES))
        frames = next(sim.sequences(cfg.seq_len, count=1, start=start))
        cam, mount = frames[-1].camera, sim.mount
        m_per_px = cam.ground_resolution(mount.height)
        h, w = frames[-1].image.shape[:2]
        blur = max(1, int(round(a.blur_cm / 100 / m_per_px)) | 1)
        est = np.linspace(0.14, 0.26, 61) / m_per_px
        true_d = np.array([sim.config.field.intra_row_spacing / m_per_px])

        odo = pose_offsets([f.pose for f in frames[:-1]], frames[-1].pose, cam, mount)
        true = pose_offsets([sim.true_pose(f.stamp) for f in frames[:-1]], sim.true_pose(frames[-1].stamp), cam, mount)
        assert odo is not None and true is not None  # simulated frames always have a pose
        lab = frames[-1].labels
        assert lab is not None
        intra = getattr(frames[-1].extras.get(SIM_EXTRAS_KEY), "intra_row_mask", None)
        n, comp = cv2.connectedComponents((lab > 0).astype(np.uint8))
        for v in VARIANTS:
            offs = true if v.endswith("+gt") else odo
            strip = np.zeros((h * (cfg.seq_len + 1), w), np.float32)
            for f, off in zip(frames[:-1], offs, strict=True):
                assert f.labels is not None
                ev = (f.labels == 1) if "crops" in v else (f.labels > 0)
                top = int(round(off * h))
                lo, hi = max(top, h), min(top + h, strip.shape[0])
                if hi > lo:
                    strip[lo:hi] = ev[lo - top:hi - top]
            if v.endswith("+cur"):
                strip[:h] = lab > 0
            ag = lattice_agreement(strip, h, true_d if "+d" in v else est, blur)
            for c in range(1, n):
                m = comp == c
                cls = int(np.bincount(lab[m]).argmax())
                if cls == 1:
                    agree[v]["crop"].append(float(ag[m].mean()))
                elif intra is not None and intra[m].mean() > 0.5:
                    agree[v]["intra"].append(float(ag[m].mean()))
        if (k + 1) % 50 == 0:
            print(f"{k + 1}/{a.sequences} sequences", file=sys.stderr, flush=True)

    print(f"SYNTHETIC: {a.sequences} sequences of {a.config}'s stream (field seeds {a.seed}/k), "
          f"{m_per_px * 1000:.1f} mm/px, column smoothing {a.blur_cm:g} cm, position noise "
          f"{'the config' if a.position_noise is None else a.position_noise} x spacing")
    print(f"{len(agree[VARIANTS[0]]['crop'])} crops, {len(agree[VARIANTS[0]]['intra'])} intra-row weeds")
    head = " | ".join(f"t={t:+.1f}" for t in THRESHOLDS)
    print(f"| evidence | {head} | best mean (t) |")
    print("|---|" + "---|" * (len(THRESHOLDS) + 1))
    for v in VARIANTS:
        crop, wd = np.asarray(agree[v]["crop"]), np.asarray(agree[v]["intra"])
        cells = [f"{(crop > t).mean() * 100:.0f} / {(wd <= t).mean() * 100:.0f}" for t in THRESHOLDS]
        grid = np.linspace(-1, 1, 201)
        means = [((crop > t).mean() + (wd <= t).mean()) / 2 for t in grid]
        b = int(np.argmax(means))
        print(f"| {v} | " + " | ".join(cells) + f" | {means[b] * 100:.1f} ({grid[b]:+.2f}) |")
    print("cells: crop recall / intra-row weed recall, % (crop when the agreement > t)")
    # the exact lattice in 1-D: crops N(0, sigma) about their slots, intra-row weeds uniform along
    # the row; calling crop within +-w of a slot gives crop recall P(|N| < w), weed recall 1 - 2w/d
    for sig in sorted({0.10, 0.05, 0.023} | ({a.position_noise} if a.position_noise else set())):
        print(f"exact lattice, sigma = {sig:.3f} d: crop recall 95 % (w = 1.96 sigma) leaves intra-row weed "
              f"recall {max(0.0, 1 - 3.92 * sig) * 100:.0f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
