"""``cropweed segment`` on a folder of seeded simulator frames, a bag, plain RGB images, the shipped
sample, and its error branches."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from cropweed_ros.cli import main
from cropweed_ros.commands.segment import CSV_HEADER, open_input, segment
from cropweed_ros.data.dataset import write_labelled_dataset
from cropweed_ros.errors import ConfigError, CropweedError, DatasetError
from cropweed_ros.types import Frame, Pose2D

N_FRAMES = 8


@pytest.fixture(scope="module")
def drive() -> tuple[list[Frame], list[Pose2D]]:
    """Seeded simulated frames (160x120, ~3.2 mm/px) with weeds, and the odometry of the drive."""
    from cropweed_ros.sim.config import preset
    from cropweed_ros.sim.simulator import Simulator
    cfg = preset("bonn2016", "realistic").with_overrides(**{"camera.width": 160, "camera.height": 120})
    sim = Simulator(cfg, seed=5)
    frames = list(sim.frames(N_FRAMES))
    return frames, sim.odometry(sim.stamp(N_FRAMES - 1) + 0.5)


@pytest.fixture(scope="module")
def folder(drive: tuple[list[Frame], list[Pose2D]], tmp_path_factory: pytest.TempPathFactory) -> Path:
    frames, odometry = drive
    return write_labelled_dataset(tmp_path_factory.mktemp("drive") / "field", frames, odometry=odometry)


@pytest.fixture(scope="module")
def runner():  # type: ignore[no-untyped-def]
    from cropweed_ros.model import default_model_path
    from cropweed_ros.model.inference import ModelRunner
    return ModelRunner.from_artifact(default_model_path())


@pytest.fixture(scope="module")
def rgb_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny random 3-channel (RGB) artifact."""
    import torch

    from cropweed_ros.model.artifact import ModelMetadata, export_model
    from cropweed_ros.model.network import NetworkConfig, SequentialFCN
    torch.manual_seed(0)
    cfg = NetworkConfig(in_channels=3, encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2, seq_len=3)
    meta = ModelMetadata(network=cfg, input_width=64, input_height=48, ground_resolution_m=0.008)
    return export_model(SequentialFCN(cfg), meta, tmp_path_factory.mktemp("model") / "rgb.pt")


