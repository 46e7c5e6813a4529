"""``cropweed adapt``: pseudo-labels from NDVI and the row, fine-tuning, provenance and the report."""
from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from cropweed_ros.commands.adapt import adapt
from cropweed_ros.errors import ConfigError, DatasetError
from cropweed_ros.model.artifact import read_metadata
from cropweed_ros.model.inference import ModelRunner
from cropweed_ros.train.adapt import IGNORE, AdaptConfig, pseudo_label_drive
from cropweed_ros.train.config import TrainConfig
from cropweed_ros.train.loop import train
from cropweed_ros.types import CameraModel, CameraMount, ClassId, Frame, Pose2D

CAM = CameraModel(200, 150, 425.0, 425.0, 99.5, 74.5)   # 2 mm/px at 0.85 m
MOUNT = CameraMount(height=0.85)


def _frames() -> list[Frame]:
    """Five frames along +x: two plants on a row 5 cm left of the robot, one plant 11-19 cm right of it."""
    res = CAM.ground_resolution(MOUNT.height)
    row_u = int(round(CAM.cx - 0.05 / res))
    off_u = int(round(CAM.cx + 0.15 / res))
    out = []
    for k in range(5):
        img = np.zeros((CAM.height, CAM.width, 4), np.uint8)
        img[..., :3], img[..., 3] = (90, 70, 50), 60
        for u, v in ((row_u, 30), (row_u, 110), (off_u + 10 * (k - 2), 70)):
            cv2.circle(img, (u, v), 8, (40, 120, 30, 150), -1)
        out.append(Frame(image=img, stamp=float(k), camera=CAM, pose=Pose2D(float(k), 0.4 * k, 0.0, 0.0)))
    return out


def test_pseudo_labels_follow_the_row() -> None:
    d = pseudo_label_drive("toy", _frames(), MOUNT, (100, 75), AdaptConfig())
    assert d.images.shape == (5, 75, 100, 4) and d.labels.shape == (5, 75, 100)
    assert d.rows_lateral_m == pytest.approx((0.05,), abs=0.01)
    assert d.counts["crop_plants"] == 10 and d.counts["weed_plants"] == 5 and d.counts["ignored_plants"] == 0
    lab = d.labels[0]
    res = 2 * CAM.ground_resolution(MOUNT.height)
    row_u, off_u = int(round((CAM.cx - 0.05 / CAM.ground_resolution(0.85)) / 2)), int(round(
        (CAM.cx + 0.15 / CAM.ground_resolution(0.85)) / 2))
    assert lab[15, row_u] == ClassId.CROP and lab[35, off_u - 10] == ClassId.WEED
    assert lab[70, 5] == ClassId.SOIL
    # the plant's rim (within the soil margin) is left out
    rim = int(round(8 / 2 + 0.005 / res))
    assert lab[15, row_u + rim] == IGNORE


def test_plants_between_row_and_weed_distance_are_left_out() -> None:
    cfg = AdaptConfig(weed_min_distance_m=0.30)   # the off-row plants at 0.16-0.24 m are neither
    d = pseudo_label_drive("toy", _frames(), MOUNT, (100, 75), cfg)
    assert d.counts["weed_plants"] == 0 and d.counts["ignored_plants"] == 5
    with pytest.raises(ConfigError, match="must exceed the row"):
        AdaptConfig(weed_min_distance_m=0.01)


@pytest.fixture(scope="module")
def tiny_model(tiny_config: Callable[..., TrainConfig], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tiny")
    res = train(tiny_config(epochs=1, steps_per_epoch=1), out)
    assert res.model_path is not None
    return res.model_path


def test_adapt_writes_a_model_with_provenance_and_a_report(tiny_model: Path, tmp_path: Path) -> None:
    out = tmp_path / "adapted.pt"
    cfg = AdaptConfig(steps=2, warmup_steps=1, holdout_frames=3)
    summary = adapt(tiny_model, ["sample:bonirob"], out, cfg, report=tmp_path / "rep", progress=False,
                    log=lambda _m: None)
    meta = read_metadata(out)
    a = meta.training["adaptation"]
    assert a["steps"] == 2 and a["from_model"] == tiny_model.name  # a name and a hash, never a path
    from cropweed_ros.model.metadata import file_sha256
    assert a["from_model_ref"] == {"name": tiny_model.name, "sha256": file_sha256(tiny_model)}
    assert a["drives"] == ["sample:bonirob"]
    assert a["pseudo_labels"]["sample:bonirob"]["frames"] == 3   # the held-out frames are not used
    assert a["pseudo_labels"]["sample:bonirob"]["crop_plants"] >= 2
    assert meta.network == read_metadata(tiny_model).network
    ModelRunner.from_artifact(out)
    w = summary["weak_truth"]["sample:bonirob"]
    assert w["holdout"]["frames"] == "3..5" and w["holdout"]["after"]["frames"] == 3
    assert w["all"]["before"]["truth"] == "weak truth"
    doc = json.loads((tmp_path / "rep" / "adapt.json").read_text())
    assert doc["truth"] == "weak truth"
    assert (tmp_path / "rep" / "sample_bonirob" / "montage.png").is_file()
    page = (tmp_path / "rep" / "report.html").read_text()                   # the one before/after page
    assert "WEAK TRUTH before / after" in page and "held-out frames (not adapted on) 3..5" in page
    with pytest.raises(ConfigError, match="exists already"):
        adapt(tiny_model, ["sample:bonirob"], out, cfg, progress=False, log=lambda _m: None)


def test_adapt_refuses_labelled_or_simulated_data(tiny_model: Path, tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="unlabelled drive"):
        adapt(tiny_model, ["sim:bonn2016"], tmp_path / "x.pt", AdaptConfig(steps=1), progress=False,
              log=lambda _m: None)
    with pytest.raises(ConfigError, match="leaves none"):
        adapt(tiny_model, ["sample:bonirob"], tmp_path / "y.pt", AdaptConfig(steps=1, holdout_frames=6),
              progress=False, log=lambda _m: None)


def test_adapt_streams_a_bag(tiny_model: Path, tmp_path: Path) -> None:
    """A bag is read as a stream; its ground-truth topic is not used."""
    from cropweed_ros.cli import main
    bag = tmp_path / "drive"
    assert main(["simulate", "--frames", "10", "--seed", "3", "--width", "256", "--height", "192",
                 "--out", str(bag), "--format", "mcap", "--no-progress"]) == 0
    out = tmp_path / "a.pt"
    summary = adapt(tiny_model, [str(bag)], out, AdaptConfig(steps=1, warmup_steps=1, holdout_frames=2),
                    progress=False, log=lambda _m: None)
    counts = summary["adaptation"]["pseudo_labels"][str(bag)]
    assert counts["frames"] == 8 and counts["placed_frames"] == 8
    assert summary["weak_truth"][str(bag)]["holdout"]["frames"] == "8..9"
    assert read_metadata(out).training["adaptation"]["steps"] == 1
