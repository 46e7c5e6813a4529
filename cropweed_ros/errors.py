"""The project's exception types. Each carries the path or value that caused it in its message."""
from __future__ import annotations

__all__ = [
    "CropweedError",
    "ConfigError",
    "ModelLoadError",
    "MetadataMismatchError",
    "InputError",
    "DatasetError",
    "BagError",
]


class CropweedError(Exception):
    """Base class of every error this package raises on purpose."""


class ConfigError(CropweedError):
    """A configuration file or value is invalid (unknown key, wrong type, out of range)."""


class ModelLoadError(CropweedError):
    """A model artifact is missing, corrupt, or not a cropweed_ros artifact."""


class MetadataMismatchError(ModelLoadError):
    """A model artifact is valid but does not fit what the caller asked for."""


class InputError(CropweedError):
    """An input image, camera model or pose cannot be used (wrong encoding, size, NaN, ...)."""


class DatasetError(CropweedError):
    """A dataset file is unreadable or inconsistent; the message names the file."""


class BagError(CropweedError):
    """A bag cannot be read or written; the message names the topic and time where possible."""
