"""Object-wise crop/weed metric (Lottes et al. 2018, Sec. IV-A) plus pixel IoU and confusion.

Objects. Ground-truth objects are the class-wise 8-connected components of crop and of weed.
Objects smaller than ``min_area_m2`` (default 0.5 cm^2, converted to pixels with the ground
resolution ``m_per_px``) are noise: ignored, neither hit nor missed.

Matching. A GT object is "missed" (predicted soil) when fewer than ``min_vegetation`` (50 %) of its
pixels are predicted crop or weed; otherwise its predicted class is the majority of the crop/weed
predictions over its pixels (a tie counts as its own class). Per class c:

* TP_c: GT objects of c predicted c; FN_c: GT objects of c predicted otherwise (missed/confused);
* FP_c: GT objects of the other class predicted c, plus predicted c components (8-connected,
  >= the minimum area) that touch no GT vegetation pixel (crop or weed, of any size).

Precision = TP/(TP+FP), recall = TP/(TP+FN), F1 = 2TP/(2TP+FP+FN); NaN when undefined. The
average F1 is the mean over crop and weed (NaN when either is undefined).

Weeds by size: recall of the GT weed objects in each area bin (0.5-1, 1-2, 2-4, 4-8 and >= 8
cm^2 by default, ``weed_size_bins_cm2``): the share predicted weed. Small weeds are the ones a stamper
should hit early and the ones a coarse ground resolution loses first.

Intra-row weeds (optional, per image): a flag map (H, W) bool, or an instance mask with the set of
flagged instance ids. A GT weed object is intra-row when most of its pixels are flagged.
Intra-row recall = intra-row weeds predicted weed / intra-row weeds. Intra-row precision counts
as false positives the GT crop objects predicted weed (crops stand in the row, so calling one
weed is a false intra-row weed): TP_intra / (TP_intra + FP_crop->weed).
"""
from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import InputError
from ..types import CLASS_NAMES, ClassId

__all__ = ["DEFAULT_MIN_AREA_M2", "DEFAULT_SIZE_BINS_CM2", "ClassScores", "SizeBin", "MetricResult",
           "ObjectMetric", "format_table", "format_size_table"]

DEFAULT_MIN_AREA_M2 = 0.5e-4
#: lower edges of the weed size bins in cm^2 (the last bin is open-ended)
DEFAULT_SIZE_BINS_CM2 = (0.5, 1.0, 2.0, 4.0, 8.0)
_N = len(ClassId)


def _ratio(num: float, den: float) -> float:
    return num / den if den > 0 else math.nan


@dataclass(frozen=True)
class ClassScores:
    """Object counts and scores (fractions in [0, 1], NaN when undefined) of one class."""

    tp: int
    fp: int
    fn: int

    @property
    def precision(self) -> float:
        return _ratio(self.tp, self.tp + self.fp)

    @property
    def recall(self) -> float:
        return _ratio(self.tp, self.tp + self.fn)

    @property
    def f1(self) -> float:
        return _ratio(2 * self.tp, 2 * self.tp + self.fp + self.fn)

    def to_dict(self) -> dict[str, float | int | None]:
        return {"tp": self.tp, "fp": self.fp, "fn": self.fn, "precision": _json(self.precision),
                "recall": _json(self.recall), "f1": _json(self.f1)}


def _json(v: float) -> float | None:
    return None if math.isnan(v) else float(v)


@dataclass(frozen=True)
class SizeBin:
    """GT weed objects with an area in [lo_cm2, hi_cm2) (``hi_cm2`` inf: open) and how many of them
    were predicted weed."""

    lo_cm2: float
    hi_cm2: float
    found: int
    total: int

    @property
    def recall(self) -> float:
        return _ratio(self.found, self.total)

    @property
    def label(self) -> str:
        return f">= {self.lo_cm2:g} cm2" if math.isinf(self.hi_cm2) else f"{self.lo_cm2:g}-{self.hi_cm2:g} cm2"

    def to_dict(self) -> dict[str, float | int | None]:
        return {"lo_cm2": self.lo_cm2, "hi_cm2": None if math.isinf(self.hi_cm2) else self.hi_cm2,
                "found": self.found, "total": self.total, "recall": _json(self.recall)}


