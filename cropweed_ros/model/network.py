"""The sequential FCN of Lottes et al. (2018), Sec. III-C/D, and its single-image baseline.

Shape of the network (``NetworkConfig`` sets every number):

* **Visual encoder** (shared along time): preprocessing, a 5x5 conv with 32 kernels, then per level
  a dense block (1x1 bottleneck of 2G kernels + 3x3 conv of G kernels per layer, block input
  concatenated to its output; this is the level's skip), a learnable halving 1x1 bottleneck and a
  5x5 stride-2 conv. A last dense block at 1/2^levels resolution gives the *visual code*.
* **Visual decoder**: per level a 2x2 stride-2 transposed conv, concatenation with the skip, a
  halving 1x1 bottleneck and a dense block *without* input concatenation.
* **Sequential module**: the S visual codes (oldest first, current last) stacked on a time axis;
  three 3D conv layers of 16 kernels [S x k x k], k = 5, 7, 9, spatial dilation 1, 2, 4, BatchNorm
  over all time steps jointly. The first two keep the time axis ('same' padding in time), the
  last has no time padding and collapses it, so every output sees the whole sequence. A separate
  spatio-temporal decoder (same structure as the visual decoder, no skips, no shared weights)
  brings the sequence code to full resolution.
* **Merge**: concatenation, 1x1 conv to 12, two 3x3 conv layers, 1x1 conv to 3 class logits
  (softmax is applied by the caller / the exported artifact).
* **Baseline** (``sequential=False``): identical, but the 3D module is replaced by convs on the
  current code only, their width chosen so that both models have a comparable number of
  parameters (the paper's fair comparison): 2D convs with the module's kernels and dilations
  (``baseline_context='module'``: the module's spatial reach without time), or 1x1 convs
  (``'pointwise'``: no reach beyond the encoder-decoder's, the paper's baseline).

Every layer is conv-ReLU-BN, the paper's order without its dropout (docs/experiments.md); the BatchNorm
folds into the next conv for deployment (:mod:`.fused`).
"""
from __future__ import annotations

from typing import Any

import torch
from torch import nn

from .netconfig import NetworkConfig
from .preprocess import Preprocess

__all__ = ["NetworkConfig", "SequentialFCN", "count_parameters", "dilated_conv", "onednn_dilated_convs", "split_sequence"]


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def dilated_conv(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None, dilation: int,
                 time_padding: int) -> torch.Tensor:
    """A conv with spatial dilation ``d`` and 'same' spatial padding d (k - 1) / 2 (2D: ``x`` (N, C,
    H, W); 3D: (N, C, T, H, W), no dilation in time, ``time_padding`` in time), computed exactly as a
    dense conv on the d x d interleaved sub-grids of ``x`` ("space to batch").

    Why: oneDNN runs dilated convs on AVX2 CPUs (no AVX-512) through a slow path. Measured on the
    2-core AMD EPYC development machine, one thread, the sequential module's 3D conv [5 x 7 x 7],
    dilation 2, 16 -> 16 channels at 5 x 24 x 32: 1.3-1.8 s per call for one sequence, against 6 ms
    without dilation; the whole model (128x96, cached step) took 1,087 ms, now 55 ms, and a training
    step 1.29 s, now 0.92 s (``cropweed bench --paths --train-steps 4``, idle machine). The sub-grid of residue (r, c) only ever meets itself under a dilated
    kernel, and the zero padding of the dilated conv is the zero padding of the sub-grid conv, so the
    result is the same up to float rounding (test: max |diff| ~ 1e-5).
    """
    d = dilation
    k = weight.shape[-1]
    h_in, w_in = x.shape[-2], x.shape[-1]
    hp, wp = (h_in + d - 1) // d * d, (w_in + d - 1) // d * d
    if hp != h_in or wp != w_in:
        # the dilated conv reads zeros there too: pad to whole sub-grids, crop after
        x = nn.functional.pad(x, [0, wp - w_in, 0, hp - h_in])
    h, w = hp // d, wp // d
    n, c = x.shape[0], x.shape[1]
    sp = (k - 1) // 2
    if x.dim() == 5:
        t = x.shape[2]
        xs = x.reshape(n, c, t, h, d, w, d).permute(0, 4, 6, 1, 2, 3, 5).reshape(n * d * d, c, t, h, w)
        y = nn.functional.conv3d(xs, weight, bias, 1, [time_padding, sp, sp])
        o, to = y.shape[1], y.shape[2]
        y = y.reshape(n, d, d, o, to, h, w).permute(0, 3, 4, 5, 1, 6, 2).reshape(n, o, to, hp, wp)
    else:
        xs = x.reshape(n, c, h, d, w, d).permute(0, 3, 5, 1, 2, 4).reshape(n * d * d, c, h, w)
        y = nn.functional.conv2d(xs, weight, bias, 1, [sp, sp])
        o = y.shape[1]
        y = y.reshape(n, d, d, o, h, w).permute(0, 3, 4, 1, 5, 2).reshape(n, o, hp, wp)
    return y[..., :h_in, :w_in]


