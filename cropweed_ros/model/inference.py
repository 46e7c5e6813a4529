"""Cached, incremental inference: each frame is encoded once; its visual code is kept by the caller.

Start-up policy (fewer than S-1 earlier codes): the missing oldest slots are filled by repeating the
oldest code available, or the current frame's own code when there is none. With no history at all
the result equals full recomputation over a sequence of S copies of the current frame.
"""
from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from ..errors import ConfigError, InputError, ModelLoadError
from ..types import CameraModel
from .artifact import DeployModule, ModelMetadata, load_artifact
from .fused import FusedFCN, fuse_network
from .network import SequentialFCN

__all__ = ["ModelRunner", "StepResult", "InferenceOptions", "BACKENDS", "model_input_size", "configure_threads",
           "tune_allocator", "to_channels_last"]


Backend = Literal["auto", "fused", "script", "eager"]
BACKENDS: tuple[str, ...] = ("auto", "fused", "script", "eager")


@dataclass(frozen=True)
class InferenceOptions:
    """How an artifact is run.

    ``backend``: ``'fused'`` rebuilds the network from the artifact's metadata and weights and runs
    the fused rewrite of :mod:`.fused` (BatchNorm folded, no concatenation copies, 1x1 convs as
    GEMMs): the fastest exact path on the development CPU (``cropweed bench --paths``).
    ``'script'`` runs the TorchScript graph as saved. ``'eager'`` runs the rebuilt eager network,
    which channels_last and autocast (bf16 on CPU, fp16/bf16 on GPU) need. ``'auto'`` (default) is
    ``fused`` for fp32 on the CPU, ``script`` for fp32 on a GPU and ``eager`` otherwise."""

    backend: Backend = "auto"
    precision: Literal["fp32", "bf16", "fp16"] = "fp32"
    channels_last: bool = False

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ConfigError(f"backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}")
        if self.precision not in ("fp32", "bf16", "fp16"):
            raise ConfigError(f"precision must be 'fp32', 'bf16' or 'fp16' (GPU), got {self.precision!r}")
        if self.backend in ("script", "fused") and (self.channels_last or self.precision != "fp32"):
            raise ConfigError(f"backend {self.backend!r} runs fp32 only; channels_last and bf16/fp16 "
                              "need backend 'eager' (or 'auto')")

    def resolved(self, device: str | torch.device) -> InferenceOptions:
        """These options with ``'auto'`` replaced by the concrete backend for ``device``."""
        if self.backend != "auto":
            return self
        if self.precision != "fp32" or self.channels_last:
            backend = "eager"
        else:
            backend = "fused" if torch.device(device).type == "cpu" else "script"
        return InferenceOptions(backend, self.precision, self.channels_last)  # type: ignore[arg-type]

    @property
    def name(self) -> str:
        return f"{self.backend}-{self.precision}" + ("-channels_last" if self.channels_last else "")


def to_channels_last(module: torch.nn.Module) -> torch.nn.Module:
    """NHWC weights for every 2D layer (3D convs keep their layout)."""
    for m in module.modules():
        if isinstance(m, (torch.nn.Conv2d, torch.nn.ConvTranspose2d)):
            m.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    return module


def tune_allocator() -> bool:
    """Keep glibc from returning the large activation buffers to the OS after every frame.

    Same as ``MALLOC_MMAP_THRESHOLD_=1 GiB MALLOC_TRIM_THRESHOLD_=2 GiB``; measured at 512x384:
    cached 545 -> 479 ms, naive 1830 -> 1270 ms (no change at 128x96). False where not glibc.
    """
    try:
        libc = ctypes.CDLL("libc.so.6")
        m_trim_threshold, m_mmap_threshold = -1, -3
        ok_mmap = libc.mallopt(m_mmap_threshold, 1 << 30)
        ok_trim = libc.mallopt(m_trim_threshold, (1 << 31) - 1)
        return bool(ok_mmap) and bool(ok_trim)
    except (OSError, AttributeError):
        return False


def configure_threads(threads: int | None) -> int:
    """Set torch's intra-op threads (None: 1 thread, measured fastest on a busy 2-core machine)
    and tune the allocator (:func:`tune_allocator`)."""
    n = 1 if threads is None or threads <= 0 else int(threads)
    torch.set_num_threads(n)
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    tune_allocator()
    return n


def model_input_size(camera: CameraModel, camera_height: float, meta: ModelMetadata) -> tuple[int, int]:
    """Input size (w, h) at which ``camera`` images have the model's ground resolution.

    Rounded to the network's stride; the residual scale error is below stride/2 pixels.
    """
    res = camera.ground_resolution(camera_height)
    scale = res / meta.ground_resolution_m
    stride = meta.network.stride

    def fit(n: int) -> int:
        return max(stride, int(round(n * scale / stride)) * stride)

    w, h = fit(camera.width), fit(camera.height)
    if not (math.isfinite(scale) and scale > 0):
        raise InputError(f"cannot scale {camera} at height {camera_height} to the model")
    return w, h


@dataclass(frozen=True)
class StepResult:
    """Output of one cached step: class probabilities (C, H, W) and the frame's visual code."""

    probs: np.ndarray
    code: torch.Tensor

    @property
    def labels(self) -> np.ndarray:
        return self.probs.argmax(0).astype(np.uint8)


