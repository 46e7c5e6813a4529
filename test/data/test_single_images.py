"""Single labelled images: flat folders (image and annotation side by side), tags matched by prefix
and suffix, a camera from mm/px, channel checks, the seeded validation hold-out."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from cropweed_ros.data import bonirob as br
from cropweed_ros.data.dataset import (
    LabelledDataset,
    camera_from_ground_resolution,
    fold_split,
    holdout_split,
    write_annotation,
)
from cropweed_ros.errors import DatasetError, InputError
from cropweed_ros.types import CameraModel, Pose2D

RES = 0.004  # m/px
CAM = CameraModel(16, 12, 20.0, 20.0, 7.5, 5.5)


def _image(rng: np.random.Generator, channels: int = 3, size: tuple[int, int] = (12, 16)) -> np.ndarray:
    return rng.integers(0, 256, (*size, channels), dtype=np.uint8)


def _labels(rng: np.random.Generator, size: tuple[int, int] = (12, 16)) -> np.ndarray:
    return rng.integers(0, 3, size, dtype=np.uint8)


def _flat(root: Path, n: int = 3, *, nir: bool = False, image: str = "{}_image.png",
          ann: str = "{}_annotation.png") -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """n frames '000'.. written side by side in ``root``; returns key -> (image, labels)."""
    rng = np.random.default_rng(5)
    out = {}
    for i in range(n):
        key = f"{i:03d}"
        img, lab = _image(rng, 4 if nir else 3), _labels(rng)
        br.write_rgbn(img, root / image.format(key), root / f"{key}_nir.png" if nir else None)
        write_annotation(lab, root / ann.format(key))
        out[key] = (img, lab)
    return out


def test_flat_folder_of_single_images(tmp_path: Path) -> None:
    written = _flat(tmp_path, 12)
    ds = LabelledDataset(tmp_path, ground_resolution_m=RES)
    assert ds.keys == tuple(f"{i:03d}" for i in range(12)) and not ds.has_nir and ds.single_images
    assert ds.channels == ("R", "G", "B") and ds.poses == (None,) * 12
    for f in ds:
        img, lab = written[str(f.extras["key"])]
        np.testing.assert_array_equal(f.image, img)
        np.testing.assert_array_equal(f.labels, lab)  # type: ignore[arg-type]
        assert f.pose is None and f.camera.ground_resolution(ds.mount.height) == pytest.approx(RES)


def test_flat_folder_with_nir_images_beside(tmp_path: Path) -> None:
    written = _flat(tmp_path, 2, nir=True)
    ds = LabelledDataset(tmp_path, ground_resolution_m=RES)
    assert ds.has_nir and ds.channels == ("R", "G", "B", "NIR")
    np.testing.assert_array_equal(ds[1].image, written["001"][0])


@pytest.mark.parametrize("image, ann", [
    ("{}_IMAGE.png", "{}_Annotation.png"),   # case-insensitive
    ("rgb_{}.png", "{}_mask.png"),           # prefix on one, suffix on the other
    ("{}.png", "label_{}.png"),              # untagged files beside the annotations are images
    ("img-{}.png", "{}-labels.png"),
    ("{}_rgb.png", "ann_{}_label.png"),      # both tags on one name, naming the same role
])
def test_tags_are_removed_by_prefix_and_suffix(tmp_path: Path, image: str, ann: str) -> None:
    _flat(tmp_path, 3, image=image, ann=ann)
    ds = LabelledDataset(tmp_path, ground_resolution_m=RES)
    assert ds.keys == ("000", "001", "002") and ds[2].labels is not None


def test_role_folders_match_by_suffix_too(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    br.write_rgbn(_image(rng), tmp_path / "images" / "a_image.png", None)
    write_annotation(_labels(rng), tmp_path / "masks" / "a_mask.png")
    write_annotation(_labels(rng), tmp_path / "masks" / "img_b.png")  # tags are only removed here
    br.write_rgbn(_image(rng), tmp_path / "images" / "b.png", None)
    ds = LabelledDataset(tmp_path, camera=CAM)
    assert ds.keys == ("a", "b") and ds[1].labels is not None


@pytest.mark.parametrize("edit, match", [
    (lambda r: write_annotation(np.zeros((12, 16), np.uint8), r / "007_annotation.png"),
     r"007_annotation.png: annotation without an RGB image \(1 such files\)"),
    (lambda r: (r / "002_annotation.png").unlink(), r"no annotation for frame '002' \(.*002_image.png\)"),
    (lambda r: br.write_rgbn(np.zeros((12, 16, 3), np.uint8), r / "002.png", None),
     r"002.png: same frame key '002' as .*002_image.png|002_image.png: same frame key '002' as .*002.png"),
    (lambda r: write_annotation(np.zeros((12, 16), np.uint8), r / "ann_009_image.png"),
     r"ann_009_image.png: the name is tagged as more than one of image/NIR/annotation"),
    (lambda r: write_annotation(np.zeros((12, 16), np.uint8), r / "annotations" / "000.png"),
     r"annotations both in .*annotations and beside the images \(3 files\)"),
    (lambda r: cv2.imwrite(str(r / "001_nir.png"), np.zeros((12, 16), np.uint8)),
     r"no NIR image for frame '000'"),
    (lambda r: br.write_odom_txt([Pose2D(0.0, 0.0, 0.0, 0.0)], r / "odom.txt"),
     r"odom.txt: odometry but no timestamps"),
])
def test_inconsistent_flat_folders_name_the_file(tmp_path: Path, edit, match: str) -> None:  # type: ignore[no-untyped-def]
    _flat(tmp_path, 3)
    edit(tmp_path)
    with pytest.raises(DatasetError, match=match):
        LabelledDataset(tmp_path, ground_resolution_m=RES)


def test_empty_flat_folder_and_annotations_only(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match=r"no RGB folder \(looked for .*images\) and no PNG images"):
        LabelledDataset(tmp_path, ground_resolution_m=RES)
    write_annotation(np.zeros((12, 16), np.uint8), tmp_path / "000_annotation.png")
    with pytest.raises(DatasetError, match="no PNG images in it"):
        LabelledDataset(tmp_path, ground_resolution_m=RES)
    (tmp_path / "000_annotation.png").unlink()
    br.write_rgbn(np.zeros((12, 16, 3), np.uint8), tmp_path / "000_image.png", None)
    with pytest.raises(DatasetError, match=r"no annotation folder .* and no annotations beside the images"):
        LabelledDataset(tmp_path, ground_resolution_m=RES)


def test_no_calibration_names_both_options(tmp_path: Path) -> None:
    _flat(tmp_path, 2)
    with pytest.raises(DatasetError, match=r"no calibration \(.*camera_info.yaml\) and no ground resolution: "
                                           r"give the images' scale in mm/px \(--mm-per-px.*or add a calibration"):
        LabelledDataset(tmp_path)


def test_camera_from_ground_resolution(tmp_path: Path) -> None:
    cam = camera_from_ground_resolution(64, 48, 0.002)
    assert (cam.width, cam.height, cam.cx, cam.cy) == (64, 48, 31.5, 23.5)
    assert cam.ground_resolution(br.DEFAULT_CAMERA_HEIGHT) == pytest.approx(0.002)
    assert cam.scaled(32, 24).ground_resolution(br.DEFAULT_CAMERA_HEIGHT) == pytest.approx(0.004)
    assert camera_from_ground_resolution(64, 48, 0.002, 0.5).ground_resolution(0.5) == pytest.approx(0.002)
    with pytest.raises(InputError, match="ground resolution must be a finite m/px > 0, got -1"):
        camera_from_ground_resolution(64, 48, -1.0)
    with pytest.raises(InputError, match="camera height must be finite and > 0"):
        camera_from_ground_resolution(64, 48, 0.002, 0.0)


def test_ground_resolution_overrides_the_calibration_and_fixes_the_size(tmp_path: Path) -> None:
    _flat(tmp_path, 2)
    br.write_camera_info_yaml(CAM, tmp_path / "camera_info.yaml")
    ds = LabelledDataset(tmp_path, ground_resolution_m=RES, camera_height=0.5)
    assert ds.camera.ground_resolution(ds.mount.height) == pytest.approx(RES) and ds.mount.height == 0.5
    assert LabelledDataset(tmp_path).camera == CAM
    with pytest.raises(InputError, match="give camera= or ground_resolution_m=, not both"):
        LabelledDataset(tmp_path, camera=CAM, ground_resolution_m=RES)
    with pytest.raises(DatasetError, match="ground resolution must be a finite m/px > 0"):
        LabelledDataset(tmp_path, ground_resolution_m=0.0)
    rng = np.random.default_rng(0)
    br.write_rgbn(_image(rng, size=(24, 32)), tmp_path / "001_image.png", None)
    write_annotation(_labels(rng, (24, 32)), tmp_path / "001_annotation.png")
    ds = LabelledDataset(tmp_path, ground_resolution_m=RES)
    with pytest.raises(DatasetError, match=r"001_image.png: image is 32x24 but .*000_image.png is 16x12; one "
                                           r"ground resolution \(mm/px\) needs images of one size"):
        ds[1]
    assert LabelledDataset(tmp_path).__getitem__(1).camera == CAM.scaled(32, 24)  # a calibration rescales


def test_check_channels(tmp_path: Path) -> None:
    _flat(tmp_path / "rgb_only", 2)
    _flat(tmp_path / "rgbn", 2, nir=True)
    rgb = LabelledDataset(tmp_path / "rgb_only", ground_resolution_m=RES)
    rgbn = LabelledDataset(tmp_path / "rgbn", ground_resolution_m=RES)
    rgb.check_channels(3)
    rgbn.check_channels(4)
    with pytest.raises(DatasetError, match=r"rgb_only: no NIR folder \(looked for camera/jai/nir, images/nir, nir, or "
                                           r"\*_nir.png beside the images .*\) but the model takes 4 channels "
                                           r"\(R, G, B, NIR\); for RGB-only data use a 3-channel model"):
        rgb.check_channels(4)
    with pytest.raises(DatasetError, match=r"frames have 4 channels \(R, G, B, NIR\) but my net takes 3"):
        rgbn.check_channels(3, "my net")


def test_holdout_split_is_seeded_random_and_does_not_leak() -> None:
    singles = [(i,) for i in range(40)]
    train, val = holdout_split(singles, 8, seed=3)
    assert len(val) == 8 and len(train) == 32 and set(train).isdisjoint(val)
    assert (train, val) == holdout_split(singles, 8, seed=3)
    assert val != singles[-8:] and val != holdout_split(singles, 8, seed=4)[1]
    assert holdout_split(singles, 0, seed=3) == (singles, [])
    assert len(holdout_split(singles[:3], 16, seed=3)[0]) == 1  # capped: one left for training
    # sequences: no validation target is in a training sequence (not even as history)
    seqs = [tuple(range(i, i + 3)) for i in range(20)]
    train, val = holdout_split(seqs, 4, seed=1)
    targets = {s[-1] for s in val}
    assert len(val) == 4 and all(targets.isdisjoint(s) for s in train) and train
    with pytest.raises(DatasetError, match=r"my_folder: no training sequences left after holding out 2 of 3"):
        holdout_split([(0, 1), (1, 2), (2, 3)], 2, seed=0, source="my_folder")


def test_fold_split_holds_every_image_out_once() -> None:
    singles = [(i,) for i in range(29)]
    held: list[tuple[int, ...]] = []
    for k in range(4):
        train, val = fold_split(singles, 4, k, seed=7)
        assert set(train).isdisjoint(val) and len(train) + len(val) == 29 and len(val) in (7, 8)
        assert (train, val) == fold_split(singles, 4, k, seed=7)
        held += val
    assert sorted(held) == singles
    assert fold_split(singles, 4, 0, seed=8)[1] != fold_split(singles, 4, 0, seed=7)[1]
    with pytest.raises(DatasetError, match=r"mine: 5 folds need at least 5 sequences and 2 folds, the dataset has 3"):
        fold_split(singles[:3], 5, 0, seed=7, source="mine")
    with pytest.raises(DatasetError, match=r"fold 4 is not one of 0..3"):
        fold_split(singles, 4, 4, seed=7)