@dataclass(frozen=True)
class MetricResult:
    """Accumulated object-wise and pixel-wise results over a set of images.

    ``pixel_confusion[g][p]``: pixels of GT class g predicted p. ``object_confusion[g - 1][p]``: GT
    crop (row 0) / weed (row 1) objects whose predicted class is p (0 = missed).
    """

    crop: ClassScores
    weed: ClassScores
    intra_weed: ClassScores | None
    pixel_confusion: tuple[tuple[int, ...], ...]
    object_confusion: tuple[tuple[int, ...], ...]
    n_images: int
    n_ignored: int
    min_area_m2: float
    #: weed recall by object size (see the module docstring)
    weed_by_size: tuple[SizeBin, ...] = ()

    @property
    def small_weed_recall(self) -> float:
        """Recall of the weeds below 2 cm^2 (the bins that end at or below 2 cm^2)."""
        small = [b for b in self.weed_by_size if b.hi_cm2 <= 2.0]
        return _ratio(sum(b.found for b in small), sum(b.total for b in small))

    @property
    def avg_f1(self) -> float:
        return 0.5 * (self.crop.f1 + self.weed.f1)

    @property
    def iou(self) -> tuple[float, ...]:
        """Pixel IoU of soil, crop, weed."""
        cm = np.asarray(self.pixel_confusion, dtype=np.float64)
        inter = np.diag(cm)
        union = cm.sum(0) + cm.sum(1) - inter
        return tuple(_ratio(float(i), float(u)) for i, u in zip(inter, union, strict=True))

    @property
    def mean_iou(self) -> float:
        return float(np.mean(self.iou))

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict (NaN -> None)."""
        return {
            "avg_f1": _json(self.avg_f1),
            "crop": self.crop.to_dict(),
            "weed": self.weed.to_dict(),
            "intra_weed": None if self.intra_weed is None else self.intra_weed.to_dict(),
            "iou": {name: _json(v) for name, v in zip(CLASS_NAMES, self.iou, strict=True)},
            "mean_iou": _json(self.mean_iou),
            "pixel_confusion": [list(r) for r in self.pixel_confusion],
            "object_confusion": [list(r) for r in self.object_confusion],
            "n_images": self.n_images,
            "n_ignored": self.n_ignored,
            "min_area_m2": self.min_area_m2,
            "weed_by_size": [b.to_dict() for b in self.weed_by_size],
            "small_weed_recall": _json(self.small_weed_recall),
        }


class ObjectMetric:
    """Accumulates the object-wise metric over images: ``update()`` per image, then ``result()``."""

    def __init__(self, min_area_m2: float = DEFAULT_MIN_AREA_M2, min_vegetation: float = 0.5,
                 weed_size_bins_cm2: tuple[float, ...] = DEFAULT_SIZE_BINS_CM2) -> None:
        if not (math.isfinite(min_area_m2) and min_area_m2 >= 0):
            raise InputError(f"min_area_m2 must be finite and >= 0, got {min_area_m2}")
        edges = tuple(float(b) for b in weed_size_bins_cm2)
        if not edges or any(b < 0 or not math.isfinite(b) for b in edges) or list(edges) != sorted(set(edges)):
            raise InputError(f"weed_size_bins_cm2 must be increasing finite values >= 0, got {weed_size_bins_cm2}")
        self._edges = edges
        if not 0.0 < min_vegetation <= 1.0:
            raise InputError(f"min_vegetation must be in (0, 1], got {min_vegetation}")
        self.min_area_m2 = min_area_m2
        self.min_vegetation = min_vegetation
        self.reset()

    def reset(self) -> None:
        self._pix = np.zeros((_N, _N), dtype=np.int64)
        self._obj = np.zeros((2, _N), dtype=np.int64)
        self._unmatched = np.zeros(_N, dtype=np.int64)  # predicted components on GT soil, by class
        self._intra = np.zeros(3, dtype=np.int64)  # tp, fn, fp
        self._size = np.zeros((2, len(self._edges)), dtype=np.int64)  # found, total per weed size bin
        self._has_intra = False
        self._images = 0
        self._ignored = 0

    def update(self, pred: np.ndarray, gt: np.ndarray, m_per_px: float,
               intra_row_mask: np.ndarray | None = None, *, instances: np.ndarray | None = None,
               intra_row_ids: Collection[int] | None = None) -> None:
        """Add one image: predicted and GT label masks (H, W) of class ids, ground m/px."""
        pred, gt = np.asarray(pred), np.asarray(gt)
        if pred.shape != gt.shape or pred.ndim != 2:
            raise InputError(f"pred {pred.shape} and gt {gt.shape} must be equal (H, W) masks")
        for name, m in (("pred", pred), ("gt", gt)):
            if m.size and (m.min() < 0 or m.max() >= _N):
                raise InputError(f"{name} has labels outside 0..{_N - 1}: {np.unique(m)[:8].tolist()}")
        if not (math.isfinite(m_per_px) and m_per_px > 0):
            raise InputError(f"m_per_px must be finite and > 0, got {m_per_px}")
        flags = self._intra_flags(gt.shape, intra_row_mask, instances, intra_row_ids)
        pred, gt = pred.astype(np.int64), gt.astype(np.int64)
        min_px = self.min_area_m2 / (m_per_px * m_per_px)

        self._pix += np.bincount((gt * _N + pred).ravel(), minlength=_N * _N).reshape(_N, _N)
        crop_as_weed = 0
        for cls in (ClassId.CROP, ClassId.WEED):
            n, lab, stats, _ = cv2.connectedComponentsWithStats((gt == cls).astype(np.uint8), connectivity=8)
            area = stats[1:, cv2.CC_STAT_AREA]
            counts = np.bincount((lab * _N + pred).ravel(), minlength=n * _N).reshape(n, _N)[1:]
            keep = area >= min_px
            self._ignored += int((~keep).sum())
            counts, area = counts[keep], area[keep]
            veg = counts[:, ClassId.CROP] + counts[:, ClassId.WEED]
            other = ClassId.WEED if cls == ClassId.CROP else ClassId.CROP
            predicted = np.where(counts[:, other] > counts[:, cls], other, cls)
            predicted = np.where(veg < self.min_vegetation * area, ClassId.SOIL, predicted)
            self._obj[cls - 1] += np.bincount(predicted, minlength=_N)
            if cls == ClassId.CROP:
                crop_as_weed = int((predicted == ClassId.WEED).sum())
            else:
                self._add_sizes(area * (m_per_px * m_per_px) * 1e4, predicted == ClassId.WEED)
            if cls == ClassId.WEED and flags is not None:
                flagged = np.bincount(lab.ravel(), weights=flags.ravel(), minlength=n)[1:][keep]
                intra = flagged * 2 > area
                hit = predicted == ClassId.WEED
                self._intra += (int((intra & hit).sum()), int((intra & ~hit).sum()), crop_as_weed)
        veg_gt = (gt > 0).ravel()
        for cls in (ClassId.CROP, ClassId.WEED):
            n, lab, stats, _ = cv2.connectedComponentsWithStats((pred == cls).astype(np.uint8), connectivity=8)
            touch = np.bincount(lab.ravel(), weights=veg_gt, minlength=n)[1:]
            self._unmatched[cls] += int(((stats[1:, cv2.CC_STAT_AREA] >= min_px) & (touch == 0)).sum())
        self._images += 1

    def _add_sizes(self, area_cm2: np.ndarray, hit: np.ndarray) -> None:
        b = np.searchsorted(np.asarray(self._edges), area_cm2, side="right") - 1
        ok = b >= 0
        self._size[0] += np.bincount(b[ok & hit], minlength=len(self._edges))
        self._size[1] += np.bincount(b[ok], minlength=len(self._edges))

    def _intra_flags(self, shape: tuple[int, ...], mask: np.ndarray | None, instances: np.ndarray | None,
                     ids: Collection[int] | None) -> np.ndarray | None:
        if mask is not None and (instances is not None or ids is not None):
            raise InputError("give either intra_row_mask or instances + intra_row_ids, not both")
        if (instances is None) != (ids is None):
            raise InputError("instances and intra_row_ids must be given together")
        if instances is not None:
            if instances.shape != shape:
                raise InputError(f"instances {instances.shape} != gt {shape}")
            mask = np.isin(instances, np.fromiter(ids or (), dtype=np.int64))
        if mask is None:
            return None
        if mask.shape != shape:
            raise InputError(f"intra_row_mask {mask.shape} != gt {shape}")
        self._has_intra = True
        return mask.astype(np.float64)

    def result(self) -> MetricResult:
        """The scores over every image added so far."""
        obj = self._obj

        def scores(cls: int) -> ClassScores:
            row, other = obj[cls - 1], obj[2 - cls]
            return ClassScores(tp=int(row[cls]), fn=int(row.sum() - row[cls]),
                               fp=int(other[cls] + self._unmatched[cls]))

        intra = None
        if self._has_intra:
            tp, fn, fp = (int(v) for v in self._intra)
            intra = ClassScores(tp=tp, fp=fp, fn=fn)
        return MetricResult(
            crop=scores(ClassId.CROP), weed=scores(ClassId.WEED), intra_weed=intra,
            pixel_confusion=tuple(tuple(int(v) for v in r) for r in self._pix),
            object_confusion=tuple(tuple(int(v) for v in r) for r in obj),
            n_images=self._images, n_ignored=self._ignored, min_area_m2=self.min_area_m2,
            weed_by_size=tuple(SizeBin(lo, hi, int(f), int(t)) for lo, hi, f, t in zip(
                self._edges, (*self._edges[1:], math.inf), self._size[0], self._size[1], strict=True)))


def _pct(v: float) -> str:
    return "n/a" if math.isnan(v) else f"{100.0 * v:.1f}"


def format_table(results: Mapping[str, MetricResult]) -> str:
    """The paper's table: avg. F1, recall (crop, weed[, intra]), precision (...), in %."""
    intra = any(r.intra_weed is not None for r in results.values())
    cls_cols = ["Crop", "Weed"] + (["Intra-Weed"] if intra else [])
    head1 = ["Approach", "avg. F1 [%]"] + ["Recall [%]"] + [""] * (len(cls_cols) - 1) \
        + ["Precision [%]"] + [""] * (len(cls_cols) - 1)
    head2 = ["", ""] + cls_cols * 2
    rows = []
    for name, r in results.items():
        extra_r = [_pct(r.intra_weed.recall) if r.intra_weed else "n/a"] if intra else []
        extra_p = [_pct(r.intra_weed.precision) if r.intra_weed else "n/a"] if intra else []
        rows.append([name, _pct(r.avg_f1), _pct(r.crop.recall), _pct(r.weed.recall), *extra_r,
                     _pct(r.crop.precision), _pct(r.weed.precision), *extra_p])
    table = [head1, head2, *rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(head1))]

    def line(row: list[str]) -> str:
        return " | ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths, strict=True)))

    sep = "-+-".join("-" * w for w in widths)
    return "\n".join([line(head1), line(head2), sep, *(line(r) for r in rows)])


def format_size_table(results: Mapping[str, MetricResult]) -> str:
    """Weed recall by object size, one row per result: ``recall % (found/total)`` per bin."""
    first = next(iter(results.values()), None)
    if first is None or not first.weed_by_size:
        return ""
    head = ["Weed recall by size", *(b.label for b in first.weed_by_size)]
    rows = [[name, *(f"{_pct(b.recall)} ({b.found}/{b.total})" for b in r.weed_by_size)]
            for name, r in results.items()]
    table = [head, *rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(head))]

    def line(row: list[str]) -> str:
        return " | ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths, strict=True)))

    return "\n".join([line(head), "-+-".join("-" * w for w in widths), *(line(r) for r in rows)])
