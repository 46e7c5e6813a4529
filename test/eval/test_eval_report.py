"""Report folder: JSON, table and PNG plots get written from tiny inputs."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("matplotlib")

from cropweed_ros.errors import InputError  # noqa: E402
from cropweed_ros.eval.metric import ObjectMetric  # noqa: E402
from cropweed_ros.eval.report import plot_confusion_matrix, plot_learning_curves, save_montage, write_report  # noqa: E402


def _sample() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    gt = np.zeros((24, 32), np.uint8)
    gt[2:12, 2:12], gt[12:22, 18:28] = 1, 2
    pred = gt.copy()
    pred[12:22, 18:28] = 1
    image = np.random.default_rng(0).integers(0, 256, (24, 32, 4), dtype=np.uint8)
    return image, pred, gt


def test_write_report(tmp_path: Path) -> None:
    image, pred, gt = _sample()
    m = ObjectMetric()
    m.update(pred, gt, 1e-3)
    paths = write_report(tmp_path / "rep", {"our": m.result(), "perfect": m.result()},
                         samples=[(image, pred, gt), (image, gt, gt)])
    for key in ("metrics", "table", "confusion_our", "confusion_perfect", "object_confusion_our", "scores",
                "montage"):
        assert paths[key].is_file() and paths[key].stat().st_size > 0, key
    for p in paths.values():
        if p.suffix == ".png":
            assert cv2.imread(str(p)) is not None
    assert json.loads(paths["metrics"].read_text())["our"]["weed"]["recall"] == 0.0
    assert "avg. F1" in paths["table"].read_text()
    single = write_report(tmp_path / "one", m.result())
    assert (tmp_path / "one" / "confusion_matrix.png").is_file() and "montage" not in single


def test_plot_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not fit labels"):
        plot_confusion_matrix(np.zeros((2, 2)), tmp_path / "c.png")
    with pytest.raises(InputError, match="no samples"):
        save_montage([], tmp_path / "m.png")
    image, pred, gt = _sample()
    with pytest.raises(InputError, match="shapes differ"):
        save_montage([(image, pred[:10], gt)], tmp_path / "m.png")
    with pytest.raises(InputError, match="no results"):
        write_report(tmp_path / "r", {})


def test_learning_curves_draw_intra_row_recall_where_validation_has_it(tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    import matplotlib.pyplot as plt
    seen: list[list[str]] = []
    real_savefig = plt.Figure.savefig

    def spy(fig: plt.Figure, *args: object, **kwargs: object) -> None:
        seen.append([t.get_text() for ax in fig.axes for t in ax.get_legend().get_texts()])
        real_savefig(fig, *args, **kwargs)

    rows_a = [{"step": s, "wall_s": 10.0 * s, "val": {"avg_f1": 0.5, "intra_weed": {"recall": r}}}
              for s, r in ((100, 0.3), (200, None))]
    rows_b = [{"step": 100, "wall_s": 5.0, "val": {"avg_f1": 0.6, "intra_weed": None}}]
    monkeypatch.setattr(plt.Figure, "savefig", spy)
    out = plot_learning_curves({"seq": rows_a, "base": rows_b}, tmp_path / "c.png")
    assert out.is_file() and out.stat().st_size > 0
    assert seen[0][:3] == ["seq: avg F1", "seq: intra-row weed recall", "base: avg F1"]


def test_write_report_writes_one_self_contained_page(tmp_path: Path) -> None:
    import re
    image, pred, gt = _sample()
    m = ObjectMetric()
    m.update(pred, gt, 1e-3)
    paths = write_report(tmp_path / "rep", {"our": m.result()}, samples=[(image, pred, gt)])
    page = paths["html"].read_text()
    assert paths["html"] == tmp_path / "rep" / "report.html"
    assert "<th>avg. F1</th>" in page and "<td>our</td>" in page
    srcs = re.findall(r'src="([^"]+)"', page)
    assert len(srcs) == 4 and all(s.startswith("data:image/png;base64,") for s in srcs)  # montage, scores, 2 confusions
    assert "html" not in write_report(tmp_path / "plain", m.result(), html=False)


def test_montage_legend_lists_only_the_classes_drawn(tmp_path: Path) -> None:
    from matplotlib.figure import Figure

    from cropweed_ros.eval.report import class_legend
    fig = Figure()
    soil_and_crop = np.zeros((4, 4), np.uint8)
    soil_and_crop[0, 0] = 1
    class_legend(fig, present=[soil_and_crop])
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["soil", "crop"]


def test_adapt_page_shows_before_and_after(tmp_path: Path) -> None:
    before = {"soil_fp_rate": 0.05, "phantom_weeds_per_frame": 2.0, "row_crop_share": 0.5,
              "off_row_weed_share": float("nan"), "vegetation_recall": 0.9, "frames": 6}
    after = {**before, "soil_fp_rate": 0.001, "phantom_weeds_per_frame": 0.0}
    summary = {"model": "held_out.pt", "from_model": "base.pt", "adaptation": {"steps": 10, "lr": 1e-4},
               "weak_truth": {"drive": {"all": {"frames": "0..5", "before": before, "after": after}}}}
    from cropweed_ros.eval.report import write_adapt_page
    page = write_adapt_page(tmp_path / "rep", summary).read_text()
    assert "before / after" in page and "<td>soil false positives (of soil pixels)</td>" in page
    assert "<td class=\"num\">5.0 %</td><td class=\"num\">0.1 %</td>" in page and "<td>n/a</td>" in page