@pytest.fixture(scope="module")
def tiny_runner(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    """A tiny random 4-channel model (64x48 at 16 mm/px), for many frames fast."""
    import torch

    from cropweed_ros.model.artifact import ModelMetadata, export_model
    from cropweed_ros.model.inference import ModelRunner
    from cropweed_ros.model.network import NetworkConfig, SequentialFCN
    torch.manual_seed(0)
    cfg = NetworkConfig(encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2, seq_len=3)
    meta = ModelMetadata(network=cfg, input_width=64, input_height=48, ground_resolution_m=0.016)
    return ModelRunner.from_artifact(export_model(SequentialFCN(cfg), meta, tmp_path_factory.mktemp("m") / "t.pt"))


def _open(runner, path: str | Path, **kw):  # type: ignore[no-untyped-def]
    return open_input(str(path), runner.channels, model_m_per_px=runner.meta.ground_resolution_m, **kw)


def test_segment_folder_writes_masks_overlays_targets_summary_and_report(folder: Path, tmp_path: Path,
                                                                         capsys: pytest.CaptureFixture[str]) -> None:
    out, rep = tmp_path / "seg", tmp_path / "rep"
    assert main(["segment", str(folder), "--out", str(out), "--report", str(rep), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert f"{N_FRAMES} frames" in printed and " ms " in printed and " %" in printed and "report:" in printed
    masks = sorted((out / "masks").glob("*.png"))
    assert len(masks) == N_FRAMES == len(list((out / "overlays").glob("*.png")))
    mask = cv2.imread(str(masks[0]), cv2.IMREAD_UNCHANGED)
    assert mask.dtype == np.uint8 and mask.shape == (120, 160) and set(np.unique(mask)) <= {0, 1, 2}
    overlay = cv2.imread(str(out / "overlays" / masks[0].name), cv2.IMREAD_UNCHANGED)
    assert overlay.shape[1] == 160 and overlay.shape[0] > 120 and overlay.shape[2] == 3  # + legend
    with open(out / "targets.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == CSV_HEADER
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == N_FRAMES and summary["targets_frame"] == "odom"
    assert summary["target_rows"] == len(rows) - 1 > 0            # the simulated field has weeds
    assert summary["weeds_tracked"] == len({r[2] for r in rows[1:]})
    for r in rows[1:]:
        assert r[0] in {m.stem for m in masks} and r[7] in ("0", "1") and float(r[5]) > 0
    page = (rep / "report.html").read_text()
    assert page.count("data:image/png;base64,") >= 3 and "http" not in page.replace("http-equiv", "")


def test_segment_bag_through_the_feeder(drive: tuple[list[Frame], list[Pose2D]], runner, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from cropweed_ros.bags.rosbag_io import write_bag
    frames, odometry = drive
    bag = tmp_path / "drive_bag"
    write_bag(bag, frames, odometry)
    summary, data = segment(_open(runner, bag), runner, tmp_path / "seg", progress=False)
    assert summary.kind == "bag" and summary.frames == N_FRAMES and summary.targets_frame == "odom"
    assert summary.frames_without_pose == 0 and len(data.drive) == N_FRAMES
    assert len(list((tmp_path / "seg" / "masks").glob("*.png"))) == N_FRAMES


def test_segment_a_fuzz_bag_counts_every_rejected_message(tiny_runner, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from cropweed_ros.bags.fuzz import BAD_CASES, write_fuzz_bag
    from cropweed_ros.commands.segment import write_segment_report
    from cropweed_ros.sim.config import preset
    from cropweed_ros.sim.simulator import Simulator
    n = 2 * len(BAD_CASES) + 2
    sim = Simulator(preset("bonn2016", "realistic").with_overrides(**{"camera.width": 96, "camera.height": 72}),
                    seed=3)
    fuzz = write_fuzz_bag(tmp_path / "fuzz", list(sim.frames(n)), sim.odometry(sim.stamp(n - 1) + 0.5), spacing=2)
    summary, data = segment(_open(tiny_runner, fuzz.path), tiny_runner, tmp_path / "seg", progress=False)
    assert summary.rejected == fuzz.expected_counts() and summary.frames == len(fuzz.good_stamps)
    assert "rejected " in "\n".join(summary.lines())
    assert json.loads((tmp_path / "seg" / "summary.json").read_text())["rejected_messages"] == fuzz.expected_counts()
    page = write_segment_report(tmp_path / "rep", summary, data).read_text()
    assert "rejected: duplicate" in page  # the summary table lists each kind


def test_segment_single_images_in_the_images_rgb_nir_layout(drive: tuple[list[Frame], list[Pose2D]], runner,  # type: ignore[no-untyped-def]
                                                            tmp_path: Path) -> None:
    frames, _ = drive
    root = tmp_path / "plain"
    for i, f in enumerate(frames[:3]):
        for sub, img in (("rgb", cv2.cvtColor(f.image[..., :3], cv2.COLOR_RGB2BGR)), ("nir", f.image[..., 3])):
            (root / "images" / sub).mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(root / "images" / sub / f"frame_{i:03d}.png"), img)
    src = _open(runner, root, mm_per_px=3.2)
    assert src.single_images and src.odometry is None
    summary, _ = segment(src, runner, tmp_path / "seg", progress=False)
    assert summary.frames == 3 and summary.targets_frame == "base_link of each image"
    assert sorted(p.stem for p in (tmp_path / "seg" / "masks").iterdir()) == ["frame_000", "frame_001", "frame_002"]


def test_segment_plain_rgb_images_with_an_rgb_model(drive: tuple[list[Frame], list[Pose2D]], rgb_model: Path,
                                                    tmp_path: Path) -> None:
    frames, _ = drive
    root = tmp_path / "photos"
    root.mkdir()
    for i, f in enumerate(frames[:2]):
        cv2.imwrite(str(root / f"IMG_{i}.png"), cv2.cvtColor(f.image[..., :3], cv2.COLOR_RGB2BGR))
    out = tmp_path / "seg"
    assert main(["segment", str(root), "--model", str(rgb_model), "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 2 and summary["mm_per_px_model_input"] == pytest.approx(8.0, rel=0.2)
    assert any("model's ground resolution" in n for n in summary["notes"])


def test_segment_the_shipped_sample(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "seg"
    assert main(["segment", "sample:bonirob", "--out", str(out), "--no-progress"]) == 0
    assert "sample:bonirob: 6 frames (648x483" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 6 and summary["kind"] == "sample"
    assert cv2.imread(str(out / "masks" / "00000.png"), cv2.IMREAD_UNCHANGED).shape == (483, 648)


def _rgb_only(root: Path, frames: list[Frame]) -> Path:
    root.mkdir()
    cv2.imwrite(str(root / "a.png"), cv2.cvtColor(frames[0].image[..., :3], cv2.COLOR_RGB2BGR))
    return root


@pytest.mark.parametrize("case, error, match", [
    ("empty", DatasetError, "empty folder: no PNG images"),
    ("jpeg", DatasetError, r"no PNG images \(1 other images, e.g. a.jpg\)"),
    ("unreadable", DatasetError, "a.png: unreadable image"),
    ("channels", DatasetError, "no NIR folder .* but the model takes 4 channels"),
    ("missing", DatasetError, "no such folder or bag"),
    ("sample", ConfigError, "unknown sample; known: sample:bonirob"),
    ("exists", DatasetError, "output exists already"),
])
def test_segment_errors(case: str, error: type[CropweedError], match: str, drive: tuple[list[Frame], list[Pose2D]],  # type: ignore[no-untyped-def]
                        folder: Path, runner, tmp_path: Path) -> None:
    frames, _ = drive
    root = tmp_path / "in"
    out = tmp_path / "seg"
    if case == "empty":
        root.mkdir()
    elif case == "jpeg":
        root.mkdir()
        cv2.imwrite(str(root / "a.jpg"), frames[0].image[..., :3])
    elif case == "unreadable":
        root.mkdir()
        (root / "a.png").write_bytes(b"not a png")
    elif case == "channels":
        _rgb_only(root, frames)
    elif case == "sample":
        root = Path("sample:nowhere")
    elif case == "exists":
        root = folder
        out.mkdir()
    with pytest.raises(error, match=match):
        segment(_open(runner, root), runner, out, progress=False)
    if case != "exists":
        assert not out.exists()  # nothing half-written


def test_segment_cli_reports_errors_on_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty").mkdir()
    assert main(["segment", str(tmp_path / "empty"), "--out", str(tmp_path / "seg"), "--no-progress"]) == 1
    assert "cropweed segment: error: " in capsys.readouterr().err
