"""scripts/make_bonirob_sample.py on a tiny chunk, and the shipped sample's size and provenance."""
from __future__ import annotations

from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from script_loader import load_script

from cropweed_ros.data import bonirob as br
from cropweed_ros.data.samples import bonirob_sample_dir
from cropweed_ros.types import CameraModel, Pose2D


def _script() -> ModuleType:
    return load_script("make_bonirob_sample")


def test_script_halves_a_chunk(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "src"
    for i in range(2):
        br.write_rgbn(np.full((12, 16, 4), 10 * i, np.uint8), src / br.RGB_DIR / f"rgb_{i:05d}.png",
                      src / br.NIR_DIR / f"nir_{i:05d}.png")
    br.write_timestamps_txt([1.0, 2.0], src / br.TIMESTAMPS_TXT)
    br.write_odom_txt([Pose2D(1.5, 0, 0, 0), Pose2D(2.5, 1, 0, 0)], src / br.ODOM_TXT)
    cam = CameraModel(16, 12, 20.0, 20.0, 7.5, 5.5)
    br.write_camera_info_yaml(cam, src / br.CAMERA_YAML)
    assert _script().main([str(src), "--out", str(tmp_path / "out")]) == 0
    assert "MB" in capsys.readouterr().out
    c = br.read_bonirob_chunk(tmp_path / "out")
    assert c.camera == cam.scaled(8, 6) and c.frames[1].image.shape == (6, 8, 4)
    assert (c.frames[1].image == 10).all() and len(c.odometry) == 2
    assert "CC BY-SA 4.0" in (tmp_path / "out" / "README.md").read_text()


def test_shipped_sample_is_small_and_documented() -> None:
    root = bonirob_sample_dir()
    total = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
    assert total < 6e6
    readme = (root / "README.md").read_text()
    for fact in ("CC BY-SA 4.0", "pybonirob", "Chebrolu", "INTER_AREA", "648x483"):
        assert fact in readme
