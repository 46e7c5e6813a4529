"""The HTML reports in a real headless browser: every image loads, no console error."""
from __future__ import annotations

from pathlib import Path

import numpy as np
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
