"""Labelled Sugar Beets-layout datasets: round trip through the writer, flat folders, bad files."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from cropweed_ros.data import bonirob as br
from cropweed_ros.data.dataset import (
    ANN_DIR,
    LabelledDataset,
    colour_from_labels,
    labels_from_colour,
    write_annotation,
    write_labelled_dataset,
)
from cropweed_ros.errors import DatasetError
from cropweed_ros.types import CameraModel, CameraMount, Frame, Pose2D

CAM = CameraModel(16, 12, 20.0, 20.0, 7.5, 5.5)


def _frames(n: int = 3, channels: int = 4) -> list[Frame]:
    rng = np.random.default_rng(2)
    return [Frame(image=rng.integers(0, 256, (12, 16, channels), dtype=np.uint8), stamp=100.0 + i,
                  camera=CAM, pose=Pose2D(100.0 + i, 0.3 * i, 0.0, 0.0, 0.3),
                  labels=rng.integers(0, 3, (12, 16), dtype=np.uint8)) for i in range(n)]


@pytest.fixture()
def written(tmp_path: Path) -> tuple[Path, list[Frame]]:
    frames = _frames()
    root = write_labelled_dataset(tmp_path / "ds", frames, mount=CameraMount(0.6, 0.1, -0.05, 0.02))
    return root, frames


def test_round_trip(written: tuple[Path, list[Frame]]) -> None:
    root, frames = written
    ds = LabelledDataset(root, camera_height=0.6)
    assert len(ds) == 3 and ds.has_nir and ds.camera == CAM
    assert (ds.mount.x, ds.mount.y, ds.mount.yaw, ds.mount.height) == pytest.approx((0.1, -0.05, 0.02, 0.6))
    for f, g in zip(frames, ds, strict=True):
        np.testing.assert_array_equal(g.image, f.image)
        np.testing.assert_array_equal(g.labels, f.labels)  # type: ignore[arg-type]
        assert g.stamp == pytest.approx(f.stamp) and g.pose is not None
        assert g.pose.x == pytest.approx(f.pose.x)  # type: ignore[union-attr]
    assert ds[-1].extras["index"] == 2
    with pytest.raises(IndexError, match="out of range"):
        ds[3]


def test_colour_conversion_round_trip() -> None:
    labels = np.array([[0, 1, 2], [2, 1, 0]], dtype=np.uint8)
    rgb = colour_from_labels(labels)
    assert tuple(rgb[0, 1]) == (0, 255, 0) and tuple(rgb[0, 2]) == (255, 0, 0)
    np.testing.assert_array_equal(labels_from_colour(rgb), labels)
    extra = labels_from_colour(np.full((1, 1, 3), 255, np.uint8), colours={(255, 255, 255): 2})
    assert extra[0, 0] == 2


def test_annotation_is_read_in_rgb_order(tmp_path: Path) -> None:
    """A crop pixel is (0,255,0) and a weed pixel (255,0,0) in RGB: OpenCV writes BGR on disk."""
    write_annotation(np.array([[2, 1]], np.uint8), tmp_path / "a.png")
    bgr = cv2.imread(str(tmp_path / "a.png"))
    assert tuple(bgr[0, 0]) == (0, 0, 255)  # weed stored as BGR red


def test_flat_rgb_only_layout(tmp_path: Path) -> None:
    """rgb/ + annotations/ matched by stem (prefixes differ), no NIR, mono label PNGs, camera passed."""
    rng = np.random.default_rng(3)
    labels = rng.integers(0, 3, (12, 16), dtype=np.uint8)
    for name in ("frame2", "frame10"):
        br.write_rgbn(rng.integers(0, 256, (12, 16, 3), dtype=np.uint8), tmp_path / "rgb" / f"rgb_{name}.png", None)
    write_annotation(labels, tmp_path / "annotations" / "ann_frame2.png")
    cv2.imwrite(str(tmp_path / "annotations" / "frame10.png"), labels)
    with pytest.raises(DatasetError, match="no calibration"):
        LabelledDataset(tmp_path)
    ds = LabelledDataset(tmp_path, camera=CAM.scaled(32, 24))  # rescaled to the image size
    assert ds.keys == ("frame2", "frame10") and not ds.has_nir
    f = ds[1]
    assert f.image.shape == (12, 16, 3) and f.camera.width == 16 and f.pose is None and f.stamp == 1.0
    np.testing.assert_array_equal(f.labels, labels)  # type: ignore[arg-type]


def test_unlabelled_frames_allowed_when_asked(written: tuple[Path, list[Frame]]) -> None:
    root, _ = written
    (root / ANN_DIR / "ann_00001.png").unlink()
    with pytest.raises(DatasetError, match="no annotation for frame '00001'"):
        LabelledDataset(root)
    ds = LabelledDataset(root, require_labels=False)
    assert ds[1].labels is None and ds[0].labels is not None


def _bad_colour(root: Path) -> None:
    img = cv2.imread(str(root / ANN_DIR / "ann_00002.png"))
    img[0, 0] = (10, 20, 30)
    cv2.imwrite(str(root / ANN_DIR / "ann_00002.png"), img)


@pytest.mark.parametrize("edit, index, match", [
    (lambda r: (r / br.RGB_DIR / "rgb_00001.png").write_bytes(b"garbage"), 1, r"rgb_00001.png: unreadable image"),
    (lambda r: (r / br.NIR_DIR / "nir_00000.png").write_bytes(b""), 0, r"nir_00000.png: unreadable image"),
    (lambda r: (r / ANN_DIR / "ann_00002.png").write_bytes(b"x"), 2, r"ann_00002.png: unreadable image"),
    (lambda r: write_annotation(np.zeros((6, 8), np.uint8), r / ANN_DIR / "ann_00001.png"), 1,
     r"ann_00001.png: annotation is 8x6 but .*rgb_00001.png is 16x12"),
    (_bad_colour, 2, r"ann_00002.png: unknown annotation colours \(RGB\) \(30,20,10\)"),
    (lambda r: cv2.imwrite(str(r / ANN_DIR / "ann_00000.png"), np.full((12, 16), 7, np.uint8)), 0,
     r"ann_00000.png: label ids \[7\]"),
    (lambda r: cv2.imwrite(str(r / br.NIR_DIR / "nir_00001.png"), np.zeros((4, 4), np.uint8)), 1,
     r"nir_00001.png: NIR is 4x4"),
])
def test_bad_files_raise_on_access(written: tuple[Path, list[Frame]], edit, index: int, match: str) -> None:  # type: ignore[no-untyped-def]
    root, _ = written
    edit(root)
    ds = LabelledDataset(root)
    with pytest.raises(DatasetError, match=match):
        ds[index]


@pytest.mark.parametrize("edit, match", [
    (lambda r: (r / br.NIR_DIR / "nir_00002.png").unlink(), r"no NIR image for frame '00002'"),
    (lambda r: write_annotation(np.zeros((12, 16), np.uint8), r / ANN_DIR / "ann_00009.png"),
     r"ann_00009.png: annotation without an RGB image"),
    (lambda r: (r / br.NIR_DIR / "00001.png").write_bytes(b""), r"same frame key '00001'"),
    (lambda r: br.write_timestamps_txt([1.0], r / br.TIMESTAMPS_TXT), r"timestamps.txt: 1 stamps for 3 images"),
    (lambda r: (r / br.EXTRINSICS_YAML).write_text("jai_camera: 0 0 0 0 0 0 1\n"), "does not look straight down"),
    (lambda r: (r / br.EXTRINSICS_YAML).write_text("other: 0 0 0 0 0 0 1\n"), "no 'jai_camera' entry"),
])
def test_inconsistent_folders_raise_on_open(written: tuple[Path, list[Frame]], edit, match: str) -> None:  # type: ignore[no-untyped-def]
    root, _ = written
    edit(root)
    with pytest.raises(DatasetError, match=match):
        LabelledDataset(root)


def test_missing_folders(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="no RGB folder"):
        LabelledDataset(tmp_path)
    (tmp_path / "rgb").mkdir()
    with pytest.raises(DatasetError, match="no PNG images"):
        LabelledDataset(tmp_path)
    br.write_rgbn(np.zeros((12, 16, 3), np.uint8), tmp_path / "rgb" / "a.png", None)
    with pytest.raises(DatasetError, match="no annotation folder"):
        LabelledDataset(tmp_path, camera=CAM)


def test_calibration_of_other_aspect_is_rejected(written: tuple[Path, list[Frame]]) -> None:
    root, _ = written
    ds = LabelledDataset(root, camera=CameraModel(16, 16, 20.0, 20.0, 7.5, 7.5))
    with pytest.raises(DatasetError, match="different aspect ratio"):
        ds[0]


def test_labels_from_colour_rejects_wrong_shape() -> None:
    with pytest.raises(DatasetError, match="my.png: colour annotation must be"):
        labels_from_colour(np.zeros((2, 2), np.uint8), source="my.png")


def test_images_rgb_beside_images_nir_is_a_flat_layout(tmp_path: Path) -> None:
    """The Sugar Beets ``images/rgb/*.png`` + ``images/nir/*.png`` layout pairs by frame key."""
    from cropweed_ros.data.dataset import calibration_file
    for sub, img in (("rgb", np.full((12, 16, 3), 90, np.uint8)), ("nir", np.full((12, 16), 200, np.uint8))):
        for i in range(2):
            (tmp_path / "images" / sub).mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(tmp_path / "images" / sub / f"{sub}_{i:03d}.png"), img)
    ds = LabelledDataset(tmp_path, ground_resolution_m=0.004, require_labels=False)
    assert ds.keys == ("000", "001") and ds.has_nir and ds.single_images
    assert ds[1].image.shape == (12, 16, 4) and int(ds[1].image[0, 0, 3]) == 200
    assert calibration_file(tmp_path) is None
    (tmp_path / "annotations").mkdir()
    (tmp_path / "annotations" / "ann_000.png").write_bytes(b"not a png")     # ignored, never read
    assert LabelledDataset(tmp_path, ground_resolution_m=0.004, read_labels=False)[0].labels is None
