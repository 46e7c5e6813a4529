"""The report's figures: the weed targets on the odometry-frame map, the diagnostics over time.

Legends list only what is drawn. matplotlib is imported lazily and used through
``matplotlib.figure.Figure`` (no pyplot, no global backend).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["MapTarget", "target_map", "diagnostics_figure"]

#: colours of the map (matplotlib RGB), as in the overlays: crops green, weeds red, withheld magenta
_CROP, _WEED, _WITHHELD, _DRIVE = (0.0, 0.6, 0.0), (0.85, 0.0, 0.0), (0.8, 0.0, 0.8), (0.55, 0.55, 0.55)


@dataclass(frozen=True)
class MapTarget:
    """A weed on the map: tracker id, position (m) in the map's frame, withheld (near a crop)."""

    id: int
    x: float
    y: float
    withheld: bool = False


def _figure(**kwargs: object) -> Figure:
    try:
        from matplotlib.figure import Figure
    except ImportError as err:  # pragma: no cover - matplotlib is a dependency
        raise InputError("reports need matplotlib (pip install matplotlib)") from err
    return Figure(**kwargs)  # type: ignore[arg-type]


def target_map(targets: Sequence[MapTarget], crops: Sequence[tuple[float, float]] = (),
               drive: Sequence[tuple[float, float]] = (), *, frame: str = "odom") -> Figure:
    """Weeds (targets to stamp, withheld ones), crops and the robot's path, x/y in metres in ``frame``."""
    fig = _figure(figsize=(7.5, 5.0))
    ax = fig.add_subplot()
    if drive:
        d = np.asarray(drive, dtype=np.float64)
        ax.plot(d[:, 0], d[:, 1], "-", color=_DRIVE, linewidth=1.5, label="drive (base_link)")
        ax.plot(d[:1, 0], d[:1, 1], "o", color=_DRIVE, markersize=5)
    if crops:
        c = np.asarray(crops, dtype=np.float64)
        ax.scatter(c[:, 0], c[:, 1], s=36, color=_CROP, marker="o", label=f"crop ({len(c)})")
    for withheld, colour, name in ((False, _WEED, "weed target to stamp"), (True, _WITHHELD, "withheld: near a crop")):
        pts = [t for t in targets if t.withheld == withheld]
        if not pts:
            continue
        ax.scatter([t.x for t in pts], [t.y for t in pts], s=44, color=colour, marker="x",
                   label=f"{name} ({len(pts)})")
        if len(targets) <= 40:
            for t in pts:
                ax.annotate(str(t.id), (t.x, t.y), textcoords="offset points", xytext=(4, 3), fontsize=7,
                            color=colour)
    ax.set_xlabel(f"x [m] ({frame})")
    ax.set_ylabel(f"y [m] ({frame})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    if not (drive or crops or targets):
        ax.text(0.5, 0.5, "nothing to draw: no pose, no crop, no weed", ha="center", va="center",
                transform=ax.transAxes, color="#555")
    ax.set_title(f"crops and weeds along the drive ({frame} frame)")
    return fig


def diagnostics_figure(stamps: Sequence[float], total_ms: Sequence[float], model_ms: Sequence[float] = (),
                       rejected: Sequence[tuple[float, str]] = ()) -> Figure:
    """Per-frame latency (pipeline and model, ms) against time since the first stamp (s) and, in a
    panel below when there are any, the rejected input messages by kind at their stamps."""
    if len(total_ms) != len(stamps) or (model_ms and len(model_ms) != len(stamps)):
        raise InputError(f"diagnostics: {len(stamps)} stamps, {len(total_ms)} pipeline and {len(model_ms)} "
                         "model latencies")
    all_t = [*stamps, *(s for s, _ in rejected)]
    t0 = min(all_t) if all_t else 0.0
    reasons = sorted({r for _, r in rejected})
    fig = _figure(figsize=(9.0, 3.4 + (0.3 * len(reasons) + 0.6 if reasons else 0.0)))
    if reasons:
        ax, ax_rej = fig.subplots(2, 1, sharex=True, height_ratios=[3.0, 0.35 * len(reasons) + 0.5])
    else:
        ax, ax_rej = fig.add_subplot(), None
    order = sorted(range(len(stamps)), key=lambda i: stamps[i])  # a restart (time back) stays in place
    t = np.asarray([stamps[i] for i in order], dtype=np.float64) - t0
    if len(t):
        ax.plot(t, [total_ms[i] for i in order], ".-", color="C0", label="pipeline per frame [ms]")
        if model_ms:
            ax.plot(t, [model_ms[i] for i in order], ".--", color="C1", label="model per frame [ms]")
    ax.set_ylabel("latency [ms]")
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.set_title("diagnostics over time")
    bottom = ax
    if ax_rej is not None:
        for k, reason in enumerate(reasons):
            ts = [s - t0 for s, r in rejected if r == reason]
            ax_rej.plot(ts, [k] * len(ts), "|", markersize=10, markeredgewidth=2, color="C3")
        ax_rej.set_yticks(range(len(reasons)), [f"{r} ({sum(1 for _, x in rejected if x == r)})" for r in reasons],
                          fontsize=7)
        ax_rej.set_ylim(-0.7, len(reasons) - 0.3)
        ax_rej.set_ylabel("rejected", fontsize=8)
        ax_rej.grid(alpha=0.3, axis="x")
        bottom = ax_rej
    bottom.set_xlabel("time since the first stamp [s] (message stamps)")
    return fig
