"""Evaluation report folder: metrics JSON, the paper-style table and PNG plots (matplotlib, Agg),
and ``report.html``, one self-contained page of the same (:mod:`cropweed_ros.report`).

matplotlib is imported lazily (it is an optional dependency); figures are made with
``matplotlib.figure.Figure``, never pyplot, so no global backend or state is touched.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from .. import strictjson
from ..errors import InputError
from ..types import CLASS_NAMES, colour_mask
from .metric import MetricResult, format_table

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["Sample", "plot_learning_curves", "plot_class_scores", "plot_confusion_matrix", "save_montage",
           "write_report", "class_legend", "write_weak_report", "write_adapt_page", "WEAK_ROWS"]

#: the weak-truth figures in the pages' tables: (key in WeakTruthResult.to_dict(), label, is a share)
WEAK_ROWS: tuple[tuple[str, str, bool], ...] = (
    ("soil_fp_rate", "soil false positives (of soil pixels)", True),
    ("phantom_weeds_per_frame", "phantom weeds per frame", False),
    ("row_crop_share", "row plants labelled crop", True),
    ("off_row_weed_share", "off-row plants labelled weed", True),
    ("vegetation_recall", "vegetation recall", True),
    ("frames", "frames", False),
)

#: (image (H, W, 3|4) uint8 R, G, B[, NIR], predicted labels (H, W), ground-truth labels (H, W))
Sample = tuple[np.ndarray, np.ndarray, np.ndarray]


def _figure(**kwargs: Any) -> Figure:
    try:
        from matplotlib.figure import Figure
    except ImportError as err:  # pragma: no cover - matplotlib is in the test extras
        raise InputError("reports need matplotlib (pip install matplotlib)") from err
    return Figure(**kwargs)


def plot_learning_curves(runs: Mapping[str, Sequence[Mapping[str, Any]]], path: str | Path,
                         title: str = "validation avg F1 (object-wise)") -> Path:
    """Validation avg F1 of one or more runs against optimiser steps and against wall time.

    ``runs`` maps a run name to its history rows (``step``, ``wall_s``, ``val.avg_f1``), as the
    training loop keeps them in its checkpoint. Where the validation set holds intra-row weeds
    (``val.intra_weed.recall``), their recall is drawn too, dashed in the run's colour.
    """
    fig = _figure(figsize=(10, 3.8))
    ax_step, ax_wall = fig.subplots(1, 2)
    any_intra = False
    for name, rows in runs.items():
        pts = [(r["step"], r.get("wall_s", float("nan")), (r.get("val") or {}).get("avg_f1"),
                ((r.get("val") or {}).get("intra_weed") or {}).get("recall")) for r in rows]
        pts = [p for p in pts if p[2] is not None]
        if not pts:
            continue
        steps, walls, f1, intra = zip(*pts, strict=True)
        minutes = np.asarray(walls, dtype=np.float64) / 60.0
        (line,) = ax_step.plot(steps, f1, marker=".", label=f"{name}: avg F1")
        ax_wall.plot(minutes, f1, marker=".", color=line.get_color(), label=f"{name}: avg F1")
        ir = np.asarray([np.nan if v is None else v for v in intra], dtype=np.float64)
        if np.isfinite(ir).any():
            any_intra = True
            for ax, x in ((ax_step, steps), (ax_wall, minutes)):
                ax.plot(x, ir, linestyle="--", marker="x", markersize=3, color=line.get_color(),
                        label=f"{name}: intra-row weed recall")
    for ax, xlabel in ((ax_step, "optimiser step"), (ax_wall, "wall time [min]")):
        ax.set_xlabel(xlabel)
        ax.set_ylabel("val avg F1 / intra-row weed recall" if any_intra else "val avg F1")
        ax.set_ylim(0.0, 1.0)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="lower right", fontsize=8)
    fig.suptitle(title)
    return _save(fig, path)


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    return path


def plot_confusion_matrix(matrix: Sequence[Sequence[int]] | np.ndarray, path: str | Path, *,
                          labels: Sequence[str] = CLASS_NAMES, title: str = "pixel confusion",
                          col_labels: Sequence[str] | None = None) -> Path:
    """Row-normalised confusion matrix (rows: ground truth, columns: prediction) with counts."""
    cm = np.asarray(matrix, dtype=np.float64)
    cols = list(col_labels) if col_labels is not None else list(labels)
    if cm.ndim != 2 or cm.shape != (len(labels), len(cols)):
        raise InputError(f"confusion matrix shape {cm.shape} does not fit labels {labels} x {cols}")
    rows = cm.sum(axis=1, keepdims=True)
    norm = np.divide(cm, rows, out=np.zeros_like(cm), where=rows > 0)
    fig = _figure(figsize=(1.3 * len(cols) + 1.5, 1.1 * len(labels) + 1.2))
    ax = fig.add_subplot()
    im = ax.imshow(norm, vmin=0.0, vmax=1.0, cmap="Blues")
    for (i, j), v in np.ndenumerate(norm):
        ax.text(j, i, f"{100 * v:.1f}%\n{int(cm[i, j])}", ha="center", va="center", fontsize=8,
                color="white" if v > 0.5 else "black")
    ax.set_xticks(range(len(cols)), cols)
    ax.set_yticks(range(len(labels)), list(labels))
    ax.set_xlabel("predicted")
    ax.set_ylabel("ground truth")
    ax.set_title(title)
    fig.colorbar(im, ax=ax, fraction=0.046)
    return _save(fig, path)


def plot_class_scores(results: MetricResult | Mapping[str, MetricResult], path: str | Path) -> Path:
    """Grouped bars of object-wise precision, recall and F1 for crop and weed (per result)."""
    if isinstance(results, MetricResult):
        results = {"": results}
    groups = ["crop P", "crop R", "crop F1", "weed P", "weed R", "weed F1"]
    fig = _figure(figsize=(7.0, 3.2))
    ax = fig.add_subplot()
    x = np.arange(len(groups))
    width = 0.8 / max(len(results), 1)
    for k, (name, r) in enumerate(results.items()):
        vals = [r.crop.precision, r.crop.recall, r.crop.f1, r.weed.precision, r.weed.recall, r.weed.f1]
        texts = ["n/a" if np.isnan(v) else f"{100.0 * v:.0f}" for v in vals]
        vals = [0.0 if np.isnan(v) else 100.0 * v for v in vals]
        bars = ax.bar(x + (k - (len(results) - 1) / 2) * width, vals, width, label=name or None)
        ax.bar_label(bars, labels=texts, fontsize=7)
    ax.set_xticks(x, groups)
    ax.set_ylim(0, 105)
    ax.set_ylabel("%")
    ax.set_title("object-wise precision / recall / F1")
    if len(results) > 1:
        ax.legend(fontsize=8)
    return _save(fig, path)


def _fit(img: np.ndarray, width: int, nearest: bool) -> np.ndarray:
    if img.shape[1] <= width:
        return img
    h = max(1, round(img.shape[0] * width / img.shape[1]))
    return cv2.resize(img, (width, h), interpolation=cv2.INTER_NEAREST if nearest else cv2.INTER_AREA)


def save_montage(samples: Sequence[Sample], path: str | Path, *, max_width: int = 400) -> Path:
    """One row per sample: RGB image | prediction | ground truth (colour masks)."""
    if not samples:
        raise InputError(f"{path}: no samples for the montage")
    fig = _figure(figsize=(9.0, 2.4 * len(samples)))
    axes = fig.subplots(len(samples), 3, squeeze=False)
    for row, (image, pred, gt) in zip(axes, samples, strict=True):
        if image.shape[:2] != pred.shape or pred.shape != gt.shape:
            raise InputError(f"montage sample shapes differ: {image.shape}, {pred.shape}, {gt.shape}")
        panels = (_fit(np.ascontiguousarray(image[..., :3]), max_width, False),
                  _fit(colour_mask(pred), max_width, True), _fit(colour_mask(gt), max_width, True))
        for ax, panel, title in zip(row, panels, ("image", "prediction", "ground truth"), strict=True):
            ax.imshow(panel)
            ax.set_title(title, fontsize=9)
            ax.set_axis_off()
    class_legend(fig, present=[m for _, pred, gt in samples for m in (pred, gt)], loc="lower center",
                 bbox_to_anchor=(0.5, 0.0))  # the mask colours drawn
    fig.subplots_adjust(bottom=0.06 + 0.04 / len(samples))
    return _save(fig, path)


def write_report(out_dir: str | Path, results: MetricResult | Mapping[str, MetricResult], *,
                 samples: Sequence[Sample] = (), html: bool = True) -> dict[str, Path]:
    """Write metrics.json, table.txt, the plots and (``html``) report.html into ``out_dir``; returns
    {name: path}. ``results`` is one result or several by name (each gets its own confusion matrices).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    named = {"model": results} if isinstance(results, MetricResult) else dict(results)
    if not named:
        raise InputError(f"{out}: no results to report")
    paths: dict[str, Path] = {}
    paths["metrics"] = out / "metrics.json"
    paths["metrics"].write_text(strictjson.dumps({k: r.to_dict() for k, r in named.items()}, indent=2) + "\n")
    paths["table"] = out / "table.txt"
    paths["table"].write_text(format_table(named) + "\n")
    for name, r in named.items():
        suffix = "" if len(named) == 1 else f"_{_slug(name)}"
        paths[f"confusion{suffix}"] = plot_confusion_matrix(
            r.pixel_confusion, out / f"confusion_matrix{suffix}.png", title=f"pixel confusion {name}".strip())
        paths[f"object_confusion{suffix}"] = plot_confusion_matrix(
            r.object_confusion, out / f"object_confusion{suffix}.png", labels=CLASS_NAMES[1:],
            col_labels=("missed", *CLASS_NAMES[1:]), title=f"object confusion {name}".strip())
    paths["scores"] = plot_class_scores(named, out / "precision_recall.png")
    if samples:
        paths["montage"] = save_montage(samples, out / "montage.png")
    if html:
        paths["html"] = _evaluation_page(named, paths).write(out)
    return paths


