"""Weak truth for unlabelled RGB+NIR frames: NDVI vegetation, rows from odometry, the metrics."""
from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from cropweed_ros.commands.evaluate import DataSpec, parse_data_spec
from cropweed_ros.errors import ConfigError, InputError
from cropweed_ros.eval.weaktruth import (
    WeakTruthConfig,
    WeakTruthMetric,
    find_rows,
    ndvi,
    vegetation_mask,
    weak_frame,
)
from cropweed_ros.types import CameraModel, CameraMount, ClassId, Frame, Pose2D

# 200x150 px at 2 mm/px (0.4 x 0.3 m), camera at 0.85 m
CAM = CameraModel(200, 150, 425.0, 425.0, 99.5, 74.5)
MOUNT = CameraMount(height=0.85)
M_PER_PX = CAM.ground_resolution(MOUNT.height)


def _soil() -> np.ndarray:
    img = np.zeros((CAM.height, CAM.width, 4), np.uint8)
    img[..., :3] = (90, 70, 50)
    img[..., 3] = 60          # soil: NDVI (60 - 90) / 150 < 0
    return img


def _plant(img: np.ndarray, u: int, v: int, r: int) -> None:
    cv2.circle(img, (u, v), r, (40, 120, 30, 150), -1)  # R 40, NIR 150: NDVI 0.58


def test_ndvi_and_vegetation_mask_drop_specks() -> None:
    img = _soil()
    _plant(img, 50, 50, 8)                 # ~2 cm^2: a plant
    img[100, 150] = (40, 120, 30, 150)     # one pixel (0.04 cm^2): noise
    assert ndvi(img)[50, 50] == pytest.approx((150 - 40) / 190, abs=1e-6)
    assert ndvi(img)[0, 0] < 0
    veg = vegetation_mask(img, M_PER_PX)
    assert veg[50, 50] and not veg[100, 150] and not veg[0, 0]
    with pytest.raises(InputError, match="NIR"):
        ndvi(img[..., :3])


def test_find_rows_finds_two_rows_across_the_heading() -> None:
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 3, 60)
    y = np.concatenate([np.full(30, 0.10), np.full(30, 0.60)]) + rng.normal(0, 0.01, 60)
    weeds = np.c_[rng.uniform(0, 3, 10), rng.uniform(-0.2, 0.9, 10)]
    pts = np.r_[np.c_[x, y], weeds]
    rows = find_rows(pts, np.ones(len(pts)), heading=0.0)
    assert rows == pytest.approx([0.10, 0.60], abs=0.02)
    # the same field driven along +y: lateral is -x
    rows_y = find_rows(pts[:, ::-1], np.ones(len(pts)), heading=math.pi / 2)
    assert sorted(-rows_y) == pytest.approx([0.10, 0.60], abs=0.02)


def _drive(phantom: bool) -> WeakTruthMetric:
    """Five frames along +x, a row 5 cm left of the robot (image column ~88), one off-row plant per
    frame; a 'model' that labels exactly that (and, with ``phantom``, a weed blob on soil)."""
    metric = WeakTruthMetric(MOUNT)
    for k in range(5):
        img = _soil()
        labels = np.zeros(img.shape[:2], np.uint8)
        row_u = int(round(CAM.cx - 0.05 / M_PER_PX))   # left of the optical axis
        for v in (30, 110):
            _plant(img, row_u, v, 8)
            cv2.circle(labels, (row_u, v), 8, int(ClassId.CROP), -1)
        _plant(img, 170, 60 + 5 * k, 6)
        cv2.circle(labels, (170, 60 + 5 * k), 6, int(ClassId.WEED), -1)
        if phantom:
            cv2.circle(labels, (30, 130), 6, int(ClassId.WEED), -1)
        pose = Pose2D(float(k), 0.4 * k, 0.0, 0.0)
        metric.update(Frame(image=img, stamp=float(k), camera=CAM, pose=pose), labels)
    return metric


