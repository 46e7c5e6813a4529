"""Report folder: JSON, table and PNG plots get written from tiny inputs."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("matplotlib")

from cropweed_ros.errors import InputError  # noqa: E402
from cropweed_ros.eval.metric import ObjectMetric  # noqa: E402
from cropweed_ros.eval.report import plot_confusion_matrix, save_montage, write_report  # noqa: E402


def _sample() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    gt = np.zeros((24, 32), np.uint8)
    gt[2:12, 2:12], gt[12:22, 18:28] = 1, 2
    pred = gt.copy()
    pred[12:22, 18:28] = 1
    image = np.random.default_rng(0).integers(0, 256, (24, 32, 4), dtype=np.uint8)
    return image, pred, gt


def test_write_report(tmp_path: Path) -> None:
    image, pred, gt = _sample()
    m = ObjectMetric()
    m.update(pred, gt, 1e-3)
    paths = write_report(tmp_path / "rep", {"our": m.result(), "perfect": m.result()},
                         samples=[(image, pred, gt), (image, gt, gt)])
    for key in ("metrics", "table", "confusion_our", "confusion_perfect", "object_confusion_our", "scores",
                "montage"):
        assert paths[key].is_file() and paths[key].stat().st_size > 0, key
    for p in paths.values():
        if p.suffix == ".png":
            assert cv2.imread(str(p)) is not None
    assert json.loads(paths["metrics"].read_text())["our"]["weed"]["recall"] == 0.0
    assert "avg. F1" in paths["table"].read_text()
    single = write_report(tmp_path / "one", m.result())
    assert (tmp_path / "one" / "confusion_matrix.png").is_file() and "montage" not in single


def test_plot_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not fit labels"):
        plot_confusion_matrix(np.zeros((2, 2)), tmp_path / "c.png")
    with pytest.raises(InputError, match="no samples"):
        save_montage([], tmp_path / "m.png")
    image, pred, gt = _sample()
    with pytest.raises(InputError, match="shapes differ"):
        save_montage([(image, pred[:10], gt)], tmp_path / "m.png")
    with pytest.raises(InputError, match="no results"):
        write_report(tmp_path / "r", {})
