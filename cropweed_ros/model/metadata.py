"""An artifact's metadata, read without torch: what the network expects and where it came from.

The TorchScript archive is a zip file with ``<name>/extra/metadata.json`` inside; reading that
needs only :mod:`zipfile`, so ``cropweed info`` and the node's start-up checks answer before torch
is imported (:mod:`.artifact` writes and loads the graph itself).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import __version__
from ..config import from_dict
from ..errors import ConfigError, ModelLoadError
from ..types import CHANNELS, CLASS_COLOURS, CLASS_NAMES
from .netconfig import NetworkConfig
from .retired import drop_retired

__all__ = ["FORMAT", "FORMAT_VERSION", "META_NAME", "ModelMetadata", "channels_for", "read_metadata",
           "blob_model_note", "file_sha256", "model_ref"]

FORMAT = "cropweed_ros.model"
FORMAT_VERSION = 1
META_NAME = "metadata.json"
_META_NAME = META_NAME


def channels_for(in_channels: int) -> tuple[str, ...]:
    """Channel names of an ``in_channels`` input: 4 R, G, B, NIR; 3 R, G, B; 1 NIR (the mono
    NIR topic's channel)."""
    names = {4: CHANNELS, 3: CHANNELS[:3], 1: CHANNELS[3:]}
    if in_channels not in names:
        raise ConfigError(f"no channel names for in_channels {in_channels} (known: 1, 3, 4)")
    return names[in_channels]


@dataclass(frozen=True)
class ModelMetadata:
    """Everything a user of the artifact needs to feed it correctly and to trust its output.

    ``channels`` defaults to the names for ``network.in_channels`` (:func:`channels_for`)."""

    network: NetworkConfig
    input_width: int
    input_height: int
    ground_resolution_m: float  # metres per pixel at input_width x input_height
    classes: tuple[str, ...] = CLASS_NAMES
    class_colours: tuple[tuple[int, int, int], ...] = CLASS_COLOURS
    channels: tuple[str, ...] = ()  # empty: channels_for(network.in_channels)
    preprocessing: str = ("per image and channel: 5x5 Gaussian blur (sigma 1), standardise by own "
                          "mean/std, clamp(z / clip_sigma, -1, 1); inside the graph, input is uint8-range")
    training: dict[str, Any] = field(default_factory=dict)
    package_version: str = __version__
    created: str = ""
    format: str = FORMAT
    format_version: int = FORMAT_VERSION

    def __post_init__(self) -> None:
        stride = self.network.stride
        if self.input_width % stride or self.input_height % stride or self.input_width <= 0:
            raise ConfigError(f"input size {self.input_width}x{self.input_height} must be positive "
                              f"multiples of {stride}")
        if not self.ground_resolution_m > 0:
            raise ConfigError(f"ground_resolution_m must be > 0, got {self.ground_resolution_m}")
        if not self.channels:
            object.__setattr__(self, "channels", channels_for(self.network.in_channels))
        if len(self.channels) != self.network.in_channels:
            raise ConfigError(f"channels {self.channels} do not match in_channels {self.network.in_channels}")
        if len(self.classes) != self.network.num_classes or len(self.class_colours) != len(self.classes):
            raise ConfigError(f"classes {self.classes} / colours do not match num_classes "
                              f"{self.network.num_classes}")

    @property
    def sequence_length(self) -> int:
        return self.network.seq_len if self.network.sequential else 1

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=2, sort_keys=True)

    @staticmethod
    def from_json(text: str, where: str = "metadata") -> ModelMetadata:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise ConfigError(f"{where}: not JSON: {err}") from err
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: expected an object")
        if data.get("format") != FORMAT:
            raise ConfigError(f"{where}: format is {data.get('format')!r}, expected {FORMAT!r}")
        if data.get("format_version") != FORMAT_VERSION:
            raise ConfigError(f"{where}: format_version {data.get('format_version')!r} is not supported "
                              f"(this is cropweed_ros {__version__}, format {FORMAT_VERSION})")
        if isinstance(data.get("network"), dict):  # written by a version with options since retired
            data["network"] = drop_retired(data["network"], "network", where)
        return from_dict(ModelMetadata, data, where)


def blob_model_note(meta: ModelMetadata) -> str | None:
    """A warning for a model trained on the simulator's arrangement-only data (binary blobs in every
    channel): on camera images its labels mean nothing. None for any other model."""
    data = meta.training.get("data") if isinstance(meta.training, dict) else None
    if not (isinstance(data, dict) and data.get("mode") == "arrangement"):
        return None
    return ("this model was trained on arrangement-only data (binary blobs, the same mask in every channel; "
            "paper Table VI), not on camera images: its labels on RGB+NIR images mean nothing. For a field, "
            "use the shipped default (cropweed_bonirob_seq.pt) or a model trained on realistic data")


def read_metadata(path: str | Path) -> ModelMetadata:
    """Read and validate only the metadata of an artifact (cheap: no graph is loaded)."""
    p = Path(path)
    if not p.is_file():
        raise ModelLoadError(f"{p}: no such model file")
    try:
        with zipfile.ZipFile(p) as zf:
            names = [n for n in zf.namelist() if n.endswith("/extra/" + _META_NAME)]
            if not names:
                raise ModelLoadError(f"{p}: not a cropweed_ros model (no {_META_NAME} inside)")
            text = zf.read(names[0]).decode("utf-8")
    except (zipfile.BadZipFile, OSError) as err:
        raise ModelLoadError(f"{p}: not a TorchScript archive or corrupt ({err})") from err
    try:
        return ModelMetadata.from_json(text, f"{p}:{_META_NAME}")
    except ConfigError as err:
        raise ModelLoadError(f"{p}: invalid metadata: {err}") from err


#: hex digits of a model's sha256 shown and recorded (collisions among one user's models: none)
SHORT_HASH = 12


def file_sha256(path: str | Path, short: bool = True) -> str:
    """The sha256 of the artifact file (its first SHORT_HASH hex digits when ``short``): what
    names a model for good, where a path may later hold another file."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:SHORT_HASH] if short else h.hexdigest()


def model_ref(path: str | Path) -> dict[str, str]:
    """How a training or an adaptation records the model it started from: the file's name and its
    short sha256, never its path (a path changes meaning when the file is replaced or moved)."""
    return {"name": Path(path).name, "sha256": file_sha256(path)}
