"""Packaging proof: colcon builds the package; lib/cropweed_ros/segmenter exists, is found through
the ament index like `ros2 run` does, and starts."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("colcon_core")

sys.path.insert(0, str(Path(__file__).parent))
from proc import NodeProcess  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
REPO = Path(__file__).resolve().parents[2]
ENTRY_POINT = "segmenter = cropweed_ros.ros.entry:segmenter_main"
#: what an ament_python build of this package needs from the source tree
SOURCES = ("setup.py", "setup.cfg", "package.xml", "resource", "cropweed_ros", "config", "launch", "models")


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if ENTRY_POINT not in (REPO / "setup.py").read_text():
        pytest.fail(f"setup.py lacks the console_scripts entry point {ENTRY_POINT!r}")
    root = tmp_path_factory.mktemp("colcon")
    src = root / "src" / "cropweed_ros"
    src.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc")
    for name in SOURCES:
        p = REPO / name
        if p.is_dir():
            shutil.copytree(p, src / name, ignore=ignore)
        elif p.exists():
            shutil.copy2(p, src / name)
    out = subprocess.run([sys.executable, "-m", "colcon", "--log-base", str(root / "log"), "build",
                          "--base-paths", str(root / "src"), "--build-base", str(root / "build"),
                          "--install-base", str(root / "install"),
                          "--packages-select", "cropweed_ros"],  # as the README writes it
                         cwd=root, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    return root / "install"


def _env(install: Path, ros_env: dict[str, str]) -> dict[str, str]:
    prefix = install / "cropweed_ros"
    rel = Path(sysconfig.get_path("purelib")).relative_to(sys.prefix)
    env = dict(ros_env)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(prefix), env.get("AMENT_PREFIX_PATH", "")]).rstrip(
        os.pathsep)
    env["PYTHONPATH"] = os.pathsep.join([str(prefix / rel), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def test_installed_layout(colcon_install: Path) -> None:
    prefix = colcon_install / "cropweed_ros"
    exe = prefix / "lib" / "cropweed_ros" / "segmenter"
    assert exe.is_file() and os.access(exe, os.X_OK)
    share = prefix / "share" / "cropweed_ros"
    for rel in ("package.xml", "config/segmenter.yaml", "config/fastdds_shm.xml", "launch/segmenter.launch.py"):
        assert (share / rel).is_file(), rel
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "cropweed_ros").is_file()


def test_segmenter_found_via_ament_and_starts(colcon_install: Path, ros_env, tiny_model: Path,
                                              tmp_path: Path) -> None:
    env = _env(colcon_install, ros_env)
    code = ("from cropweed_ros.ros.launcher import resolve_executable; e = resolve_executable(); "
            "print(e.how); print(e.argv[0])")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    how, path = out.stdout.strip().splitlines()
    assert how == "ament index", out.stderr
    assert Path(path) == colcon_install / "cropweed_ros" / "lib" / "cropweed_ros" / "segmenter"

    helped = subprocess.run([path, "--help"], env=env, capture_output=True, text=True, timeout=60)
    assert helped.returncode == 0 and "usage: segmenter" in helped.stdout, helped.stderr

    from cropweed_ros.ros.launcher import Executable
    node = NodeProcess(Executable((path,), "ament index"), {"model_path": tiny_model}, env,
                       tmp_path / "installed.log")
    try:
        node.wait_ready()
    finally:
        rc = node.stop()
    assert rc == 0, node.output()
    assert "Traceback" not in node.output()
