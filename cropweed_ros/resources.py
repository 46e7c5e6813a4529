"""Find the files the package installs to ``share/cropweed_ros`` (models, config) wherever it runs.

Searched in order: the ament index share directory (colcon or apt installs), the source tree
(a checkout or an editable install), ``<sys.prefix>/share/cropweed_ros`` (``pip install .``).
"""
from __future__ import annotations

import sys
from pathlib import Path

from .errors import CropweedError

__all__ = ["share_dirs", "find_resource", "PACKAGE"]

PACKAGE = "cropweed_ros"


def share_dirs() -> list[Path]:
    dirs: list[Path] = []
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            dirs.append(Path(get_package_share_directory(PACKAGE)))
        except (PackageNotFoundError, ValueError, LookupError, OSError):
            pass  # OSError: AMENT_PREFIX_PATH unset
    except ImportError:
        pass
    dirs.append(Path(__file__).resolve().parents[1])
    dirs.append(Path(sys.prefix) / "share" / PACKAGE)
    return dirs


def find_resource(subdir: str, name: str, error: type[CropweedError] = CropweedError) -> Path:
    """``<share>/<subdir>/<name>`` from the first share dir that has it; ``error`` lists the places."""
    dirs = [d / subdir for d in share_dirs()]
    for d in dirs:
        if (d / name).is_file():
            return d / name
    raise error(f"{subdir}/{name} not found in: " + ", ".join(str(d) for d in dirs))
