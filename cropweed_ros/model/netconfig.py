"""The network's hyper-parameters, importable without torch (configs and command-line help are
light; the network itself is :mod:`.network`). Earlier research variants are in git tag
``research-variants``; :mod:`.retired` reads the artifacts and configs that name them."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = ["NetworkConfig", "DEFAULT_CLIP_SIGMA"]

#: the paper's clamp of the standardised input at 3 sigma (the recipes use 8: docs/realfields.md)
DEFAULT_CLIP_SIGMA = 3.0


@dataclass(frozen=True)
class NetworkConfig:
    """Architecture hyper-parameters. Defaults follow the paper where it states them."""

    in_channels: int = 4
    num_classes: int = 3
    sequential: bool = True
    seq_len: int = 5
    growth: int = 4
    first_filters: int = 32
    encoder_layers: tuple[int, ...] = (4, 4, 4, 4)
    code_layers: int = 4
    decoder_layers: tuple[int, ...] = (4, 4, 4, 4)
    seq_filters: int = 16
    seq_kernels: tuple[int, ...] = (5, 7, 9)
    seq_dilations: tuple[int, ...] = (1, 2, 4)
    #: the baseline's (``sequential=False``) stand-in for the sequential module, parameters matched
    #: to it either way. ``module``: the module's kernels and dilations as 2D convs on the current
    #: code, so the baseline gets the module's spatial reach (at 128x96 a 9x9 dilation-4 kernel
    #: spans the whole frame) without the time axis. ``pointwise``: 1x1 convs, no spatial reach
    #: beyond the encoder-decoder's: the paper's baseline, "the encoder-decoder FCN ... without
    #: the sequential module", with "a comparable number of parameters" (Sec. IV)
    baseline_context: Literal["module", "pointwise"] = "module"
    merge_filters: int = 12
    blur_size: int = 5
    blur_sigma: float = 1.0
    clip_sigma: float = DEFAULT_CLIP_SIGMA

    def __post_init__(self) -> None:
        if self.in_channels not in (1, 3, 4):
            raise ValueError(f"in_channels must be 1, 3 or 4, got {self.in_channels}")
        if self.seq_len < 1 or (self.sequential and self.seq_len % 2 != 1):
            raise ValueError(f"seq_len must be odd and >= 1, got {self.seq_len}")
        if len(self.decoder_layers) != len(self.encoder_layers) or not self.encoder_layers:
            raise ValueError("encoder_layers and decoder_layers need the same (non-zero) length")
        if len(self.seq_kernels) != len(self.seq_dilations) or not self.seq_kernels:
            raise ValueError("seq_kernels and seq_dilations need the same (non-zero) length")
        if self.baseline_context not in ("module", "pointwise"):
            raise ValueError(f"baseline_context must be 'module' or 'pointwise', got {self.baseline_context!r}")
        if self.baseline_context == "pointwise" and self.sequential:
            raise ValueError("baseline_context 'pointwise' is for the baseline (sequential: false)")

    @property
    def levels(self) -> int:
        return len(self.encoder_layers)

    @property
    def stride(self) -> int:
        """Input sizes must be multiples of this."""
        return 2 ** self.levels
