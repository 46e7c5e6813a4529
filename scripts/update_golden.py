"""Write the golden outputs of every shipped model (test/golden/NAME.npz) for the golden-output test.

    python scripts/update_golden.py

Run it only when a shipped model was changed on purpose (it records the model file's SHA-256):
the test fails if the TorchScript graph or the default fused path of a shipped model stops giving
these outputs on the fixed input, so a code change cannot silently change what a model does.
"""
from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cropweed_ros.model.inference import InferenceOptions, ModelRunner  # noqa: E402


def fixed_input(width: int, height: int, channels: int, frames: int = 5) -> list[np.ndarray]:
    """Deterministic frames: dark soil-like noise with a few bright-NIR discs (plants)."""
    import cv2
    rng = np.random.default_rng(20261215)
    out = []
    for _ in range(frames):
        img = rng.normal([60, 50, 35, 55][:channels], 8, (height, width, channels)).clip(0, 255).astype(np.uint8)
        for _ in range(4):
            c = (int(rng.integers(0, width)), int(rng.integers(0, height)))
            colour = [45, 70, 30, 150][:channels] if channels == 4 else [255] * channels
            cv2.circle(img, c, int(rng.integers(2, max(3, width // 20))), colour, -1)
        out.append(img)
    return out


def golden(path: Path) -> dict[str, np.ndarray]:
    runner = ModelRunner.from_artifact(path, options=InferenceOptions(backend="script"))
    m = runner.meta
    codes: list = []
    probs = None
    for img in fixed_input(m.input_width, m.input_height, m.network.in_channels):
        r = runner.step(img, codes)
        codes = (codes + [r.code])[-4:]
        probs = r.probs
    assert probs is not None
    return {"probs": probs.astype(np.float32), "sha256": np.array(hashlib.sha256(path.read_bytes()).hexdigest())}


def main() -> None:
    out = ROOT / "test" / "golden"
    out.mkdir(parents=True, exist_ok=True)
    for path in sorted((ROOT / "models").glob("*.pt")):
        g = golden(path)
        np.savez_compressed(out / f"{path.stem}.npz", probs=g["probs"].astype(np.float16), sha256=g["sha256"])
        print(f"wrote {out / (path.stem + '.npz')}")


if __name__ == "__main__":
    main()
