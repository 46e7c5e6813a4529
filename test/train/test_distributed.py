"""DDP: two CPU processes (gloo) under torchrun train a tiny model; only rank 0 writes."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from cropweed_ros.config import to_dict


@pytest.mark.slow
def test_two_process_gloo_training(tmp_path: Path, tiny_config) -> None:  # type: ignore[no-untyped-def]
    cfg = tiny_config(epochs=1, steps_per_epoch=2, device="cpu")
    cfg_path = tmp_path / "tiny.yaml"
    cfg_path.write_text(yaml.safe_dump(to_dict(cfg)))
    out = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MASTER_ADDR": "127.0.0.1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "--master-addr", "127.0.0.1",
           "--master-port", str(29500 + os.getpid() % 1000), "-m", "cropweed_ros.commands.train",
           "--config", str(cfg_path), "--out", str(out), "--no-progress"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert (out / "model.pt").is_file() and (out / "last.ckpt").is_file()
    from cropweed_ros.model.artifact import read_metadata
    meta = read_metadata(out / "model.pt")
    assert meta.training["world_size"] == 2 and meta.training["total_steps"] == 2
    # rank 0 alone printed the summary and wrote files; both ranks ran their steps
    assert proc.stdout.count("wrote") == 1 and "world size 2" in proc.stdout
    assert "rank 0/2: 2 steps done" in proc.stderr and "rank 1/2: 2 steps done" in proc.stderr
