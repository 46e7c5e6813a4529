"""The HTML reports in a real headless browser: every image loads, no console error."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from report_browser import check_page

from cropweed_ros.report import MapTarget, Report, Table, diagnostics_figure, target_map


def _clean(result: dict) -> None:  # type: ignore[type-arg]
    assert result["images"] > 0
    assert not result["broken"], f"images that did not load: {result['broken']}"
    assert all(w > 0 for w in result["widths"])
    assert not result["errors"] and not result["console"], (result["errors"], result["console"])


def test_a_page_of_every_section_kind_loads_cleanly(tmp_path: Path) -> None:
    page = Report("every section", "a subtitle & <escaped>")
    rng = np.random.default_rng(0)
    page.strip("frames", [(f"{i:05d}", rng.integers(0, 255, (30, 40, 3), dtype=np.uint8)) for i in range(3)])
    page.figure("map", target_map([MapTarget(1, 0.1, 0.0), MapTarget(2, 0.2, 0.05, withheld=True)],
                                  [(0.15, 0.0)], [(0.0, 0.0), (0.3, 0.0)]))
    page.figure("diagnostics", diagnostics_figure([0.0, 0.1, 0.2], [10.0, 12.0, 11.0], [8.0, 9.0, 9.5],
                                                  [(0.15, "duplicate")]))
    page.table(Table("numbers", ("what", "value"), (("frames", "3"), ("weed", "1.5 %"))))
    page.picture("one picture", rng.integers(0, 255, (20, 20), dtype=np.uint8))
    result = check_page(page.write(tmp_path / "rep"), tmp_path / "browser")
    _clean(result)
    assert result["images"] == 6


def test_the_check_sees_a_broken_image_and_a_console_error(tmp_path: Path) -> None:
    """The harness itself: a page with a broken data URI and a script error fails the check."""
    page = tmp_path / "bad.html"
    page.write_text('<!DOCTYPE html><html><head><title>bad</title></head><body>'
                    '<img alt="broken" src="data:image/png;base64,AAAA">'
                    '<script>console.error("boom")</script></body></html>')
    result = check_page(page, tmp_path / "browser")
    assert result["broken"] == ["broken"]
    assert any("boom" in e for e in result["errors"])


def test_the_segment_report_of_the_shipped_sample_loads_cleanly(tmp_path: Path) -> None:
    from cropweed_ros.cli import main
    assert main(["segment", "sample:bonirob", "--out", str(tmp_path / "seg"), "--report", str(tmp_path / "rep"),
                 "--no-progress"]) == 0
    result = check_page(tmp_path / "rep" / "report.html", tmp_path / "browser")
    _clean(result)
    assert result["images"] == 6 + 2   # six overlays, the map, the diagnostics


@pytest.mark.slow
def test_the_evaluate_pages_load_cleanly(tmp_path: Path) -> None:
    """Labelled (write_report), weak truth (write_weak_report, as `cropweed evaluate --report` on the
    shipped sample writes it) and adapt (before / after with the adapted model's samples)."""
    from cropweed_ros.commands.evaluate import evaluate_weak
    from cropweed_ros.eval.metric import ObjectMetric
    from cropweed_ros.eval.report import write_adapt_page, write_report, write_weak_report
    from cropweed_ros.model import default_model_path
    from cropweed_ros.model.inference import ModelRunner

    gt = np.zeros((24, 32), np.uint8)
    gt[2:12, 2:12], gt[12:22, 18:28] = 1, 2
    m = ObjectMetric()
    m.update(gt, gt, 1e-3)
    image = np.random.default_rng(0).integers(0, 256, (24, 32, 4), dtype=np.uint8)
    pages = [write_report(tmp_path / "labelled", {"our": m.result()}, samples=[(image, gt, gt)])["html"]]
    res, samples = evaluate_weak(ModelRunner.from_artifact(default_model_path()), "sample:bonirob", max_frames=2)
    pages.append(write_weak_report(tmp_path / "weak", "default", res, samples)["html"])
    d = res.to_dict()
    summary = {"model": "adapted.pt", "from_model": "base.pt", "adaptation": {"steps": 1},
               "weak_truth": {"sample": {"all": {"frames": "0..1", "before": d, "after": d}}}}
    pages.append(write_adapt_page(tmp_path / "adapt", summary, {"sample": (res, samples)}))
    for k, page in enumerate(pages):
        _clean(check_page(page, tmp_path / f"browser{k}"))


@pytest.mark.slow
def test_the_process_page_loads_cleanly(tmp_path: Path) -> None:
    import torch

    from cropweed_ros.bags.rosbag_io import write_bag
    from cropweed_ros.cli import main
    from cropweed_ros.model.artifact import ModelMetadata, export_model
    from cropweed_ros.model.network import NetworkConfig, SequentialFCN
    from cropweed_ros.sim.config import preset
    from cropweed_ros.sim.simulator import Simulator
    torch.manual_seed(0)
    cfg = NetworkConfig(encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2, seq_len=3)
    model = export_model(SequentialFCN(cfg), ModelMetadata(network=cfg, input_width=64, input_height=48,
                                                           ground_resolution_m=0.008), tmp_path / "tiny.pt")
    sim = Simulator(preset("bonn2016", "realistic").with_overrides(**{"camera.width": 160, "camera.height": 120}),
                    seed=5)
    write_bag(tmp_path / "drive", list(sim.frames(4)), sim.odometry(sim.stamp(3) + 0.5))
    assert main(["process", str(tmp_path / "drive"), "--out", str(tmp_path / "out"), "--model", str(model),
                 "--report", str(tmp_path / "rep"), "--no-progress"]) == 0
    _clean(check_page(tmp_path / "rep" / "report.html", tmp_path / "browser"))