def _pct(v: float) -> str:
    return "n/a" if v is None or (isinstance(v, float) and np.isnan(v)) else f"{100.0 * v:.1f} %"


def _evaluation_page(named: Mapping[str, MetricResult], paths: Mapping[str, Path]) -> Any:
    """The page of :func:`write_report`: the table of the paper's figures and the plots it wrote."""
    from ..report import Report, Table
    page = Report(f"cropweed evaluate: {', '.join(named)}", "object-wise metric (paper Sec. IV-A), labelled data")
    rows = tuple((name, _pct(r.avg_f1), _pct(r.crop.recall), _pct(r.weed.recall), _pct(r.crop.precision),
                  _pct(r.weed.precision), str(r.n_images)) for name, r in named.items())
    page.table(Table("Metrics", ("model", "avg. F1", "crop recall", "weed recall", "crop precision",
                                 "weed precision", "images"), rows))
    for key, heading in (("montage", "Samples: image | prediction | ground truth"),
                         ("scores", "Object-wise precision / recall / F1")):
        if key in paths:
            page.png_file(heading, paths[key])
    for key, path in paths.items():
        if key.startswith(("confusion", "object_confusion")):
            page.png_file(path.stem.replace("_", " "), path)
    return page


def class_legend(ax: Any, extra: Sequence[tuple[str, tuple[int, int, int]]] = (), *,
                 present: Sequence[np.ndarray] | None = None, **kwargs: Any) -> None:
    """A colour legend of the label masks (soil, crop, weed; plus ``extra`` (name, RGB) entries);
    with ``present`` (the label masks drawn), only the classes they contain."""
    from matplotlib.patches import Patch

    from ..types import CLASS_COLOURS
    shown = set(range(len(CLASS_NAMES))) if present is None else \
        {int(v) for m in present for v in np.unique(m)}
    entries = [(n, c) for i, (n, c) in enumerate(zip(CLASS_NAMES, CLASS_COLOURS, strict=True)) if i in shown]
    entries += list(extra)
    handles = [Patch(facecolor=(c[0] / 255.0, c[1] / 255.0, c[2] / 255.0), edgecolor="grey", label=n) for n, c in entries]
    ax.legend(handles=handles, **{"loc": "upper center", "ncol": len(handles), "fontsize": 8, **kwargs})


