"""entry: relative params files found in the package share directories; SIGINT while stopping."""
from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from cropweed_ros.errors import ConfigError  # noqa: E402
from cropweed_ros.resources import share_dirs  # noqa: E402
from cropweed_ros.ros.entry import resolve_params_files  # noqa: E402

pytestmark = pytest.mark.ros


def test_relative_params_file(tmp_path: Path) -> None:
    argv = ["segmenter", "--ros-args", "--params-file", "config/segmenter.yaml", "-p", "threads:=1"]
    out, notes = resolve_params_files(argv, cwd=tmp_path)
    found = Path(out[3])
    assert found.is_absolute() and found.is_file() and found.parent.parent in share_dirs()
    assert out[:3] == argv[:3] and out[4:] == argv[4:] and len(notes) == 1

    (tmp_path / "config").mkdir()
    own = tmp_path / "config" / "segmenter.yaml"
    own.write_text("{}\n")
    out, notes = resolve_params_files(argv, cwd=tmp_path)  # the working directory's file wins
    assert out[3] == str(own) and notes == []


def test_outside_ros_args_and_missing(tmp_path: Path) -> None:
    argv = ["segmenter", "--params-file", "x.yaml"]  # not a ROS argument: left alone
    assert resolve_params_files(argv, cwd=tmp_path) == (argv, [])
    with pytest.raises(ConfigError, match=r"params file 'x\.yaml' not found \(looked in: .*x\.yaml"):
        resolve_params_files(["segmenter", "--ros-args", "--params-file", "x.yaml"], cwd=tmp_path)
    with pytest.raises(ConfigError, match="needs a file"):
        resolve_params_files(["segmenter", "--ros-args", "--params-file"], cwd=tmp_path)


def test_only_the_first_sigint_interrupts() -> None:
    """A second SIGINT while the node stops is ignored wherever it lands (it used to come in the
    spin's ``finally`` before the clean-up ignored SIGINT: exit -2 with a traceback)."""
    import os
    import signal

    from cropweed_ros.ros.entry import _interrupt_once
    before = signal.getsignal(signal.SIGINT)
    try:
        _interrupt_once()
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)  # os.kill runs the handler before it returns
        for _ in range(3):  # later ones are swallowed by the handler itself
            os.kill(os.getpid(), signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, before)


# --- the parameters checked before torch is imported ------------------------------------------------

from cropweed_ros.ros.entry import given_parameters, precheck_parameters  # noqa: E402
from cropweed_ros.ros.params import SegmenterParams, validate_value  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def _check(argv: list[str]) -> None:
    values = given_parameters(resolve_params_files(argv, cwd=REPO)[0], "segmenter")
    assert values is not None
    precheck_parameters(values, "segmenter", SegmenterParams(), validate_value)


@pytest.mark.parametrize(("args", "match"), [
    (["-p", "polcy:=lockstep"], r"unknown parameter polcy \(did you mean policy\?\)$"),
    (["-p", "zzz:=1"], r"unknown parameter zzz; segmenter has: .*use_sim_time"),
    (["-p", "camera_height:=abc"], r"camera_height: expected float, got 'abc'"),
    (["-p", "camera_height:=20.0"], r"camera_height: 20.0 outside \[0.05, 10.0\]"),
    (["-p", "threads:=2.5"], r"threads: expected int, got 2.5"),
    (["-p", "policy:=fast"], r"policy: 'fast' is not one of"),
    (["-p", "use_sim_time:=3"], r"use_sim_time: expected bool"),
    (["-p", "segmenter:camera_heigth:=1.0"], r"unknown parameter camera_heigth \(did you mean camera_height\?\)"),
])
def test_precheck_rejects(args: list[str], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        _check(["segmenter", "--ros-args", *args])


def test_precheck_reads_params_files(tmp_path: Path) -> None:
    _check(["segmenter", "--ros-args", "--params-file", "config/segmenter.yaml", "-p", "camera_height:=1",
            "-p", "use_sim_time:=true", "-p", "stamper:whatever:=1", "-p", "qos_overrides./odom.depth:=3"])
    bad = tmp_path / "p.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    odom_wiat: 2.0\nstamper:\n  ros__parameters:\n    x: 1\n")
    with pytest.raises(ConfigError, match=r"odom_wiat \(did you mean odom_wait\?\)"):
        _check(["segmenter", "--ros-args", "--params-file", str(bad)])
    # a renamed node: its own section may differ; the node's checks decide
    assert given_parameters(["s", "--ros-args", "-r", "__node:=other", "-p", "x:=1"], "segmenter") is None


@pytest.mark.parametrize("args", [["-p", "polcy:=lockstep"], ["-p", "camera_height:=-1.0"],
                                  ["-p", "model_path:=/nonexistent/model.pt"]])
def test_rejected_before_torch(args: list[str]) -> None:
    """One fatal line, status 1, and torch never imported (it takes seconds)."""
    import os
    import subprocess
    import sys
    import time
    env = dict(os.environ, PYTHONPATH=str(REPO))
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-X", "importtime", "-m", "cropweed_ros.ros.entry", "--ros-args", *args],
                         env=env, capture_output=True, text=True, timeout=60, cwd=REPO)
    seconds = time.monotonic() - t0
    fatal = [line for line in out.stderr.splitlines() if not line.startswith("import time:")]
    assert out.returncode == 1 and len(fatal) == 1 and fatal[0].startswith("segmenter: fatal: "), out.stderr[-2000:]
    imported = {line.split("|")[-1].strip() for line in out.stderr.splitlines() if line.startswith("import time:")}
    assert "torch" not in imported and "cropweed_ros.ros.node" not in imported
    assert seconds < 15  # about 1 s; generous for a loaded CI machine
