"""``cropweed process`` across processes: a real two-rank torchrun, and a failing bag among --jobs workers."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from cropweed_ros.bags.rosbag_io import TYPESTORE, write_bag
from cropweed_ros.cli import main
from cropweed_ros.types import CameraModel, Frame, Pose2D

CAMERA = CameraModel(128, 96, 106.25, 106.25, 63.5, 47.5)
N = 4
BAGS = ("b1", "b2", "b3")




def _bag(path: Path, seed: int) -> Path:
    rng = np.random.default_rng(seed)
    frames = [Frame(rng.integers(0, 256, (96, 128, 4), dtype=np.uint8), 100.0 + i / 2, CAMERA)
              for i in range(N)]
    odometry = [Pose2D(99.9 + 0.1 * k, 0.04 * k, 0.0, 0.0, vx=0.4) for k in range(N * 5 + 2)]
    write_bag(path, frames, odometry)
    return path


def _mask_count(bag: Path) -> int:
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        return sum(c.msgcount for c in reader.connections if c.topic == "/segmenter/label_mask")


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("RANK", "WORLD_SIZE", "LOCAL_RANK")}
    env.update(OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    return env


def test_python_m_cli_works() -> None:
    res = subprocess.run([sys.executable, "-m", "cropweed_ros.cli", "--version"], capture_output=True,
                         text=True, env=_env(), timeout=60, check=False)
    assert res.returncode == 0 and res.stdout.startswith("cropweed_ros "), res.stderr


@pytest.mark.slow
def test_torchrun_two_ranks_process_every_bag_once(tmp_path: Path, model: Path) -> None:
    bags = [_bag(tmp_path / name, seed) for seed, name in enumerate(BAGS)]
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
           "-m", "cropweed_ros.cli", "process", *map(str, bags), "--out", str(out), "--model", str(model),
           "--no-progress", "--no-eval", "--json", str(tmp_path / "report.json")]
    res = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=tmp_path, timeout=240,
                         check=False)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-4000:]
    per_rank = {}
    for rank in (0, 1):
        doc = json.loads((tmp_path / f"report.rank{rank}.json").read_text())
        per_rank[rank] = [Path(r["bag"]).name for r in doc["reports"]]
        assert all(r["frames"] == N for r in doc["reports"])
    assert per_rank == {0: ["b1", "b3"], 1: ["b2"]}  # bags[RANK::WORLD_SIZE]
    assert not (tmp_path / "report.json").exists()
    assert sorted(p.name for p in out.iterdir()) == list(BAGS)  # no temp folders left either
    assert all(_mask_count(out / name) == N for name in BAGS)
    summaries = re.findall(rf"^(b\d): {N} frames ", res.stdout, flags=re.MULTILINE)
    assert sorted(summaries) == list(BAGS)  # one summary line per bag


@pytest.mark.slow
def test_failing_bag_among_jobs_fails_cleanly(tmp_path: Path, model: Path,
                                              capsys: pytest.CaptureFixture) -> None:
    src = tmp_path / "bags"
    for seed, name in enumerate(BAGS):
        _bag(src / name, seed)
    (mcap,) = (src / "b2").glob("*.mcap")
    with mcap.open("r+b") as fh:
        fh.truncate(mcap.stat().st_size // 2)
    out = tmp_path / "out"
    assert main(["process", str(src), "--out", str(out), "--model", str(model), "--no-progress",
                 "--jobs", "2"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("cropweed process: error: ") and "b2: cannot open bag" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bags"]  # no OUT, no staging folder
