"""A self-describing model artifact: one TorchScript file with its metadata inside.

The file is a TorchScript archive whose ``encode``/``segment``/``forward`` methods take uint8-range
images (preprocessing is part of the graph) and return class probabilities. Its metadata
(``metadata.json`` inside the archive) says what the network expects and where it came from; the
loader checks it and fails with a :class:`~cropweed_ros.errors.ModelLoadError` naming the file.
The metadata itself lives in :mod:`.metadata` (read without torch) and is re-exported here.
"""
from __future__ import annotations

import dataclasses
import datetime
import warnings
from pathlib import Path

import torch
from torch import nn

from ..errors import MetadataMismatchError, ModelLoadError
from .metadata import (
    FORMAT,
    FORMAT_VERSION,
    META_NAME,
    ModelMetadata,
    blob_model_note,
    channels_for,
    file_sha256,
    model_ref,
    read_metadata,
)
from .network import SequentialFCN

__all__ = ["FORMAT", "FORMAT_VERSION", "ModelMetadata", "DeployModule", "channels_for", "export_model",
           "load_artifact", "read_metadata", "blob_model_note", "file_sha256", "model_ref"]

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
        torch.jit.save(scripted, str(tmp), _extra_files={META_NAME: meta.to_json()})
    tmp.replace(p)
    net.train(was_training)
    return p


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