class ModelRunner:
    """Runs a model artifact (or an eager network with ``encode``/``segment``) frame by frame."""

    def __init__(self, module: torch.nn.Module, meta: ModelMetadata, device: str = "cpu",
                 options: InferenceOptions | None = None) -> None:
        opts = options or InferenceOptions()
        if opts.backend == "auto":  # name what ``module`` is
            kind: Backend = ("fused" if isinstance(module, FusedFCN)
                             else "script" if isinstance(module, torch.jit.ScriptModule) else "eager")
            opts = dataclasses.replace(opts, backend=kind)
        self.options = opts
        self.module: Any = module.eval()
        self.meta = meta
        self.device = torch.device(device)
        self.channels = meta.network.in_channels
        self.seq_len = meta.sequence_length
        self._memory_format = torch.channels_last if self.options.channels_last else torch.contiguous_format
        if self.options.precision == "fp16" and self.device.type != "cuda":
            raise ConfigError("precision fp16 needs a CUDA device; use bf16 on the CPU")
        if self.options.channels_last and isinstance(module, torch.nn.Module) and \
                not isinstance(module, torch.jit.ScriptModule):
            to_channels_last(module)

    @classmethod
    def from_artifact(cls, path: str | Path, device: str = "cpu", expect_channels: int | None = None,
                      options: InferenceOptions | None = None) -> ModelRunner:
        """Load ``path``; except for the script backend the network is rebuilt from the metadata."""
        opts = (options or InferenceOptions()).resolved(device)
        module: torch.nn.Module
        module, meta = load_artifact(path, device, expect_channels=expect_channels)
        if opts.backend in ("eager", "fused"):
            net = SequentialFCN(meta.network)
            wanted = net.state_dict().keys()  # TorchScript also lists non-persistent buffers
            state = {k.removeprefix("net."): v for k, v in module.state_dict().items()
                     if k.removeprefix("net.") in wanted}
            try:
                net.load_state_dict(state, strict=True)
            except RuntimeError as err:
                raise ModelLoadError(f"{path}: weights do not fit the architecture in its metadata: {err}") from err
            net = net.to(device).eval()
            module = fuse_network(net) if opts.backend == "fused" else DeployModule(net)
        runner = cls(module, meta, device, opts)
        runner.warm_up()
        return runner

    def warm_up(self, runs: int = 3) -> None:
        """Run a few steps on a blank input of the model's size: TorchScript's profiling executor
        optimises the graph during its first calls, which would otherwise land on the first frames."""
        blank = np.zeros((self.meta.input_height, self.meta.input_width, self.channels), np.uint8)
        blank[::7, ::5] = 200  # not constant: keeps the preprocessing's standardisation finite
        codes: list[torch.Tensor] = []
        for _ in range(runs):
            codes.append(ModelRunner.step(self, blank, codes).code)  # not an override (tests gate it)

    @contextlib.contextmanager
    def _context(self) -> Iterator[None]:
        with torch.inference_mode():
            if self.options.precision != "fp32":
                dtype = torch.bfloat16 if self.options.precision == "bf16" else torch.float16
                with torch.autocast(self.device.type, dtype=dtype):
                    yield
            else:
                yield

    @property
    def input_size(self) -> tuple[int, int]:
        return self.meta.input_width, self.meta.input_height

    def to_tensor(self, image: np.ndarray) -> torch.Tensor:
        """(H, W, C) uint8 -> (1, C, H, W) float on the device, uint8 range."""
        if image.ndim != 3 or image.shape[2] != self.channels:
            raise InputError(f"model needs (H, W, {self.channels}) images, got {image.shape}")
        stride = self.meta.network.stride
        if image.shape[0] % stride or image.shape[1] % stride:
            raise InputError(f"image size {image.shape[1]}x{image.shape[0]} is not a multiple of {stride}")
        t = torch.from_numpy(np.array(image, copy=not image.flags.writeable, order="C")).to(self.device)
        return t.permute(2, 0, 1).unsqueeze(0).float().contiguous(memory_format=self._memory_format)

    def encode(self, image: np.ndarray) -> list[torch.Tensor]:
        with self._context():
            return self.module.encode(self.to_tensor(image))

    def past_tensor(self, past_codes: Sequence[torch.Tensor], current: torch.Tensor) -> torch.Tensor:
        """Stack up to S-1 earlier codes (oldest first) into (1, S-1, C, h, w), padding per policy."""
        need = self.seq_len - 1
        codes = list(past_codes)[-need:] if need > 0 else []
        for c in codes:
            if c.shape != current.shape:
                raise InputError(f"cached code shape {tuple(c.shape)} != current {tuple(current.shape)}; "
                                 "reset the history when the input size changes")
        if need > 0:
            pad = codes[0] if codes else current
            codes = [pad] * (need - len(codes)) + codes
            return torch.stack(codes, 1)
        return current.unsqueeze(1)[:, :0]

    def segment(self, feats: list[torch.Tensor], past_codes: Sequence[torch.Tensor]) -> np.ndarray:
        """Probabilities (C, H, W) of the current frame given the cached ``past_codes`` (oldest first)."""
        with self._context():
            probs = self.module.segment(feats, self.past_tensor(past_codes, feats[-1]))
        return probs[0].float().cpu().numpy()

    def step(self, image: np.ndarray, past_codes: Sequence[torch.Tensor]) -> StepResult:
        """Encode ``image`` once and segment it given the cached ``past_codes`` (oldest first)."""
        feats = self.encode(image)
        return StepResult(self.segment(feats, past_codes), feats[-1])

    def full(self, images: Sequence[np.ndarray]) -> np.ndarray:
        """Full recomputation over S images (oldest first, current last): probabilities (C, H, W)."""
        if len(images) != self.seq_len:
            raise InputError(f"full recomputation needs {self.seq_len} images, got {len(images)}")
        seq = torch.stack([torch.from_numpy(np.ascontiguousarray(im)).permute(2, 0, 1).float()
                           for im in images], 0).unsqueeze(0).to(self.device)
        with self._context():
            return self.module(seq)[0].float().cpu().numpy()
