"""Locations of the sample data shipped inside the package."""
from __future__ import annotations

from pathlib import Path

from ..errors import DatasetError

__all__ = ["bonirob_sample_dir"]


def bonirob_sample_dir() -> Path:
    """The shipped half-resolution BoniRob raw chunk (6 real frames, 648x483, CC BY-SA 4.0)."""
    path = Path(__file__).resolve().parents[1] / "samples" / "bonirob"
    if not (path / "camera").is_dir():
        raise DatasetError(f"{path}: shipped BoniRob sample is missing (check package_data)")
    return path
