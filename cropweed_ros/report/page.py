"""The HTML page: sections of text, tables, picture strips and figures, every image a PNG data URI."""
from __future__ import annotations

import base64
import html
import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from ..errors import CropweedError, InputError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["REPORT_NAME", "Report", "Table", "png_data_uri", "figure_data_uri"]

#: the page's file name inside the report folder
REPORT_NAME = "report.html"

_STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; max-width: 1400px; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { font-size: 1.15em; margin-top: 1.6em; }
p.sub { color: #555; margin-top: 0; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }
th { background: #eee; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
.strip { display: flex; flex-wrap: nowrap; overflow-x: auto; gap: 0.6em; padding-bottom: 0.5em; }
.strip figure { margin: 0; flex: 0 0 auto; } .strip img { height: 260px; display: block; }
figure figcaption { font-size: 0.85em; color: #444; padding-top: 0.2em; }
img.fig { max-width: 100%; display: block; } p.note { color: #555; font-size: 0.9em; }
"""


def png_data_uri(rgb: np.ndarray) -> str:
    """An RGB (H, W, 3) or grey (H, W) uint8 image as a ``data:image/png;base64,...`` URI."""
    if rgb.dtype != np.uint8 or rgb.ndim not in (2, 3) or (rgb.ndim == 3 and rgb.shape[2] != 3) or rgb.size == 0:
        raise InputError(f"report pictures must be (H, W[, 3]) uint8, got {rgb.shape} {rgb.dtype}")
    img = rgb if rgb.ndim == 2 else cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", img)
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise InputError(f"cannot encode a {rgb.shape} picture as PNG")
    return "data:image/png;base64," + base64.b64encode(buf.tobytes()).decode("ascii")


def figure_data_uri(fig: Figure, dpi: int = 100) -> str:
    """A matplotlib figure as a PNG data URI."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


@dataclass(frozen=True)
class Table:
    """A table of the page: a header and rows of already formatted cells (units in the header)."""

    title: str
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    note: str = ""

    def __post_init__(self) -> None:
        for row in self.rows:
            if len(row) != len(self.header):
                raise InputError(f"table {self.title!r}: row {row} has {len(row)} cells, the header "
                                 f"{len(self.header)}")


def _is_number(text: str) -> bool:
    head = text.split(" ")[0].replace("%", "").replace("+", "").replace("-", "", 1)
    return head.replace(".", "", 1).isdigit()


class Report:
    """The sections of one page, in the order they are added; :meth:`write` writes it."""

    def __init__(self, title: str, subtitle: str = "") -> None:
        self.title, self.subtitle = title, subtitle
        self._parts: list[str] = []
        self.n_images = 0

    def text(self, heading: str, *paragraphs: str) -> Report:
        self._parts.append(f"<h2>{html.escape(heading)}</h2>"
                           + "".join(f"<p>{html.escape(p)}</p>" for p in paragraphs))
        return self

    def table(self, table: Table) -> Report:
        head = "".join(f"<th>{html.escape(h)}</th>" for h in table.header)
        body = "".join("<tr>" + "".join(
            f"<td class=\"num\">{html.escape(c)}</td>" if _is_number(c) else f"<td>{html.escape(c)}</td>"
            for c in row) + "</tr>" for row in table.rows)
        note = f"<p class=\"note\">{html.escape(table.note)}</p>" if table.note else ""
        self._parts.append(f"<h2>{html.escape(table.title)}</h2><table><thead><tr>{head}</tr></thead>"
                           f"<tbody>{body}</tbody></table>{note}")
        return self

    def strip(self, heading: str, pictures: Sequence[tuple[str, np.ndarray]], note: str = "") -> Report:
        """A horizontal strip of pictures (RGB uint8), each with its caption (the frame id)."""
        if not pictures:
            return self
        figs = "".join(f"<figure><img src=\"{png_data_uri(img)}\" alt=\"{html.escape(cap)}\">"
                       f"<figcaption>{html.escape(cap)}</figcaption></figure>" for cap, img in pictures)
        self.n_images += len(pictures)
        note_html = f"<p class=\"note\">{html.escape(note)}</p>" if note else ""
        self._parts.append(f"<h2>{html.escape(heading)}</h2>{note_html}<div class=\"strip\">{figs}</div>")
        return self

    def picture(self, heading: str, rgb: np.ndarray, caption: str = "") -> Report:
        return self._img(heading, png_data_uri(rgb), caption)

    def png_file(self, heading: str, path: str | Path, caption: str = "") -> Report:
        """A PNG file already written (a plot of the report folder), embedded."""
        try:
            data = Path(path).read_bytes()
        except OSError as err:
            raise CropweedError(f"{path}: cannot read the picture for the report: {err}") from err
        if not data.startswith(b"\x89PNG"):
            raise InputError(f"{path}: not a PNG file")
        return self._img(heading, "data:image/png;base64," + base64.b64encode(data).decode("ascii"), caption)

    def figure(self, heading: str, fig: Figure, caption: str = "") -> Report:
        return self._img(heading, figure_data_uri(fig), caption)

    def _img(self, heading: str, uri: str, caption: str) -> Report:
        cap = f"<figcaption>{html.escape(caption)}</figcaption>" if caption else ""
        self._parts.append(f"<h2>{html.escape(heading)}</h2><figure><img class=\"fig\" src=\"{uri}\" "
                           f"alt=\"{html.escape(heading)}\">{cap}</figure>")
        self.n_images += 1
        return self

    def html(self) -> str:
        sub = f"<p class=\"sub\">{html.escape(self.subtitle)}</p>" if self.subtitle else ""
        return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
                f"<title>{html.escape(self.title)}</title><style>{_STYLE}</style></head>"
                f"<body><h1>{html.escape(self.title)}</h1>{sub}" + "\n".join(self._parts) + "</body></html>\n")

    def write(self, out_dir: str | Path) -> Path:
        """Write ``out_dir/report.html`` (the folder is made); returns its path."""
        out = Path(out_dir)
        try:
            out.mkdir(parents=True, exist_ok=True)
            path = out / REPORT_NAME
            path.write_text(self.html(), encoding="utf-8")
        except OSError as err:
            raise CropweedError(f"{out}: cannot write the report: {err}") from err
        return path
