"""The report page and its figures: embedded PNGs, escaping, legends of only what is drawn, errors."""
from __future__ import annotations

import base64
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from cropweed_ros.errors import CropweedError, InputError
from cropweed_ros.report import MapTarget, Report, Table, diagnostics_figure, png_data_uri, target_map


def _legend(fig) -> list[str]:  # type: ignore[no-untyped-def]
    legend = fig.axes[0].get_legend()
    return [] if legend is None else [t.get_text() for t in legend.get_texts()]


def test_pictures_are_embedded_pngs_of_their_size(tmp_path: Path) -> None:
    img = np.zeros((7, 9, 3), np.uint8)
    img[..., 0] = 255                                           # red, RGB order
    uri = png_data_uri(img)
    back = cv2.imdecode(np.frombuffer(base64.b64decode(uri.split(",", 1)[1]), np.uint8), cv2.IMREAD_UNCHANGED)
    assert back.shape == (7, 9, 3) and tuple(back[0, 0]) == (0, 0, 255)  # BGR on disk
    page = Report("<b>title</b>").strip("frames", [("f & 1", img)]).table(Table("t", ("a",), (("1 %",),)))
    path = page.write(tmp_path / "r")
    text = path.read_text()
    assert path.name == "report.html" and "&lt;b&gt;title&lt;/b&gt;" in text and "f &amp; 1" in text
    assert re.findall(r'src="([^"]+)"', text) == [uri] and "<td class=\"num\">1 %</td>" in text


@pytest.mark.parametrize("targets, crops, drive, expected", [
    ([MapTarget(1, 0.0, 0.0)], [], [], ["weed target to stamp (1)"]),
    ([MapTarget(1, 0.0, 0.0, True)], [(0.1, 0.0)], [], ["crop (1)", "withheld: near a crop (1)"]),
    ([], [], [(0.0, 0.0), (1.0, 0.0)], ["drive (base_link)"]),
    ([], [], [], []),
])
def test_the_map_legend_lists_only_what_is_drawn(targets, crops, drive, expected) -> None:  # type: ignore[no-untyped-def]
    assert _legend(target_map(targets, crops, drive)) == expected


def test_the_diagnostics_legend_lists_only_what_is_drawn() -> None:
    fig = diagnostics_figure([0.0, 1.0], [5.0, 6.0])
    assert _legend(fig) == ["pipeline per frame [ms]"] and len(fig.axes) == 1   # no rejected panel
    fig = diagnostics_figure([0.0], [5.0], [4.0], [(0.5, "duplicate"), (0.7, "duplicate"), (0.2, "size")])
    assert _legend(fig) == ["pipeline per frame [ms]", "model per frame [ms]"]
    assert [t.get_text() for t in fig.axes[1].get_yticklabels()] == ["duplicate (2)", "size (1)"]


def test_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"report pictures must be \(H, W\[, 3\]\) uint8, got \(2, 2, 4\)"):
        png_data_uri(np.zeros((2, 2, 4), np.uint8))
    with pytest.raises(InputError, match="table 't': row .* has 2 cells, the header 1"):
        Table("t", ("a",), (("1", "2"),))
    with pytest.raises(InputError, match="diagnostics: 2 stamps, 1 pipeline and 0 model latencies"):
        diagnostics_figure([0.0, 1.0], [1.0])
    (tmp_path / "file").write_text("")
    with pytest.raises(CropweedError, match="file: cannot write the report"):
        Report("x").write(tmp_path / "file")
