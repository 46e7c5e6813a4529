"""Object-wise metric on hand-made masks with known answers (1 mm/px: 0.5 cm^2 = 50 px)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cropweed_ros.errors import InputError
from cropweed_ros.eval.metric import ObjectMetric, format_size_table, format_table

MPP = 1e-3
S, C, W = 0, 1, 2


def _scene() -> np.ndarray:
    """Two 10x10 crops and one 10x10 weed on soil (60x60)."""
    gt = np.zeros((60, 60), np.uint8)
    gt[5:15, 5:15] = C
    gt[5:15, 40:50] = C
    gt[40:50, 20:30] = W
    return gt


def _run(pred: np.ndarray, gt: np.ndarray, **kw):  # type: ignore[no-untyped-def]
    m = ObjectMetric()
    m.update(pred, gt, MPP, **kw)
    return m.result()


def test_perfect() -> None:
    gt = _scene()
    r = _run(gt.copy(), gt)
    assert (r.crop.tp, r.crop.fp, r.crop.fn, r.weed.tp, r.weed.fp, r.weed.fn) == (2, 0, 0, 1, 0, 0)
    assert r.avg_f1 == 1.0 and r.crop.precision == 1.0 and r.weed.recall == 1.0
    assert r.iou == (1.0, 1.0, 1.0) and r.mean_iou == 1.0
    assert r.pixel_confusion == ((3600 - 300, 0, 0), (0, 200, 0), (0, 0, 100))
    assert r.object_confusion == ((0, 2, 0), (0, 0, 1))
    assert r.intra_weed is None and r.n_images == 1 and r.n_ignored == 0


def test_missed_object() -> None:
    gt = _scene()
    pred = gt.copy()
    pred[40:50, 20:30] = S
    r = _run(pred, gt)
    assert (r.weed.tp, r.weed.fp, r.weed.fn) == (0, 0, 1)
    assert r.weed.recall == 0.0 and math.isnan(r.weed.precision) and r.weed.f1 == 0.0
    assert r.crop.f1 == 1.0 and r.avg_f1 == 0.5
    assert r.object_confusion[1] == (1, 0, 0)
    assert r.iou[W] == 0.0


def test_confused_class() -> None:
    gt = _scene()
    pred = gt.copy()
    pred[40:50, 20:30] = C
    r = _run(pred, gt)
    assert (r.crop.tp, r.crop.fp, r.crop.fn) == (2, 1, 0)
    assert (r.weed.tp, r.weed.fp, r.weed.fn) == (0, 0, 1)
    assert r.crop.precision == pytest.approx(2 / 3) and r.crop.f1 == pytest.approx(0.8)
    assert r.pixel_confusion[W] == (0, 100, 0)


def test_false_positive_on_soil() -> None:
    gt = _scene()
    pred = gt.copy()
    pred[25:35, 45:55] = W  # 100 px of weed where there is only soil
    r = _run(pred, gt)
    assert (r.weed.tp, r.weed.fp, r.weed.fn) == (1, 1, 0)
    assert r.weed.precision == 0.5 and r.crop.precision == 1.0


def test_tiny_objects_are_ignored() -> None:
    gt = _scene()
    gt[52:57, 52:57] = W  # 25 px = 0.25 cm^2 < 0.5 cm^2
    pred = _scene()
    pred[52:57, 2:7] = C  # tiny predicted crop on soil: not a false positive either
    r = _run(pred, gt)
    assert r.n_ignored == 1
    assert (r.weed.tp, r.weed.fp, r.weed.fn) == (1, 0, 0) and r.crop.fp == 0
    # at 0.5 mm/px the same 25 px are 0.0625 cm^2, at 2 mm/px they are 1 cm^2 and count
    m = ObjectMetric()
    m.update(pred, gt, 2e-3)
    big = m.result()
    assert big.weed.fn == 1 and big.crop.fp == 1 and big.n_ignored == 0


def test_vegetation_fraction_and_majority() -> None:
    gt = np.zeros((30, 30), np.uint8)
    gt[0:10, 0:10] = C
    gt[15:25, 15:25] = W
    pred = np.zeros_like(gt)
    pred[0:4, 0:10] = C  # 40 % vegetation: missed
    pred[15:21, 15:25] = C  # 60 crop px + 30 weed px: majority crop
    pred[21:24, 15:25] = W
    r = _run(pred, gt)
    assert r.object_confusion == ((1, 0, 0), (0, 1, 0))
    pred[0:5, 0:10] = C  # exactly 50 %: counted as vegetation
    assert _run(pred, gt).object_confusion[0] == (0, 1, 0)


def test_eight_connectivity() -> None:
    gt = np.zeros((30, 30), np.uint8)
    gt[0:8, 0:8] = W
    gt[8:16, 8:16] = W  # touches the first square only at a corner
    r = _run(gt.copy(), gt)
    assert r.weed.tp == 1


def test_fp_component_touching_gt_is_not_counted_twice() -> None:
    gt = _scene()
    pred = gt.copy()
    pred[15:20, 5:15] = C  # crop prediction spilling over into soil, connected to a crop
    assert _run(pred, gt).crop.fp == 0


def test_intra_row_flags() -> None:
    gt = _scene()
    gt[40:50, 45:55] = W  # a second weed, inter-row
    pred = gt.copy()
    pred[5:15, 40:50] = W  # one crop called weed: a false intra-row weed
    flags = np.zeros(gt.shape, bool)
    flags[40:50, 20:30] = True
    r = _run(pred, gt, intra_row_mask=flags)
    assert r.intra_weed is not None
    assert (r.intra_weed.tp, r.intra_weed.fn, r.intra_weed.fp) == (1, 0, 1)
    assert r.intra_weed.recall == 1.0 and r.intra_weed.precision == 0.5
    # the same through an instance mask + flagged ids; the intra weed now missed
    inst = np.zeros(gt.shape, np.int32)
    inst[40:50, 20:30], inst[40:50, 45:55] = 7, 8
    pred[40:50, 20:30] = S
    r2 = _run(pred, gt, instances=inst, intra_row_ids={7})
    assert (r2.intra_weed.tp, r2.intra_weed.fn, r2.intra_weed.fp) == (0, 1, 1)  # type: ignore[union-attr]
    assert "Intra-Weed" in format_table({"a": r, "b": _run(gt, gt)})


def test_accumulates_over_images() -> None:
    gt = _scene()
    missed = gt.copy()
    missed[40:50, 20:30] = S
    m = ObjectMetric()
    m.update(gt, gt, MPP)
    m.update(missed, gt, MPP)
    r = m.result()
    assert (r.weed.tp, r.weed.fn, r.crop.tp) == (1, 1, 4) and r.n_images == 2
    assert r.weed.recall == 0.5
    m.reset()
    assert m.result().n_images == 0 and math.isnan(m.result().avg_f1)


def test_to_dict_is_strict_json_and_table() -> None:
    gt = _scene()
    pred = gt.copy()
    pred[40:50, 20:30] = S
    r = _run(pred, gt)
    d = json.loads(json.dumps(r.to_dict(), allow_nan=False))
    assert d["weed"]["precision"] is None and d["crop"]["f1"] == 1.0 and d["iou"]["weed"] == 0.0
    table = format_table({"our": r, "perfect": _run(gt, gt)})
    lines = table.splitlines()
    assert "avg. F1 [%]" in lines[0] and "Recall [%]" in lines[0] and "Precision [%]" in lines[0]
    assert lines[1].split("|")[2].strip() == "Crop"
    assert lines[3].split("|")[1].strip() == "50.0" and "n/a" in lines[3]
    assert lines[4].split()[2] == "100.0"


@pytest.mark.parametrize("pred, gt, mpp, kw, match", [
    (np.zeros((4, 4)), np.zeros((4, 5)), MPP, {}, "must be equal"),
    (np.full((4, 4), 3), np.zeros((4, 4)), MPP, {}, "pred has labels outside"),
    (np.zeros((4, 4)), np.full((4, 4), -1), MPP, {}, "gt has labels outside"),
    (np.zeros((4, 4)), np.zeros((4, 4)), 0.0, {}, "m_per_px must be"),
    (np.zeros((4, 4)), np.zeros((4, 4)), MPP, {"intra_row_mask": np.zeros((4, 4), bool),
                                                "instances": np.zeros((4, 4), int), "intra_row_ids": {1}},
     "not both"),
    (np.zeros((4, 4)), np.zeros((4, 4)), MPP, {"instances": np.zeros((4, 4), int)}, "given together"),
    (np.zeros((4, 4)), np.zeros((4, 4)), MPP, {"intra_row_mask": np.zeros((3, 4), bool)}, r"intra_row_mask \(3, 4\)"),
    (np.zeros((4, 4)), np.zeros((4, 4)), MPP, {"instances": np.zeros((3, 4), int), "intra_row_ids": {1}},
     r"instances \(3, 4\)"),
])
def test_update_errors(pred, gt, mpp, kw, match) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InputError, match=match):
        ObjectMetric().update(pred, gt, mpp, **kw)


def test_constructor_errors() -> None:
    with pytest.raises(InputError, match="min_area_m2"):
        ObjectMetric(min_area_m2=-1.0)
    with pytest.raises(InputError, match="min_vegetation"):
        ObjectMetric(min_vegetation=0.0)
    with pytest.raises(InputError, match="weed_size_bins_cm2"):
        ObjectMetric(weed_size_bins_cm2=(2.0, 1.0))


def test_weed_recall_by_size() -> None:
    """At 1 mm/px: weeds of 0.64, 1.44, 3.24 and 12.25 cm^2; the 1.44 cm^2 one is missed (soil)."""
    gt = np.zeros((80, 80), np.uint8)
    gt[2:10, 2:10] = W          # 64 px = 0.64 cm2
    gt[20:32, 2:14] = W         # 144 px = 1.44 cm2
    gt[40:58, 2:20] = W         # 324 px = 3.24 cm2
    gt[40:75, 40:75] = W        # 1225 px = 12.25 cm2
    gt[2:5, 60:63] = W          # 9 px: below 0.5 cm2, ignored
    pred = gt.copy()
    pred[20:32, 2:14] = S
    r = _run(pred, gt)
    bins = {b.label: (b.found, b.total) for b in r.weed_by_size}
    assert bins == {"0.5-1 cm2": (1, 1), "1-2 cm2": (0, 1), "2-4 cm2": (1, 1), "4-8 cm2": (0, 0),
                    ">= 8 cm2": (1, 1)}
    assert r.small_weed_recall == pytest.approx(0.5)
    assert math.isnan(r.weed_by_size[3].recall)
    d = json.loads(json.dumps(r.to_dict(), allow_nan=False))
    assert d["weed_by_size"][4]["hi_cm2"] is None and d["small_weed_recall"] == pytest.approx(0.5)
    table = format_size_table({"model": r})
    assert "1-2 cm2" in table and "0.0 (0/1)" in table and "n/a (0/0)" in table
