"""entry.resolve_params_files: relative params files found in the package share directories."""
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