def onednn_dilated_convs(module: nn.Module) -> int:
    """Switch the :class:`ConvLayer` s inside ``module`` back to the plain dilated conv (oneDNN's
    kernels) instead of :func:`dilated_conv`; returns how many were switched. For benchmarks that
    measure what the rewrite saves; the numbers are the same either way."""
    n = 0
    for m in module.modules():
        if isinstance(m, ConvLayer) and m.dense_dilation > 1:
            m.dense_dilation = 1
            n += 1
    return n


class ConvLayer(nn.Module):
    """conv -> ReLU -> BN (the paper's order), 2D or 3D."""

    def __init__(self, cin: int, cout: int, kernel: int | tuple[int, ...], *,
                 stride: int = 1, dilation: int | tuple[int, ...] = 1,
                 padding: int | tuple[int, ...] | None = None, dims: int = 2) -> None:
        super().__init__()
        conv_t: Any = nn.Conv2d if dims == 2 else nn.Conv3d
        bn_t = nn.BatchNorm2d if dims == 2 else nn.BatchNorm3d
        if padding is None:
            assert isinstance(kernel, int) and isinstance(dilation, int)
            padding = dilation * (kernel - 1) // 2
        self.conv = conv_t(cin, cout, kernel, stride=stride, padding=padding,
                           dilation=dilation, bias=True)
        # dilated 'same' convs run as dense convs on sub-grids (dilated_conv: the same numbers, the
        # whole model 20x faster on an AVX2 CPU); the parameters stay those of the plain conv
        conv = self.conv
        d = int(conv.dilation[-1])
        same = all(int(p) == d * (int(k) - 1) // 2 for p, k in zip(conv.padding[-2:], conv.kernel_size[-2:], strict=True))
        square = len(set(conv.dilation[-2:])) == 1 and len(set(conv.kernel_size[-2:])) == 1
        time_ok = dims == 2 or int(conv.dilation[0]) == 1
        self.dense_dilation = d if d > 1 and same and square and time_ok and all(int(v) == 1 for v in conv.stride) else 1
        self.time_padding = int(conv.padding[0]) if dims == 3 else 0
        self.bn = bn_t(cout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.dense_dilation > 1:
            x = dilated_conv(x, self.conv.weight, self.conv.bias, self.dense_dilation, self.time_padding)
        else:
            x = self.conv(x)
        return self.bn(torch.relu(x))


class DenseBlock(nn.Module):
    """L layers (1x1 bottleneck to 2G, 3x3 to G), each fed the concatenation of all before it."""

    def __init__(self, cin: int, layers: int, cfg: NetworkConfig, keep_input: bool) -> None:
        super().__init__()
        g = cfg.growth
        self.layers = nn.ModuleList()
        for i in range(layers):
            self.layers.append(nn.Sequential(ConvLayer(cin + i * g, 2 * g, 1),
                                             ConvLayer(2 * g, g, 3)))
        self.keep_input = keep_input
        self.out_channels = (cin if keep_input else 0) + layers * g

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        feats = [x]
        for layer in self.layers:
            feats.append(layer(torch.cat(feats, 1)))
        if self.keep_input:
            return torch.cat(feats, 1)
        return torch.cat(feats[1:], 1)


class Encoder(nn.Module):
    """Preprocessing + FC-DenseNet encoder. Returns the skips (fine to coarse) and the code last."""

    def __init__(self, cfg: NetworkConfig) -> None:
        super().__init__()
        self.pre = Preprocess(cfg.in_channels, cfg.blur_size, cfg.blur_sigma, cfg.clip_sigma)
        self.first = ConvLayer(cfg.in_channels, cfg.first_filters, 5)
        c = cfg.first_filters
        self.blocks = nn.ModuleList()
        self.downs = nn.ModuleList()
        self.skip_channels: list[int] = []
        for n in cfg.encoder_layers:
            block = DenseBlock(c, n, cfg, keep_input=True)
            self.blocks.append(block)
            c = block.out_channels
            self.skip_channels.append(c)
            half = max(c // 2, 1)
            self.downs.append(nn.Sequential(ConvLayer(c, half, 1),
                                            ConvLayer(half, half, 5, stride=2)))
            c = half
        self.code_block = DenseBlock(c, cfg.code_layers, cfg, keep_input=True)
        self.code_channels = self.code_block.out_channels

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        x = self.first(self.pre(x))
        out: list[torch.Tensor] = []
        for block, down in zip(self.blocks, self.downs, strict=False):
            x = block(x)
            out.append(x)
            x = down(x)
        out.append(self.code_block(x))
        return out


class Decoder(nn.Module):
    """Transposed-conv upsampling, optional skip concatenation, halving bottleneck, dense block."""

    def __init__(self, cin: int, cfg: NetworkConfig, skip_channels: list[int] | None) -> None:
        super().__init__()
        self.ups = nn.ModuleList()
        self.fuse = nn.ModuleList()
        self.use_skips = skip_channels is not None
        c = cin
        for i, n in enumerate(cfg.decoder_layers):
            level = cfg.levels - 1 - i
            up_c = n * cfg.growth
            self.ups.append(nn.ConvTranspose2d(c, up_c, 2, stride=2))
            cat_c = up_c + (skip_channels[level] if skip_channels is not None else 0)
            bott = max(cat_c // 2, 1)
            block = DenseBlock(bott, n, cfg, keep_input=False)
            self.fuse.append(nn.Sequential(ConvLayer(cat_c, bott, 1), block))
            c = block.out_channels
        self.out_channels = c

    def forward(self, x: torch.Tensor, skips: list[torch.Tensor]) -> torch.Tensor:
        n = len(self.ups)
        for i, (up, fuse) in enumerate(zip(self.ups, self.fuse, strict=False)):
            x = up(x)
            if self.use_skips:
                x = torch.cat([x, skips[n - 1 - i]], 1)
            x = fuse(x)
        return x


def baseline_kernels(cfg: NetworkConfig) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Kernel sizes and dilations of the baseline's context convs (see ``baseline_context``)."""
    if cfg.baseline_context == "pointwise":
        return (1,) * len(cfg.seq_kernels), (1,) * len(cfg.seq_kernels)
    return tuple(cfg.seq_kernels), tuple(cfg.seq_dilations)


def _baseline_width(cfg: NetworkConfig, cin: int) -> int:
    """Width of the 2D context convs so the baseline's parameters match the 3D module's."""
    kernels_2d = baseline_kernels(cfg)[0]
    def params_3d() -> int:
        c, total = cin, 0
        for k in cfg.seq_kernels:
            total += c * cfg.seq_filters * k * k * cfg.seq_len + 3 * cfg.seq_filters
            c = cfg.seq_filters
        return total

    def params_2d(w: int) -> int:
        c, total = cin, 0
        for k in kernels_2d:
            total += c * w * k * k + 3 * w
            c = w
        return total

    target = params_3d()
    return min(range(1, 64 * cfg.seq_filters + 1), key=lambda w: abs(params_2d(w) - target))


def split_sequence(feats: list[torch.Tensor], b: int, s: int) -> tuple[list[torch.Tensor], torch.Tensor]:
    """``encode`` output of a whole sequence (B x S frames, current last) -> the current frame's
    features (skips and code) and the earlier codes (B, S-1, C, h, w), oldest first."""
    codes = feats[-1].unflatten(0, (b, s))
    current = [f.unflatten(0, (b, s))[:, -1] for f in feats[:-1]]
    current.append(codes[:, -1])
    return current, codes[:, :-1]


class SequentialFCN(nn.Module):
    """Sequential FCN (or the baseline). ``forward`` recomputes a whole sequence (B, S, C, H, W);
    ``encode`` + ``segment`` are the cached, per-frame path used at run time."""

    def __init__(self, cfg: NetworkConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.sequential = cfg.sequential
        self.seq_len = cfg.seq_len if cfg.sequential else 1
        self.encoder = Encoder(cfg)
        cc = self.encoder.code_channels
        self.code_channels = cc
        self.visual_decoder = Decoder(cc, cfg, self.encoder.skip_channels)
        ctx: list[nn.Module] = []
        c = cc
        width = cfg.seq_filters if cfg.sequential else _baseline_width(cfg, cc)
        n = len(cfg.seq_kernels)
        kernels, dilations = ((cfg.seq_kernels, cfg.seq_dilations) if cfg.sequential
                              else baseline_kernels(cfg))
        for i, (k, d) in enumerate(zip(kernels, dilations, strict=False)):
            sp = d * (k - 1) // 2
            if cfg.sequential:
                tpad = cfg.seq_len // 2 if i < n - 1 else 0
                ctx.append(ConvLayer(c, width, (cfg.seq_len, k, k), dilation=(1, d, d),
                                     padding=(tpad, sp, sp), dims=3))
            else:
                ctx.append(ConvLayer(c, width, k, dilation=d))
            c = width
        self.context = nn.Sequential(*ctx)
        self.context_decoder = Decoder(width, cfg, None)
        m = cfg.merge_filters
        self.merge = nn.Sequential(
            ConvLayer(self.visual_decoder.out_channels + self.context_decoder.out_channels, m, 1),
            ConvLayer(m, m, 3),
            ConvLayer(m, m, 3),
            nn.Conv2d(m, cfg.num_classes, 1),
        )
        self._init_weights()

    def _init_weights(self) -> None:
        for mod in self.modules():
            if isinstance(mod, (nn.Conv2d, nn.Conv3d, nn.ConvTranspose2d)):
                nn.init.kaiming_normal_(mod.weight, nonlinearity="relu")  # He et al. 2015
                if mod.bias is not None:
                    nn.init.zeros_(mod.bias)

    @torch.jit.export
    def encode(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Images (B, C, H, W), uint8 range -> [skip_0, ..., skip_{L-1}, visual code]."""
        return self.encoder(x)

    @torch.jit.export
    def segment(self, feats: list[torch.Tensor], past_codes: torch.Tensor) -> torch.Tensor:
        """Logits (B, classes, H, W) of the current frame from its ``encode`` output and the
        S-1 earlier codes ``past_codes`` (B, S-1, Cc, h, w), oldest first (ignored by the baseline)."""
        return self.decode(feats, self.context_of(feats[-1], past_codes))

    def context_of(self, code: torch.Tensor, past_codes: torch.Tensor) -> torch.Tensor:
        """The sequential module's (or the baseline's context convs') output (B, C', h, w) for the
        current code and the S-1 earlier ones."""
        if self.sequential:
            seq = torch.cat([past_codes, code.unsqueeze(1)], 1)  # B, S, C, h, w
            return self.context(seq.transpose(1, 2)).squeeze(2)  # B, C', h, w
        return self.context(code)

    def decode(self, feats: list[torch.Tensor], ctx: torch.Tensor) -> torch.Tensor:
        """Logits from the current frame's ``encode`` output and the context at code resolution:
        both decoders, then the merge."""
        skips = feats[:-1]
        visual = self.visual_decoder(feats[-1], skips)
        return self.merge(torch.cat([visual, self.context_decoder(ctx, skips)], 1))

    def forward(self, seq: torch.Tensor) -> torch.Tensor:
        """Full recomputation: (B, S, C, H, W) with the current frame last -> logits of it."""
        b, s = seq.shape[0], seq.shape[1]
        if self.sequential:
            current, past = split_sequence(self.encode(seq.flatten(0, 1)), b, s)
            return self.segment(current, past)
        feats = self.encode(seq[:, -1])
        return self.segment(feats, feats[-1].unsqueeze(1)[:, :0])
