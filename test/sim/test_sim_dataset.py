"""`cropweed simulate` to the Sugar Beets layout: files, formats, determinism; and to bags."""
from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from cropweed_ros.cli import main
from cropweed_ros.commands import simulate as commands
from cropweed_ros.sim.dataset import LAYOUT
from cropweed_ros.sim.simulator import SIM_EXTRAS_KEY, Simulator
from cropweed_ros.types import CLASS_COLOURS


def _simulate(out: Path, *extra: str) -> int:
    return main(["simulate", "--frames", "3", "--seed", "1", "--width", "128", "--height", "96",
                 "--no-progress", "--out", str(out), *extra])


def _labels_from_colours(bgr: np.ndarray) -> np.ndarray:
    rgb = bgr[..., ::-1]
    out = np.full(rgb.shape[:2], 255, np.uint8)
    for cls, colour in enumerate(CLASS_COLOURS):
        out[np.all(rgb == colour, axis=2)] = cls
    return out


def test_dataset_layout_reads_back(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    assert _simulate(out, "--preset", "stuttgart") == 0
    parser = argparse.ArgumentParser()
    commands.add_arguments(parser)
    args = parser.parse_args(["--preset", "stuttgart", "--frames", "3", "--seed", "1", "--width", "128",
                              "--height", "96", "--out", str(out)])
    sim = Simulator(commands.config_from_args(args), 1)
    stamps = [float(s) for s in (out / LAYOUT["timestamps"]).read_text().split()]
    assert stamps == pytest.approx([sim.stamp(i) for i in range(3)], abs=1e-6)
    plants = yaml.safe_load((out / LAYOUT["plants"]).read_text())["plants"]
    ids = {p["id"] for p in plants}
    for i in range(3):
        frame = sim.frame(i)
        rgb = cv2.imread(str(out / (LAYOUT["rgb"] % i)), cv2.IMREAD_UNCHANGED)
        nir = cv2.imread(str(out / (LAYOUT["nir"] % i)), cv2.IMREAD_UNCHANGED)
        ann = cv2.imread(str(out / (LAYOUT["annotations"] % i)), cv2.IMREAD_UNCHANGED)
        inst = cv2.imread(str(out / (LAYOUT["instances"] % i)), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(rgb[..., ::-1], frame.image[..., :3])  # stored as BGR by OpenCV
        np.testing.assert_array_equal(nir, frame.image[..., 3])
        np.testing.assert_array_equal(_labels_from_colours(ann), frame.labels)
        assert inst.dtype == np.uint16
        np.testing.assert_array_equal(inst, frame.extras[SIM_EXTRAS_KEY].instances)
        assert set(np.unique(inst)) - {0} <= ids
    rows = [line.split() for line in (out / LAYOUT["odometry"]).read_text().splitlines()]
    assert rows[0][0] == "#" and all(len(r) == 7 for r in rows[1:])
    assert float(rows[1][0]) <= stamps[0] and float(rows[-1][0]) >= stamps[-1]
    calib = yaml.safe_load((out / LAYOUT["calibration_rgb"]).read_text())
    assert (calib["image_width"], calib["image_height"]) == (128, 96)
    assert calib["camera_matrix"]["data"][0] == pytest.approx(sim.camera.fx, abs=1e-5)
    assert len(calib["projection_matrix"]["data"]) == 12
    for p in plants:
        assert set(p) == {"id", "class", "kind", "x", "y", "area", "intra_row"}


def test_dataset_is_deterministic(tmp_path: Path) -> None:
    for name in ("a", "b"):
        assert _simulate(tmp_path / name, "--mode", "arrangement") == 0
    for key in ("rgb", "annotations"):
        rel = LAYOUT[key] % 2
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes()
    assert (tmp_path / "a" / LAYOUT["plants"]).read_text() == (tmp_path / "b" / LAYOUT["plants"]).read_text()


def test_simulate_to_bag(tmp_path: Path) -> None:
    from cropweed_ros.bags.rosbag_io import read_frames
    out = tmp_path / "bag"
    assert _simulate(out, "--format", "mcap", "--mode", "arrangement", "--fps", "4") == 0
    frames = list(read_frames(out))
    assert len(frames) == 3 and frames[0].labels is not None and frames[0].pose is not None


def test_simulate_rejects_bad_arguments(tmp_path: Path, capsys) -> None:
    assert _simulate(tmp_path / "x", "--speed", "-1") == 1
    assert "robot.speed" in capsys.readouterr().err


def test_options_are_never_abbreviated(tmp_path: Path, capsys) -> None:
    """``--frame 5`` must not be taken as ``--frames 5``."""
    with pytest.raises(SystemExit):
        main(["simulate", "--frame", "5", "--out", str(tmp_path / "y")])
    assert "unrecognized arguments: --frame" in capsys.readouterr().err
