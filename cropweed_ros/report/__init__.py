"""One self-contained HTML page of a run: pictures, tables and figures embedded as data URIs.

:class:`Report` collects sections and writes ``report.html`` (no external file, no network); the
figures (:mod:`.figures`) draw the weed targets on the odometry-frame map and the diagnostics over
time. ``cropweed segment``, ``evaluate``, ``adapt`` and ``process`` write it with ``--report DIR``.
"""
from __future__ import annotations

from .figures import MapTarget, diagnostics_figure, target_map
from .page import REPORT_NAME, Report, Table, png_data_uri

__all__ = ["REPORT_NAME", "MapTarget", "Report", "Table", "diagnostics_figure", "png_data_uri", "target_map"]
