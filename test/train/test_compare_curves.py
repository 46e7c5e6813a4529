"""scripts/compare_curves.py: window means of validation avg F1 from log.csv files, and a plot."""
from __future__ import annotations

from pathlib import Path
from types import ModuleType

import pytest
from script_loader import load_script


def _load() -> ModuleType:
    return load_script("compare_curves")


def _log(path: Path, rows: list[tuple[int, str]]) -> Path:
    path.write_text("epoch,step,loss,lr,val_avg_f1,val_pixel_iou,seconds,wall_s,steps_per_s\n"
                    + "".join(f"1,{s},0.1,0.001,{f},0.5,1,1,1\n" for s, f in rows))
    return path


def test_window_means_table_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mod = _load()
    a = _log(tmp_path / "a.csv", [(100, "0.2"), (200, "0.4"), (300, "0.6"), (400, "0.8")])
    b = _log(tmp_path / "b.csv", [(100, "0.5"), (200, ""), (300, "0.7")])  # a row without validation
    out = tmp_path / "c.png"
    assert mod.main([f"{a}:first", f"{b}:second", "--window", "200", "--out", str(out),
                     "--ref", "0.84:shipped"]) == 0
    text = capsys.readouterr().out
    assert "shipped: 84.0 (a fixed model, same validation set)" in text
    first = next(line for line in text.splitlines() if line.startswith("first"))
    second = next(line for line in text.splitlines() if line.startswith("second"))
    assert first.split()[1:3] == ["30.0", "70.0"] and first.endswith("80.0 (400)")
    assert second.split()[1:3] == ["50.0", "70.0"]
    assert out.is_file() and out.stat().st_size > 1000


def test_bad_logs_are_one_line_errors(tmp_path: Path) -> None:
    mod = _load()
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(SystemExit, match="not a cropweed train log"):
        mod.main([str(bad)])
    with pytest.raises(SystemExit, match="cannot read"):
        mod.main([str(tmp_path / "missing.csv")])
