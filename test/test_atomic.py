"""Atomic outputs: OUT appears complete or not at all; a killed run's staging folder is removed by the
next run for the same OUT; an interrupted `cropweed simulate` leaves no complete-looking bag."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from cropweed_ros.atomic import clean_stale, staged_output, staging_dir
from cropweed_ros.cli import main
from cropweed_ros.errors import CropweedError


def _dead_pid() -> int:
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True)
    return int(proc.stdout)


def test_staged_output(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with staged_output(out) as tmp:
        assert tmp.parent == staging_dir(out) and not out.exists()
        tmp.mkdir()
        (tmp / "a").write_text("x")
    assert (out / "a").read_text() == "x" and not staging_dir(out).exists()
    with pytest.raises(CropweedError, match="exists already"):
        with staged_output(out):
            pass
    out2 = tmp_path / "out2"
    with pytest.raises(KeyboardInterrupt):
        with staged_output(out2) as tmp:
            tmp.mkdir()
            raise KeyboardInterrupt
    assert not out2.exists() and not staging_dir(out2).exists()


def test_a_killed_runs_staging_folder_is_cleaned(tmp_path: Path) -> None:
    out = tmp_path / "bag"
    dead = staging_dir(out, _dead_pid())
    (dead / "bag").mkdir(parents=True)
    alive = staging_dir(out, 1)  # init always runs: its folder stays
    alive.mkdir()
    assert clean_stale(out, quiet=True) == [dead]
    assert not dead.exists() and alive.exists()


def test_interrupted_simulate_leaves_no_bag(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture) -> None:
    from cropweed_ros.sim.simulator import Simulator
    real = Simulator.frames

    def frames(self, n):  # type: ignore[no-untyped-def]
        for i, f in enumerate(real(self, n)):
            if i == 2:
                raise KeyboardInterrupt
            yield f

    monkeypatch.setattr(Simulator, "frames", frames)
    out = tmp_path / "drive"
    args = ["simulate", "--frames", "5", "--width", "64", "--height", "48", "--out", str(out), "--no-progress"]
    assert main([*args, "--format", "mcap"]) == 130
    assert not out.exists() and list(tmp_path.iterdir()) == []
    assert main(args) == 130  # a dataset folder too
    assert not out.exists() and list(tmp_path.iterdir()) == []