def write_weak_report(out_dir: str | Path, name: str, result: Any,
                      samples: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]] = (), *,
                      html: bool = True) -> dict[str, Path]:
    """metrics.json, summary.txt, montage.png (image | NDVI vegetation | prediction, with a
    legend) and (``html``) report.html of a weak-truth evaluation
    (:class:`~cropweed_ros.eval.weaktruth.WeakTruthResult`); ``samples`` are (image, weak
    vegetation mask, predicted labels)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"metrics": out / "metrics.json", "summary": out / "summary.txt"}
    paths["metrics"].write_text(strictjson.dumps({name: result.to_dict()}, indent=2) + "\n")
    paths["summary"].write_text(f"{name}\n" + "\n".join(result.lines()) + "\n")
    if samples:
        paths["montage"] = _save(_weak_montage(name, result, samples), out / "montage.png")
    if html:
        from ..report import Report, Table
        page = Report(f"cropweed evaluate: {name}, WEAK TRUTH", result.lines()[0])
        d = result.to_dict()
        page.table(Table("Weak-truth figures", ("figure", "value"),
                         tuple((label, _weak_value(d[key], share)) for key, label, share in WEAK_ROWS),
                         note="weak truth: vegetation from NDVI, crops from the row; never mixed with "
                              "labelled results"))
        if "montage" in paths:
            page.png_file("Samples: image | weak truth | prediction", paths["montage"])
        paths["html"] = page.write(out)
    return paths


def _weak_value(v: Any, share: bool) -> str:
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return "n/a"
    return f"{100.0 * v:.1f} %" if share else (f"{v:.2f}" if isinstance(v, float) else str(v))


def write_adapt_page(out_dir: str | Path, summary: Mapping[str, Any],
                     pictured: Mapping[str, tuple[Any, Sequence[Sample]]] | None = None) -> Path:
    """``out_dir/report.html`` of ``cropweed adapt``: the weak-truth figures before and after adapting,
    per drive and part (all frames, held out), and the adapted model's samples per drive.
    ``summary`` is adapt's report (``weak_truth``: drive -> part -> frames/before/after);
    ``pictured``: drive -> (weak-truth result, samples) of the adapted model."""
    from ..report import Report, Table
    name = Path(str(summary.get("model", "adapted"))).stem
    page = Report(f"cropweed adapt: {name}, WEAK TRUTH before / after",
                  f"from {summary.get('from_model', '?')}; weak truth: vegetation from NDVI, crops from the row")
    for drive, parts in (summary.get("weak_truth") or {}).items():
        for part, rec in parts.items():
            before, after = rec["before"], rec["after"]
            rows = tuple((label, _weak_value(before.get(key), share), _weak_value(after.get(key), share))
                         for key, label, share in WEAK_ROWS)
            what = "all frames" if part == "all" else "held-out frames (not adapted on)"
            page.table(Table(f"{Path(drive).name or drive}: {what} {rec.get('frames', '')}",
                             ("figure", "before", "after"), rows))
    for drive, (res, samples) in (pictured or {}).items():
        if samples:
            page.figure(f"{Path(drive).name or drive}: the adapted model",
                        _weak_montage(name, res, samples))
    ad = summary.get("adaptation") or {}
    if ad:
        page.table(Table("Adaptation", ("setting", "value"),
                         tuple((k, str(ad[k])) for k in ("steps", "lr", "seconds", "final_loss") if k in ad)))
    return page.write(out_dir)


def _weak_montage(name: str, result: Any, samples: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]]
                  ) -> Figure:
    """Rows of image | NDVI vegetation | prediction, with the legend of the mask colours."""
    fig = _figure(figsize=(10.0, 2.6 * len(samples) + 0.6))
    axes = fig.subplots(len(samples), 3, squeeze=False)
    thr = result.config.ndvi_threshold
    for row, (image, veg, pred) in zip(axes, samples, strict=True):
        panels = (_fit(np.ascontiguousarray(image[..., :3]), 400, False),
                  _fit(np.where(veg[..., None], np.uint8(255), np.uint8(0)).repeat(3, 2), 400, True),
                  _fit(colour_mask(pred), 400, True))
        titles = ("image (real)", f"weak truth: NDVI > {thr:g} (white)", f"{name}: prediction")
        for ax, panel, title in zip(row, panels, titles, strict=True):
            ax.imshow(panel)
            ax.set_title(title, fontsize=9)
            ax.set_axis_off()
    extra: list[tuple[str, tuple[int, int, int]]] = \
        [("vegetation (weak truth)", (255, 255, 255))] if any(v.any() for _, v, _ in samples) else []
    class_legend(fig, extra, present=[pred for _, _, pred in samples], loc="lower center",
                 bbox_to_anchor=(0.5, 0.0))
    fig.suptitle(f"{name} on real frames, WEAK TRUTH", fontsize=10)
    return fig


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name) or "result"
