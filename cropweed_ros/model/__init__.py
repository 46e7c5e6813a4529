"""Model layer: preprocessing, the sequential FCN, cached inference, the self-describing artifact."""
from __future__ import annotations

import sys
from pathlib import Path

from ..errors import ModelLoadError

__all__ = ["DEFAULT_MODEL_NAME", "ARRANGEMENT_MODEL_NAME", "models_dirs", "default_model_path"]

DEFAULT_MODEL_NAME = "cropweed_bonn2016_seq.pt"
ARRANGEMENT_MODEL_NAME = "cropweed_arrangement_seq.pt"


def models_dirs() -> list[Path]:
    """Where shipped models are looked for, in order: the ament share dir, the source tree,
    ``<prefix>/share/cropweed_ros/models`` of a pip install."""
    dirs: list[Path] = []
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            dirs.append(Path(get_package_share_directory("cropweed_ros")) / "models")
        except (PackageNotFoundError, ValueError, LookupError, OSError):
            pass
    except ImportError:
        pass
    dirs.append(Path(__file__).resolve().parents[2] / "models")
    dirs.append(Path(sys.prefix) / "share" / "cropweed_ros" / "models")
    return dirs


def default_model_path(name: str = DEFAULT_MODEL_NAME) -> Path:
    """The shipped model ``name``; ModelLoadError listing the places searched when absent."""
    dirs = models_dirs()
    for d in dirs:
        if (d / name).is_file():
            return d / name
    raise ModelLoadError(f"shipped model {name} not found in: " + ", ".join(str(d) for d in dirs))
