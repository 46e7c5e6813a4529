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