def test_metric_on_a_perfect_model() -> None:
    res = _drive(phantom=False).result()
    assert res.frames == res.placed_frames == 5
    assert res.rows_lateral_m == pytest.approx((0.05,), abs=0.01)
    assert res.row_plants == 10 and res.row_crop_share == 1.0
    assert res.off_row_plants == 5 and res.off_row_weed_share == 1.0
    assert res.vegetation_recall > 0.95 and res.soil_fp_rate == 0.0 and res.phantom_weeds == 0
    d = res.to_dict()
    assert d["truth"] == "weak truth" and json.dumps(d)
    assert all("WEAK TRUTH" in line or line.startswith("  ") for line in res.lines())


def test_metric_counts_phantom_weeds_and_soil_false_positives() -> None:
    res = _drive(phantom=True).result()
    assert res.phantom_weeds == 5 and res.phantom_weeds_per_frame == 1.0
    assert res.soil_fp_rate > 0.0
    assert res.row_crop_share == 1.0


def test_frame_without_pose_is_scored_but_not_placed() -> None:
    img = _soil()
    _plant(img, 60, 60, 8)
    labels = np.zeros(img.shape[:2], np.uint8)
    wf = weak_frame(Frame(image=img, stamp=0.0, camera=CAM), labels, MOUNT)
    assert not wf.placed and len(wf.plants) == 1 and math.isnan(wf.plants[0].x)
    assert wf.plants[0].predicted == ClassId.SOIL and wf.vegetation_hit_px == 0
    with pytest.raises(InputError, match="do not match"):
        weak_frame(Frame(image=img, stamp=0.0, camera=CAM), labels[:10], MOUNT)


def test_config_is_checked() -> None:
    with pytest.raises(InputError):
        WeakTruthConfig(ndvi_threshold=1.5)
    with pytest.raises(InputError):
        WeakTruthConfig(row_band_m=0.0)


def test_data_specs_for_unlabelled_real_data(tmp_path: Path) -> None:
    spec = parse_data_spec("sample:bonirob")
    assert spec.kind == "bonirob" and spec.weak
    with pytest.raises(ConfigError, match="unknown sample"):
        parse_data_spec("sample:nope")
    (tmp_path / "camera" / "jai" / "rgb").mkdir(parents=True)
    assert parse_data_spec(str(tmp_path)).kind == "bonirob"
    (tmp_path / "camera" / "jai" / "annotations").mkdir()
    assert parse_data_spec(str(tmp_path)).kind == "dataset"
    assert not DataSpec("sim", name="bonn2016").weak


