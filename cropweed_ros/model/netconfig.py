"""The network's hyper-parameters, importable without torch (configs and command-line help are
light; the network itself is :mod:`.network`)."""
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
    #: how the sequential module sees the S codes. ``conv3d`` (the paper): stacked on a time axis
    #: at the same image position, 3D convs [S x k x k]. ``strip``: laid out on the ground, one
    #: after the other along the image's vertical axis (the current frame on top, the most recent
    #: keyframe below it, as the robot drives image-up), with a validity channel, and 2D convs
    #: over that strip; the current frame's part is kept. A crop row then reads as one line of
    #: plants at a regular distance, which a translation-equivariant conv can follow from the
    #: history into the current frame.
    seq_module: Literal["conv3d", "strip"] = "conv3d"
    #: ``strip`` only: code cells of unseen ground between two consecutive keyframes (the
    #: keyframe rule takes the first frame past one footprint, so the gap is the overshoot)
    seq_gap: int = 0
    #: ``strip`` only: a 1x1 head on the strip features that classifies every frame of the strip at
    #: code resolution, for the training loss ``optim.strip_aux_weight`` (unused at run time)
    strip_aux: bool = False
    #: ``strip`` only: groups of the lattice layer after the strip convs (0 = none). Per group and
    #: strip column it scores a learnt plant evidence against every candidate spacing along the
    #: drive (``seq_periods`` cells, the Fourier amplitude of the evidence over the whole strip),
    #: and gives each cell the phase agreement with the dominant spacing: "a plant a whole number of
    #: spacings away" in one operation
    seq_lattice: int = 0
    #: a 1x1 head on the sequential module's output (code resolution) that regresses the crop
    #: lattice under the current frame (slot, cos and sin of the along-row phase, on the row
    #: lines), for the training loss ``optim.lattice_aux_weight`` (simulated data; unused at run
    #: time). It asks the module directly where along the row the next crops must be.
    lattice_aux: bool = False
    #: candidate spacings of the lattice layer, in code cells (min, max, count)
    seq_periods: tuple[float, float, int] = (7.0, 19.0, 49)
    #: the baseline's (``sequential=False``) stand-in for the sequential module, parameters matched
    #: to it either way. ``module``: the module's kernels and dilations as 2D convs on the current
    #: code, so the baseline gets the module's spatial reach (at 128x96 a 9x9 dilation-4 kernel
    #: spans the whole frame) without the time axis. ``pointwise``: 1x1 convs, no spatial reach
    #: beyond the encoder-decoder's: the paper's baseline, "the encoder-decoder FCN ... without
    #: the sequential module", with "a comparable number of parameters" (Sec. IV)
    baseline_context: Literal["module", "pointwise"] = "module"
    merge_filters: int = 12
    #: the paper puts dropout 1/3 after every conv; here that kept a model that fits one sequence
    #: (1.00 in eval mode) at 0.20 in train mode, and no run with it learned: off by default
    dropout: float = 0.0
    layer_order: Literal["paper", "conv_bn_relu"] = "paper"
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
        if self.seq_module not in ("conv3d", "strip"):
            raise ValueError(f"seq_module must be 'conv3d' or 'strip', got {self.seq_module!r}")
        if self.seq_lattice and self.seq_module != "strip":
            raise ValueError("seq_lattice needs seq_module 'strip'")
        if self.seq_lattice < 0 or not (0 < self.seq_periods[0] < self.seq_periods[1] and self.seq_periods[2] >= 2):
            raise ValueError(f"need seq_lattice >= 0 and seq_periods (min, max, count) with 0 < min < max, "
                             f"count >= 2; got {self.seq_lattice}, {self.seq_periods}")
        if self.strip_aux and self.seq_module != "strip":
            raise ValueError("strip_aux needs seq_module 'strip'")
        if self.lattice_aux and not self.sequential:
            raise ValueError("lattice_aux needs a sequential network")
        if self.seq_gap < 0:
            raise ValueError(f"seq_gap must be >= 0, got {self.seq_gap}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")
        if self.baseline_context not in ("module", "pointwise"):
            raise ValueError(f"baseline_context must be 'module' or 'pointwise', got {self.baseline_context!r}")
        if self.baseline_context == "pointwise" and self.sequential:
            raise ValueError("baseline_context 'pointwise' is for the baseline (sequential: false)")
        if self.layer_order not in ("paper", "conv_bn_relu"):
            raise ValueError(f"layer_order must be 'paper' or 'conv_bn_relu', got {self.layer_order!r}")

    @property
    def levels(self) -> int:
        return len(self.encoder_layers)

    @property
    def stride(self) -> int:
        """Input sizes must be multiples of this."""
        return 2 ** self.levels
