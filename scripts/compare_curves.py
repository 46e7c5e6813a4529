"""Compare training runs: validation avg F1 against step, from their ``log.csv`` files.

    python scripts/compare_curves.py RUN_A/log.csv:label_a RUN_B/log.csv:label_b --out curves.png

Prints, per window of steps, each run's mean validation avg F1 (the 40-sequence validation set
swings by several points between checks, so windows say more than single checks), and writes
a plot with one line per run and a legend. ``--window`` sets the window in steps (default 500).
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path


def read_curve(path: Path) -> list[tuple[int, float]]:
    """(step, val avg F1) rows of a ``cropweed train`` log.csv (rows without validation skipped)."""
    try:
        with path.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as err:
        raise SystemExit(f"{path}: cannot read ({err.strerror})") from None
    if rows and ("step" not in rows[0] or "val_avg_f1" not in rows[0]):
        raise SystemExit(f"{path}: not a cropweed train log.csv (needs step and val_avg_f1 columns)")
    out = []
    for r in rows:
        v = r["val_avg_f1"]
        if v not in ("", "nan", None):
            out.append((int(r["step"]), float(v)))
    return out


def window_means(curve: list[tuple[int, float]], window: int, last: int) -> list[float | None]:
    res: list[float | None] = []
    for lo in range(0, last, window):
        vals = [f for s, f in curve if lo < s <= lo + window]
        res.append(sum(vals) / len(vals) if vals else None)
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("logs", nargs="+", metavar="LOG[:LABEL]", help="log.csv files, each with an optional label")
    p.add_argument("--out", default=None, help="plot to write (PNG); none without it")
    p.add_argument("--window", type=int, default=500, help="steps per window of the printed table (default 500)")
    p.add_argument("--title", default="validation avg F1 (object-wise)", help="plot title")
    p.add_argument("--ref", action="append", default=[], metavar="F1:LABEL",
                   help="a fixed model's validation avg F1 (0-1) on the same validation set, drawn as a "
                        "horizontal line and printed (repeatable)")
    a = p.parse_args(argv)
    if a.window < 1:
        p.error("--window must be >= 1")
    runs = []
    for spec in a.logs:
        path, _, label = spec.partition(":")
        curve = read_curve(Path(path))
        if not curve:
            raise SystemExit(f"{path}: no validation rows")
        runs.append((label or Path(path).parent.name, curve))
    refs = []
    for spec in a.ref:
        value, _, label = spec.partition(":")
        try:
            refs.append((label or "reference", float(value)))
        except ValueError:
            p.error(f"--ref wants F1:LABEL with F1 in 0-1, got {spec!r}")
    last = max(s for _, c in runs for s, _ in c)
    width = max(len(label) for label, _ in runs)
    heads = [f"{lo + 1}-{lo + a.window}" for lo in range(0, last, a.window)]
    print(f"{'run':<{width}}  " + "  ".join(f"{h:>9}" for h in heads) + "  best (step)")
    for label, curve in runs:
        means = window_means(curve, a.window, last)
        best = max(curve, key=lambda r: r[1])
        cells = "  ".join(f"{m * 100:9.1f}" if m is not None else f"{'-':>9}" for m in means)
        print(f"{label:<{width}}  {cells}  {best[1] * 100:.1f} ({best[0]})")
    for label, value in refs:
        print(f"{label}: {value * 100:.1f} (a fixed model, same validation set)")
    print("(mean validation avg F1 in % per window of steps; '-': the run had not got there)")
    if a.out:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(8, 4.5))
        for label, curve in runs:
            ax.plot([s for s, _ in curve], [f * 100 for _, f in curve], marker=".", linewidth=1.2, label=label)
        for i, (label, value) in enumerate(refs):
            ax.axhline(value * 100, color="0.3", linestyle=("--", ":", "-.")[i % 3], linewidth=1.0,
                       label=f"{label} ({value * 100:.1f})")
        ax.set_xlabel("training step")
        ax.set_ylabel("validation avg F1 [%]")
        ax.set_title(a.title)
        ax.set_ylim(0, 100)
        ax.set_xlim(0, math.ceil(last / 500) * 500)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right")
        fig.tight_layout()
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(a.out, dpi=110)
        print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
