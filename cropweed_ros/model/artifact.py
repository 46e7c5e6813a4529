"""A self-describing model artifact: one TorchScript file with its metadata inside.

The file is a TorchScript archive whose ``encode``/``segment``/``forward`` methods take uint8-range
images (preprocessing is part of the graph) and return class probabilities. Its metadata
(``metadata.json`` inside the archive) says what the network expects and where it came from; the
loader checks it and fails with a :class:`~cropweed_ros.errors.ModelLoadError` naming the file.
"""
from __future__ import annotations

import dataclasses
import datetime
import json
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

from .. import __version__
from ..config import from_dict
from ..errors import ConfigError, MetadataMismatchError, ModelLoadError
from ..types import CHANNELS, CLASS_COLOURS, CLASS_NAMES
from .network import NetworkConfig, SequentialFCN
from .retired import drop_retired

__all__ = ["FORMAT", "FORMAT_VERSION", "ModelMetadata", "DeployModule", "channels_for", "export_model",
           "load_artifact", "read_metadata", "blob_model_note"]

FORMAT = "cropweed_ros.model"
FORMAT_VERSION = 1
_META_NAME = "metadata.json"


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


class DeployModule(nn.Module):
    """What the artifact scripts: the network with a softmax on its outputs."""

    def __init__(self, net: SequentialFCN) -> None:
        super().__init__()
        self.net = net

    @torch.jit.export
    def encode(self, x: torch.Tensor) -> list[torch.Tensor]:
        return self.net.encode(x)

    @torch.jit.export
    def segment(self, feats: list[torch.Tensor], past_codes: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.net.segment(feats, past_codes), 1)

    def forward(self, seq: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.net(seq), 1)


def export_model(net: SequentialFCN, meta: ModelMetadata, path: str | Path) -> Path:
    """Script ``net`` (in eval mode, on CPU) and write it with ``meta`` to ``path`` atomically."""
    if dataclasses.asdict(net.cfg) != dataclasses.asdict(meta.network):
        raise MetadataMismatchError("metadata.network does not describe the network being exported")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if not meta.created:
        meta = dataclasses.replace(
            meta, created=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"))
    was_training = net.training
    net = net.eval().cpu()
    tmp = p.with_name(p.name + ".tmp")
    with warnings.catch_warnings():  # TorchScript is deprecated upstream but is what ROS nodes load
        warnings.simplefilter("ignore", DeprecationWarning)
        scripted = torch.jit.script(DeployModule(net))
        torch.jit.save(scripted, str(tmp), _extra_files={_META_NAME: meta.to_json()})
    tmp.replace(p)
    net.train(was_training)
    return p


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


def load_artifact(path: str | Path, device: str | torch.device = "cpu", *,
                  expect_channels: int | None = None,
                  expect_sequential: bool | None = None) -> tuple[torch.jit.ScriptModule, ModelMetadata]:
    """Load an artifact on ``device`` and check it against what the caller will feed it."""
    p = Path(path)
    meta = read_metadata(p)
    if expect_channels is not None and meta.network.in_channels != expect_channels:
        raise MetadataMismatchError(f"{p}: model takes {meta.network.in_channels} channels "
                                    f"{meta.channels}, input has {expect_channels}")
    if expect_sequential is not None and meta.network.sequential != expect_sequential:
        kind = "sequential" if meta.network.sequential else "baseline"
        raise MetadataMismatchError(f"{p}: model is a {kind} model")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            module = torch.jit.load(str(p), map_location=torch.device(device))
    except (RuntimeError, ValueError, OSError) as err:
        raise ModelLoadError(f"{p}: TorchScript graph could not be loaded ({err})") from err
    for name in ("encode", "segment"):
        if not hasattr(module, name):
            raise ModelLoadError(f"{p}: TorchScript module has no '{name}' method")
    module.eval()
    return module, meta
