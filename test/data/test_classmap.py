"""Labelled folders read as they are: class-index masks in any order, colour masks in other
colours, JPEG images; unknown mask values name the file and the values; a folder without a
calibration gets the assumed scale only when asked to."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from cropweed_ros.data.classmap import ClassMap, parse_class_map
from cropweed_ros.data.dataset import LabelledDataset, assumed_mm_per_px, read_annotation
from cropweed_ros.errors import DatasetError, InputError

OURS = np.array([[0, 1, 2], [2, 1, 0]], np.uint8)   # soil, crop, weed in our ids


def write_index_folder(root: Path, ext: str = ".jpg") -> Path:
    """Two RGB images (JPEG by default) and 1-channel masks with 0 soil, 1 weed, 2 crop."""
    theirs = np.array([0, 2, 1], np.uint8)[OURS]          # ours -> the file's order
    for i in range(2):
        img = np.full((2, 3, 3), 100 + 50 * i, np.uint8)
        (root / "images").mkdir(parents=True, exist_ok=True)
        (root / "masks").mkdir(exist_ok=True)
        assert cv2.imwrite(str(root / "images" / f"IMG_{i:04d}{ext}"), img)
        assert cv2.imwrite(str(root / "masks" / f"IMG_{i:04d}.png"), theirs)
    return root


@pytest.mark.parametrize(("text", "index", "colours"), [
    ("0:soil,1:weed,2:crop", {0: 0, 1: 2, 2: 1}, None),
    ("#000000:soil, #ffff00:crop, 255/0/255:weed", None, {(0, 0, 0): 0, (255, 255, 0): 1, (255, 0, 255): 2}),
    ("", {0: 0, 1: 1, 2: 2}, {(0, 0, 0): 0, (0, 255, 0): 1, (255, 0, 0): 2}),
])
def test_parse_class_map(text: str, index: dict[int, int] | None, colours: dict | None) -> None:  # type: ignore[type-arg]
    m = parse_class_map(text)
    assert dict(m.index) == (index if index is not None else dict(ClassMap().index))
    assert dict(m.colours) == (colours if colours is not None else dict(ClassMap().colours))


@pytest.mark.parametrize(("text", "match"), [
    ("0:soil,1:tree", r"unknown class 'tree'"),
    ("0soil", r"expected VALUE:CLASS"),
    ("0:soil,0:crop", r"given twice"),
    ("300:soil", r"neither a class index"),
    ("256/0/0:weed", r"out of 0..255"),
])
def test_parse_class_map_errors(text: str, match: str) -> None:
    with pytest.raises(InputError, match=match):
        parse_class_map(text)


def test_index_masks_in_another_order_and_jpeg_images(tmp_path: Path) -> None:
    root = write_index_folder(tmp_path)
    ds = LabelledDataset(root, ground_resolution_m=0.001, classes=parse_class_map("0:soil,1:weed,2:crop"))
    assert len(ds) == 2 and ds.channels == ("R", "G", "B")
    f = ds[1]
    assert f.image.shape == (2, 3, 3) and f.image.dtype == np.uint8
    np.testing.assert_array_equal(f.labels, OURS)


def test_unknown_index_value_names_the_file_and_values(tmp_path: Path) -> None:
    root = write_index_folder(tmp_path)
    bad = np.array([[0, 1, 7], [9, 1, 0]], np.uint8)
    cv2.imwrite(str(root / "masks" / "IMG_0001.png"), bad)
    ds = LabelledDataset(root, ground_resolution_m=0.001, classes=parse_class_map("0:soil,1:weed,2:crop"))
    with pytest.raises(DatasetError, match=r"IMG_0001\.png: mask values \[7, 9\] are not in the class map "
                                           r"\(0:soil,1:weed,2:crop\); give the mask's classes"):
        ds[1]
    with pytest.raises(DatasetError, match=r"IMG_0001\.png: label ids \[7, 9\] .* --classes"):
        read_annotation(root / "masks" / "IMG_0001.png")


def test_colour_masks_in_other_colours(tmp_path: Path) -> None:
    palette = {0: (0, 0, 0), 1: (255, 255, 0), 2: (255, 0, 255)}   # ours -> colour (RGB)
    rgb = np.zeros((*OURS.shape, 3), np.uint8)
    for c, col in palette.items():
        rgb[OURS == c] = col
    path = tmp_path / "ann.png"
    cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    m = parse_class_map("#000000:soil,#ffff00:crop,#ff00ff:weed")
    np.testing.assert_array_equal(read_annotation(path, classes=m), OURS)
    rgb[0, 0] = (1, 2, 3)
    cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    with pytest.raises(DatasetError, match=r"ann\.png: unknown annotation colours \(RGB\) \(1,2,3\)"):
        read_annotation(path, classes=m)


def test_no_calibration_assumed_scale_only_when_asked(tmp_path: Path) -> None:
    root = write_index_folder(tmp_path)
    with pytest.raises(DatasetError, match="no calibration"):
        LabelledDataset(root, classes=parse_class_map("0:soil,1:weed,2:crop"))
    ds = LabelledDataset(root, classes=parse_class_map("0:soil,1:weed,2:crop"), default_mm_per_px=2.0)
    assert ds.scale_assumed
    assert ds.camera.ground_resolution(ds.mount.height) == pytest.approx(0.002)
    given = LabelledDataset(root, ground_resolution_m=0.002, classes=parse_class_map("0:soil,1:weed,2:crop"),
                            default_mm_per_px=1.0)
    assert not given.scale_assumed
    # scoring a model on the folder: the images span the model's input (3 px wide here)
    assert assumed_mm_per_px(root, 0.004, 6) == pytest.approx(8.0)