def test_evaluate_command_on_the_shipped_real_frames(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from cropweed_ros.cli import main
    out = tmp_path / "weak.json"
    from cropweed_ros.model import default_model_path
    rc = main(["evaluate", "--model", str(default_model_path()), "--data", "sample:bonirob",
               "--json", str(out), "--report", str(tmp_path / "rep")])
    assert rc == 0
    text = capsys.readouterr().out
    assert "WEAK TRUTH" in text and "phantom weeds" in text
    doc = json.loads(out.read_text())
    assert doc["truth"] == "weak truth" and doc["synthetic"] is False
    w = doc["weak_truth"]
    assert w["frames"] == 6 and w["placed_frames"] == 5 and len(w["rows_lateral_m"]) == 1
    assert w["row_plants"] >= 6 and 0.0 <= w["soil_fp_rate"] <= 1.0
    assert (tmp_path / "rep" / "montage.png").is_file() and (tmp_path / "rep" / "summary.txt").is_file()
    # strict JSON: the six frames have no off-row plants (0/0), written as null, never a bare NaN
    for path in (out, tmp_path / "rep" / "metrics.json"):
        json.loads(path.read_text(), parse_constant=_not_json)
    assert w["off_row_plants"] == 0 and w["off_row_weed_share"] is None


def _not_json(name: str) -> None:
    raise AssertionError(f"{name} in a JSON file")


@pytest.mark.parametrize(("lateral", "text"), [(0.236, "row lines 0.236 m left of the robot's path"),
                                               (-0.058, "row lines 0.058 m right of the robot's path")])
def test_row_lines_say_which_side(lateral: float, text: str) -> None:
    """base_link: x forward, y left, so a positive lateral offset is left and a negative one right."""
    from cropweed_ros.eval.weaktruth import WeakTruthResult
    r = WeakTruthResult(frames=1, placed_frames=1, vegetation_recall=1.0, soil_fp_rate=0.0, phantom_weeds=0,
                        row_plants=0, row_plants_crop=0, off_row_plants=0, off_row_plants_weed=0,
                        rows_lateral_m=(lateral,))
    assert text in r.lines()[0]


def test_strict_json_writes_null_for_nan() -> None:
    import math

    import numpy as np

    from cropweed_ros import strictjson
    text = strictjson.dumps({"a": math.nan, "b": [math.inf, 1.5, np.float32("nan"), np.int64(3)], "c": (1, -math.inf)})
    assert json.loads(text, parse_constant=_not_json) == {"a": None, "b": [None, 1.5, None, 3], "c": [1, None]}


def test_crop_lattice_tells_intra_row_weeds_from_crops() -> None:
    from cropweed_ros.eval.weaktruth import lattice_classes, lattice_spacing
    rng = np.random.default_rng(3)
    crops = 0.07 + 0.2 * np.arange(20) + rng.normal(0, 0.01, 20)
    weeds = 0.07 + 0.2 * np.array([3, 8, 13]) + 0.1          # half-way between two crops
    along = np.r_[crops, weeds]
    w = np.ones(len(along))
    assert lattice_spacing(along, w) == pytest.approx(0.2, abs=0.01)
    cls, d = lattice_classes(along, w)
    assert (cls[:20] == ClassId.CROP).mean() >= 0.9
    assert (cls[20:] == ClassId.WEED).all()
    few, d_few = lattice_classes(along[:3], w[:3])
    assert math.isnan(d_few) and (few == 255).all()           # too few plants: the lattice cannot tell


def test_evaluate_weak_on_an_unlabelled_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A bag's ground-truth topic is not read: weak truth only, frames fed as in `cropweed process`,
    and the command points to `cropweed process` for the labels it has."""
    from cropweed_ros.cli import main
    from cropweed_ros.commands.evaluate import evaluate_weak
    from cropweed_ros.model import default_model_path
    from cropweed_ros.model.inference import ModelRunner
    bag = tmp_path / "drive"
    assert main(["simulate", "--frames", "12", "--seed", "2", "--width", "256", "--height", "192",
                 "--out", str(bag), "--format", "mcap", "--no-progress"]) == 0
    spec = parse_data_spec(str(bag))
    assert spec.kind == "bag" and spec.weak
    res, samples = evaluate_weak(ModelRunner.from_artifact(default_model_path()), spec)
    assert res.frames == 12 and res.placed_frames == 12 and len(samples) == 4
    assert len(res.rows_lateral_m) >= 1 and res.row_plants > 0
    assert 0.0 <= res.soil_fp_rate <= 1.0 and 0.0 <= res.vegetation_recall <= 1.0
    capsys.readouterr()
    assert main(["evaluate", "--model", str(default_model_path()), "--data", str(bag), "--json",
                 str(tmp_path / "e.json"), "--no-progress", "--max-sequences", "4"]) == 0
    assert f"note: this bag has ground-truth masks (/ground_truth/label_mask); `cropweed process {bag}" \
        in capsys.readouterr().out


def test_resolution_bound_loses_thin_structures_at_coarse_sizes() -> None:
    from cropweed_ros.eval.weaktruth import resolution_bound
    veg = np.zeros((96, 128), bool)
    veg[20:60, 30:32] = True       # a leaf 2 px wide
    veg[70:90, 80:100] = True      # a plant 20 px wide
    near, smooth = resolution_bound(veg, 128, 96)
    assert near == smooth == 1.0   # at its own size nothing is lost
    near, smooth = resolution_bound(veg, 32, 24)
    assert near < 0.9 and smooth <= 1.0
    assert all(np.isnan(v) for v in resolution_bound(np.zeros((8, 8), bool), 4, 4))


def test_resolution_bound_script_on_the_shipped_sample(capsys) -> None:  # type: ignore[no-untyped-def]
    from script_loader import load_script
    mod = load_script("resolution_bound")
    assert mod.main(["--sizes", "128x96,512x384"]) == 0
    out = capsys.readouterr().out
    assert "6 frames of sample:bonirob" in out and "512x384" in out
