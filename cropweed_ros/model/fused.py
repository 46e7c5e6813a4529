"""A fused, inference-only rewrite of :class:`~.network.SequentialFCN` for the CPU (``backend='fused'``).

Same weights, same results up to float rounding; it moves far fewer bytes. The eager network is
memory-bound at full resolution (maps of 4-48 channels): every ``torch.cat`` of a dense block
copies all earlier features again, and every BatchNorm and ReLU is one more pass over a map. Here:

* **Dense blocks write into one preallocated buffer.** Layer i's 3x3 conv output lands, through
  its ReLU (``clamp_min(..., out=slot)``), in its own channel slot; the next bottleneck reads the
  contiguous prefix of the buffer (batch 1, NCHW: a channel range is one block of memory). No
  concatenation is ever copied.
* **1x1 convs are GEMMs**, and a 1x1 conv over a concatenation (skip + upsampled, visual +
  context) is two accumulated GEMMs over the pieces, so those concatenations are not built either.
  Each dense buffer carries one constant-1 channel whose weight column is the consumer's bias, so
  no GEMM needs a separate bias pass. The 2x2 transposed convs are GEMMs too (their taps do not
  overlap), laid out so that interleaving the taps moves long runs.
* **BatchNorm is folded into the next conv.** In the paper's order (conv-ReLU-BN) a layer's BN is an
  affine map ``a*r + b`` of the ReLU output ``r``; tensors are kept as ``r`` and the consumer's
  weights and bias absorb ``a`` and ``b``. This is exact for 1x1 convs and transposed convs; for a
  padded kxk conv the zero padding of the BN output is not zero in ``r``'s terms, so the bias is
  wrong on the outermost rows/columns by a fixed amount per output size, which is precomputed once
  per size and added back (:class:`_BorderFix`: on those bands only, or as one add on small maps).

Only batch 1 takes the fused route per image (larger batches loop over it). Codes returned by
``encode`` are true values, identical in meaning to the eager network's; the skips it returns are
the raw buffers (ones channel + ReLU outputs before their BatchNorm), only meant for this module's
``segment``. Measured with ``cropweed bench --paths``: see the README.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import cast

import torch
from torch import nn
from torch.nn import functional as F

from .network import ConvLayer, Decoder, DenseBlock, SequentialFCN, split_sequence

__all__ = ["FusedFCN", "fuse_network"]


@dataclass
class _Affine:
    """Per-channel ``a * r + b`` still owed by a stored tensor ``r`` (None: identity)."""

    a: torch.Tensor | None = None
    b: torch.Tensor | None = None

    @staticmethod
    def cat(parts: list[_Affine], sizes: list[int]) -> _Affine:
        like = next((p.a for p in parts if p.a is not None), None)
        if like is None:
            return _Affine()
        a = [p.a if p.a is not None else like.new_ones(n) for p, n in zip(parts, sizes, strict=True)]
        b = [p.b if p.b is not None else like.new_zeros(n) for p, n in zip(parts, sizes, strict=True)]
        return _Affine(torch.cat(a), torch.cat(b))

    def apply(self, r: torch.Tensor) -> torch.Tensor:
        if self.a is None or self.b is None:
            return r
        return torch.addcmul(self.b.view(1, -1, 1, 1), r, self.a.view(1, -1, 1, 1))


def _bn_affine(bn: nn.Module) -> tuple[torch.Tensor, torch.Tensor]:
    assert isinstance(bn, (nn.BatchNorm2d, nn.BatchNorm3d))
    assert bn.running_var is not None and bn.running_mean is not None
    a = bn.weight.detach() / torch.sqrt(bn.running_var + bn.eps)
    return a, bn.bias.detach() - bn.running_mean * a


def _layer_parts(layer: ConvLayer) -> tuple[torch.Tensor, torch.Tensor, _Affine]:
    """(weight, bias) of the conv, and the affine (its BatchNorm after the ReLU) its output still owes."""
    w = layer.conv.weight.detach()
    bias = layer.conv.bias.detach() if layer.conv.bias is not None else w.new_zeros(w.shape[0])
    return w, bias, _Affine(*_bn_affine(layer.bn))


def _fold_input(w: torch.Tensor, bias: torch.Tensor, aff: _Affine) -> tuple[torch.Tensor, torch.Tensor]:
    """Weights/bias of a conv (out, in, k...) that consume ``r`` instead of ``a*r + b``
    (exact away from the zero padding)."""
    if aff.a is None or aff.b is None:
        return w, bias
    shape = (1, -1) + (1,) * (w.dim() - 2)
    return w * aff.a.view(shape), bias + (w.flatten(2).sum(2) @ aff.b)


#: a stored piece: (channels of the original network, index of a constant-1 channel inside or None)
Piece = tuple[int, int | None]


class _Conv1x1(nn.Module):
    """A 1x1 conv over the concatenation of ``pieces``, as accumulated GEMMs, + ReLU.

    Each piece is one stored tensor, NCHW or channels-last (batch 1). A piece may carry a channel
    of ones (the dense buffers do): its weight column is the bias, so the GEMM adds it for free
    instead of a bias copy + beta=1 pass over the output. The output is NCHW, or channels-last
    when ``nhwc`` (the same GEMM with its operands transposed), which a following kxk conv runs
    fastest on."""

    def __init__(self, w: torch.Tensor, bias: torch.Tensor, pieces: list[Piece], relu: bool,
                 nhwc: bool = False) -> None:
        super().__init__()
        w2 = w.flatten(1)
        cout = w2.shape[0]
        self.weights = nn.ParameterList()
        start, placed = 0, False
        for n, ones in pieces:
            cols = w2[:, start:start + n]
            if ones is not None:
                col = bias.view(-1, 1) if not placed else w2.new_zeros(cout, 1)
                cols = torch.cat([cols[:, :ones], col, cols[:, ones:]], 1)
                placed = True
            self.weights.append(nn.Parameter((cols.t() if nhwc else cols).contiguous(), requires_grad=False))
            start += n
        assert start == w2.shape[1], (start, w2.shape)
        self.bias: nn.Parameter | None = None if placed else nn.Parameter(
            (bias.view(1, -1) if nhwc else bias.view(-1, 1)).contiguous(), requires_grad=False)
        self.relu = relu
        self.nhwc = nhwc
        self.out_channels = int(cout)
        # plain-Python aliases of the same tensors: at the shipped model's 128x96 the per-call
        # overhead of ParameterList/Module attribute lookups is a measurable share of a frame
        self._fast = (list(self.weights), self.bias)

    def forward(self, xs: list[torch.Tensor], out: torch.Tensor | None = None) -> torch.Tensor:
        h, w = xs[0].shape[-2:]
        cout = self.out_channels
        if self.nhwc:
            assert out is None
            y2 = torch.empty(h * w, cout, dtype=xs[0].dtype, device=xs[0].device)
            y = y2.view(1, h, w, cout).permute(0, 3, 1, 2)
        else:
            y = out if out is not None else torch.empty(1, cout, h, w, dtype=xs[0].dtype, device=xs[0].device)
            y2 = y.view(cout, h * w)
        weights, bias = self._fast
        for i, (wt, x) in enumerate(zip(weights, xs, strict=True)):
            if x.dim() == 4 and not x.is_contiguous() and x.is_contiguous(memory_format=torch.channels_last):
                x2 = x.permute(0, 2, 3, 1).reshape(h * w, x.shape[1])  # a view: (HW, C)
                x2 = x2 if self.nhwc else x2.t()
            else:
                x2 = x.reshape(x.shape[1], h * w)
                x2 = x2.t() if self.nhwc else x2
            a, b = (x2, wt) if self.nhwc else (wt, x2)
            if i > 0:
                y2.addmm_(a, b)
            elif bias is not None:
                torch.addmm(bias, a, b, out=y2)
            else:
                torch.mm(a, b, out=y2)
        if self.relu:
            y2.clamp_min_(0.0)
        return y


@dataclass
class _Bands:
    """The correction for one input size: the four bands' slices of it, and the whole map only
    for small maps (where one add beats four; kept small so large inputs cost little memory)."""

    top: int
    bottom: int
    left: int
    right: int
    parts: tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]  # top, bottom, left, right
    full: torch.Tensor | None  # (1, Cout, Ho, Wo), zero away from the bands


class _BorderFix:
    """Bias correction of a folded, zero-padded conv on the output bands whose window reaches the
    padding: there the true input is 0, not ``b`` (the folded bias assumed ``b`` everywhere)."""

    def __init__(self, w: torch.Tensor, b_in: torch.Tensor, stride: int, padding: int, dilation: int) -> None:
        self.w = w
        self.b_in = b_in
        self.stride, self.padding, self.dilation = stride, padding, dilation
        self.cache: dict[tuple[int, int], _Bands] = {}

    def _band(self, n_in: int, n_out: int) -> tuple[int, int]:
        k, s, p, d = self.w.shape[-1], self.stride, self.padding, self.dilation
        bad = [any(not 0 <= y * s - p + j * d < n_in for j in range(k)) for y in range(n_out)]
        top = next((i for i, v in enumerate(bad) if not v), n_out)
        bottom = next((i for i, v in enumerate(reversed(bad)) if not v), n_out)
        return top, min(bottom, n_out - top)

    def bands(self, h: int, w: int, ho: int, wo: int) -> _Bands:
        key = (h, w)
        if key not in self.cache:
            shift = self.b_in.view(1, -1, 1, 1).expand(1, self.b_in.numel(), h, w).contiguous()
            with torch.inference_mode(False), torch.no_grad():
                got = F.conv2d(shift, self.w, None, self.stride, self.padding, self.dilation)
            interior = (self.w.flatten(2).sum(2) @ self.b_in).view(1, -1, 1, 1)
            top, bottom = self._band(h, ho)
            left, right = self._band(w, wo)
            d = got - interior
            mid = d[:, :, top:ho - bottom]
            parts = (d[:, :, :top].clone(), d[:, :, ho - bottom:].clone(), mid[..., :left].clone(),
                     mid[..., wo - right:].clone())
            full = d.contiguous() if d.numel() <= self.FULL_ADD_MAX else None
            self.cache[key] = _Bands(top, bottom, left, right, parts, full)
        return self.cache[key]

    #: below this many output elements one add over the whole map beats four band slices
    #: (measured: 7 vs 30 us at 4x96x128, 250 vs 85 us at 4x384x512)
    FULL_ADD_MAX = 150_000

    def apply(self, y: torch.Tensor, h: int, w: int) -> None:
        ho, wo = y.shape[-2:]
        bd = self.bands(h, w, ho, wo)
        if bd.full is not None:
            y.add_(bd.full)
            return
        top, bot, left, right = bd.top, bd.bottom, bd.left, bd.right
        d_top, d_bot, d_left, d_right = bd.parts
        if top:
            y[:, :, :top].add_(d_top)
        if bot:
            y[:, :, ho - bot:].add_(d_bot)
        if left:
            y[:, :, top:ho - bot, :left].add_(d_left)
        if right:
            y[:, :, top:ho - bot, wo - right:].add_(d_right)


class _ConvKxK(nn.Module):
    """A kxk conv (folded over its input's affine, border-corrected) + ReLU, optionally into ``out``."""

    def __init__(self, layer: ConvLayer, in_aff: _Affine, nhwc: bool = False) -> None:
        super().__init__()
        w, bias, self.out_aff = _layer_parts(layer)
        conv = layer.conv
        assert isinstance(conv, nn.Conv2d) and conv.groups == 1
        pad = conv.padding
        assert isinstance(pad, tuple) and len(set(pad)) == 1, "square padding only"
        assert len(set(conv.stride)) == 1 and len(set(conv.dilation)) == 1 and len(set(conv.kernel_size)) == 1
        self.stride = int(conv.stride[0])
        self.padding = int(pad[0])
        self.dilation = int(conv.dilation[0])
        fw, fb = _fold_input(w, bias, in_aff)
        fmt = torch.channels_last if nhwc else torch.contiguous_format
        self.weight = nn.Parameter(fw.contiguous(memory_format=fmt), requires_grad=False)
        self.bias = nn.Parameter(fb.contiguous(), requires_grad=False)
        self.fix = (_BorderFix(w, in_aff.b, self.stride, self.padding, self.dilation)
                    if in_aff.b is not None and self.padding > 0 else None)

    def out_size(self, h: int, w: int) -> tuple[int, int]:
        k = self.weight.shape[-1]

        def n(v: int) -> int:
            return (v + 2 * self.padding - self.dilation * (k - 1) - 1) // self.stride + 1
        return n(h), n(w)

    def forward(self, x: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
        y = F.conv2d(x, self.weight, self.bias, self.stride, self.padding, self.dilation)
        if self.fix is not None:
            self.fix.apply(y, x.shape[-2], x.shape[-1])
        if out is not None:
            return torch.clamp_min(y, 0.0, out=out)
        return y.clamp_min_(0.0)


class _UpConv(nn.Module):
    """2x2 stride-2 transposed conv as one GEMM, with the input's affine folded in exactly (the four
    taps do not overlap, so each gets its own bias). The GEMM is laid out (pixel, tap, channel) so
    that interleaving the taps into the fine grid moves runs of 2*Cout floats; the result is
    channels-last, which the following 1x1 GEMM reads without a copy."""

    def __init__(self, up: nn.ConvTranspose2d, in_aff: _Affine, ones: int | None) -> None:
        super().__init__()
        assert tuple(up.kernel_size) == (2, 2) and tuple(up.stride) == (2, 2) and up.groups == 1
        w = up.weight.detach()  # (cin, cout, 2, 2)
        cin, cout = w.shape[0], w.shape[1]
        bias = up.bias.detach() if up.bias is not None else w.new_zeros(cout)
        cols = w.permute(0, 2, 3, 1).reshape(cin, 4 * cout)  # column = (i*2 + j)*cout + o
        cb = bias.repeat(4)
        if in_aff.a is not None and in_aff.b is not None:
            cb = cb + in_aff.b @ cols
            cols = cols * in_aff.a.view(-1, 1)
        self.bias: nn.Parameter | None = None
        if ones is not None:  # the input's ones channel carries the bias
            cols = torch.cat([cols[:ones], cb.view(1, -1), cols[ones:]], 0)
        else:
            self.bias = nn.Parameter(cb.view(1, -1).contiguous(), requires_grad=False)
        self.weight = nn.Parameter(cols.contiguous(), requires_grad=False)
        self.out_channels = cout

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        c = self.out_channels
        xt = x.reshape(x.shape[1], h * w).t()
        y = torch.mm(xt, self.weight) if self.bias is None else torch.addmm(self.bias, xt, self.weight)  # (h*w, 4c)
        fine = y.view(h, w, 2, 2, c).permute(0, 2, 1, 3, 4).contiguous()  # (h, i, w, j, c)
        return fine.view(1, 2 * h, 2 * w, c).permute(0, 3, 1, 2)


class _FusedDense(nn.Module):
    """A dense block over one buffer, with a constant-1 channel for the GEMMs' bias:
    ``[ones | input | layer 0 | layer 1 | ...]`` when the block output keeps its input (encoder),
    ``[input | ones | layer 0 | ...]`` otherwise (decoder). Either way the block output starts
    with the ones channel and layer i reads the contiguous prefix up to its own slot."""

    def __init__(self, block: DenseBlock, cin: int, in_aff: _Affine) -> None:
        super().__init__()
        self.cin = cin
        self.growth = 0
        self.keep_input = block.keep_input
        self.ones = 0 if self.keep_input else cin  # index of the ones channel in the buffer
        self.input_at = 1 if self.keep_input else 0
        self.bottlenecks = nn.ModuleList()
        self.convs = nn.ModuleList()
        affs, sizes = [in_aff], [cin]
        for seq in block.layers:
            assert isinstance(seq, nn.Sequential)
            l1, l3 = seq[0], seq[1]
            assert isinstance(l1, ConvLayer) and isinstance(l3, ConvLayer)
            w, bias, a1 = _layer_parts(l1)
            fw, fb = _fold_input(w, bias, _Affine.cat(affs, sizes))
            self.bottlenecks.append(_Conv1x1(fw, fb, [(sum(sizes), self.ones)], relu=True))
            conv = _ConvKxK(l3, a1)
            self.convs.append(conv)
            self.growth = l3.conv.out_channels
            affs.append(conv.out_aff)
            sizes.append(self.growth)
        self.total = sum(sizes) + 1
        self.out_aff = _Affine.cat(affs, sizes) if self.keep_input else _Affine.cat(affs[1:], sizes[1:])
        #: what the block output is as a piece for a consumer's 1x1 conv: ones first
        self.out_piece: Piece = (sum(sizes) - (0 if self.keep_input else cin), 0)
        self._layers = tuple(zip(cast(list[_Conv1x1], list(self.bottlenecks)),
                                 cast(list[_ConvKxK], list(self.convs)), strict=True))

    def buffer(self, like: torch.Tensor, size: tuple[int, int] | None = None) -> torch.Tensor:
        h, w = size if size is not None else like.shape[-2:]
        buf = torch.empty(1, self.total, h, w, dtype=like.dtype, device=like.device)
        buf[:, self.ones].fill_(1.0)
        return buf

    def input_slot(self, buf: torch.Tensor) -> torch.Tensor:
        return buf[:, self.input_at:self.input_at + self.cin]

    def forward(self, buf: torch.Tensor) -> torch.Tensor:
        """The input slot of ``buf`` holds the block input; fills the rest, returns the block output
        (ones channel first)."""
        c = self.cin + 1
        for bott, conv in self._layers:
            mid = bott.forward([buf[:, :c]])
            conv.forward(mid, out=buf[:, c:c + self.growth])
            c += self.growth
        return buf if self.keep_input else buf[:, self.ones:]


class _FusedDecoder(nn.Module):
    """The visual or spatio-temporal decoder. Input: true values (no ones channel); skips: the
    encoder's block buffers; output: the last block's output (ones channel first)."""

    def __init__(self, dec: Decoder, in_aff: _Affine, skip_affs: list[_Affine] | None,
                 skip_pieces: list[Piece] | None) -> None:
        super().__init__()
        self.use_skips = skip_affs is not None
        self.ups = nn.ModuleList()
        self.bottlenecks = nn.ModuleList()
        self.blocks = nn.ModuleList()
        aff = in_aff
        ones: int | None = None
        n = len(dec.ups)
        self.out_piece: Piece = (0, None)
        for i, (up, fuse) in enumerate(zip(dec.ups, dec.fuse, strict=True)):
            assert isinstance(up, nn.ConvTranspose2d) and isinstance(fuse, nn.Sequential)
            self.ups.append(_UpConv(up, aff, ones))
            bott_layer, block = fuse[0], fuse[1]
            assert isinstance(bott_layer, ConvLayer) and isinstance(block, DenseBlock)
            w, bias, a_b = _layer_parts(bott_layer)
            up_c = up.out_channels
            pieces: list[Piece] = [(up_c, None)]
            piece_aff = _Affine()
            if skip_affs is not None and skip_pieces is not None:
                level = n - 1 - i
                piece_aff = _Affine.cat([_Affine(), skip_affs[level]], [up_c, skip_pieces[level][0]])
                pieces.append(skip_pieces[level])
            fw, fb = _fold_input(w, bias, piece_aff)
            self.bottlenecks.append(_Conv1x1(fw, fb, pieces, relu=True))
            fblock = _FusedDense(block, bott_layer.conv.out_channels, a_b)
            self.blocks.append(fblock)
            aff, ones = fblock.out_aff, fblock.out_piece[1]
            self.out_piece = fblock.out_piece
        self.out_aff = aff
        self._levels = tuple(zip(cast(list[_UpConv], list(self.ups)), cast(list[_Conv1x1], list(self.bottlenecks)),
                                 cast(list[_FusedDense], list(self.blocks)), strict=True))

    def forward(self, x: torch.Tensor, skips: list[torch.Tensor]) -> torch.Tensor:
        n = len(self.ups)
        for i, (up, bott, fb) in enumerate(self._levels):
            u = up.forward(x)
            buf = fb.buffer(u)
            pieces = [u, skips[n - 1 - i]] if self.use_skips else [u]
            bott.forward(pieces, out=fb.input_slot(buf))
            x = fb.forward(buf)
        return x


class FusedFCN(nn.Module):
    """Inference-only twin of a trained :class:`SequentialFCN` with the artifact's interface:
    ``encode``, ``segment`` (softmax probabilities) and ``forward`` (full recomputation)."""

    def __init__(self, net: SequentialFCN) -> None:
        super().__init__()
        net = net.eval()
        self.sequential = net.sequential
        self.seq_len = net.seq_len
        enc = net.encoder
        self.pre = copy.deepcopy(enc.pre)
        self.first = _ConvKxK(enc.first, _Affine())
        aff = self.first.out_aff
        c = enc.first.conv.out_channels
        self.blocks = nn.ModuleList()
        self.down1 = nn.ModuleList()
        self.down5 = nn.ModuleList()
        skip_affs: list[_Affine] = []
        skip_pieces: list[Piece] = []
        for block, down in zip(enc.blocks, enc.downs, strict=True):
            assert isinstance(block, DenseBlock) and isinstance(down, nn.Sequential)
            fb = _FusedDense(block, c, aff)
            self.blocks.append(fb)
            skip_affs.append(fb.out_aff)
            skip_pieces.append(fb.out_piece)
            l1, l5 = down[0], down[1]
            assert isinstance(l1, ConvLayer) and isinstance(l5, ConvLayer)
            w, bias, a1 = _layer_parts(l1)
            fw, fbias = _fold_input(w, bias, fb.out_aff)
            # channels-last for the 5x5 stride-2 conv: about 2x faster there (measured; not for
            # the dense blocks' 3x3 convs, whose NCHW buffer writes would then be strided. Tried
            # again on an AVX2 EPYC: a lone 8->4 3x3 conv at 512x384 takes 6 ms NHWC against 19 ms
            # NCHW, but the whole step with channels-last dense layers took 647-687 ms against
            # 399-542 ms at 512x384, and 58-75 against 42-44 ms at 128x96)
            self.down1.append(_Conv1x1(fw, fbias, [fb.out_piece], relu=True, nhwc=True))
            conv = _ConvKxK(l5, a1, nhwc=True)
            self.down5.append(conv)
            aff, c = conv.out_aff, l5.conv.out_channels
        self.code_block = _FusedDense(enc.code_block, c, aff)
        self.code_aff = self.code_block.out_aff
        self.visual_decoder = _FusedDecoder(net.visual_decoder, _Affine(), skip_affs, skip_pieces)
        self.context = copy.deepcopy(net.context)  # at code resolution: cheap, run as is
        self.context_decoder = _FusedDecoder(net.context_decoder, _Affine(), None, None)
        m1, m3a, m3b, last = net.merge[0], net.merge[1], net.merge[2], net.merge[3]
        assert isinstance(m1, ConvLayer) and isinstance(last, nn.Conv2d)
        assert isinstance(m3a, ConvLayer) and isinstance(m3b, ConvLayer)
        vis_c = net.visual_decoder.out_channels
        ctx_c = net.context_decoder.out_channels
        w, bias, a_m = _layer_parts(m1)
        fw, fbias = _fold_input(w, bias, _Affine.cat([self.visual_decoder.out_aff, self.context_decoder.out_aff],
                                                     [vis_c, ctx_c]))
        assert self.visual_decoder.out_piece[0] == vis_c and self.context_decoder.out_piece[0] == ctx_c
        self.merge1 = _Conv1x1(fw, fbias, [self.visual_decoder.out_piece, self.context_decoder.out_piece],
                               relu=True)
        self.merge3a = _ConvKxK(m3a, a_m)
        self.merge3b = _ConvKxK(m3b, self.merge3a.out_aff)
        lw, lb = _fold_input(last.weight.detach(), last.bias.detach() if last.bias is not None
                             else last.weight.new_zeros(last.out_channels), self.merge3b.out_aff)
        self.classify = _Conv1x1(lw, lb, [(lw.shape[1], None)], relu=False)
        self.requires_grad_(False)
        self._levels = tuple(zip(cast(list[_FusedDense], list(self.blocks)), cast(list[_Conv1x1], list(self.down1)),
                                 cast(list[_ConvKxK], list(self.down5)), strict=True))

    # --- the artifact's interface -------------------------------------------------------------
    def encode(self, x: torch.Tensor) -> list[torch.Tensor]:
        if x.shape[0] != 1:
            per = [self.encode(x[i:i + 1]) for i in range(x.shape[0])]
            return [torch.cat([p[j] for p in per], 0) for j in range(len(per[0]))]
        x = self.pre(x)
        fb0 = self._levels[0][0]
        buf = fb0.buffer(x)
        self.first.forward(x, out=fb0.input_slot(buf))
        skips: list[torch.Tensor] = []
        for i, (block, d1, d5) in enumerate(self._levels):
            out = block.forward(buf)
            skips.append(out)
            mid = d1.forward([out])
            nxt = self._levels[i + 1][0] if i + 1 < len(self._levels) else self.code_block
            buf = nxt.buffer(mid, d5.out_size(mid.shape[-2], mid.shape[-1]))
            d5.forward(mid, out=nxt.input_slot(buf))
        code = self.code_aff.apply(self.code_block.forward(buf)[:, 1:])  # without the ones channel
        return skips + [code.contiguous()]

    def segment(self, feats: list[torch.Tensor], past_codes: torch.Tensor) -> torch.Tensor:
        if feats[-1].shape[0] != 1:
            return torch.cat([self.segment([f[i:i + 1] for f in feats], past_codes[i:i + 1])
                              for i in range(feats[-1].shape[0])], 0)
        code, skips = feats[-1], feats[:-1]
        visual = self.visual_decoder.forward(code, skips)
        if self.sequential:
            seq = torch.cat([past_codes, code.unsqueeze(1)], 1)  # B, S, C, h, w
            ctx = self.context(seq.transpose(1, 2)).squeeze(2)  # B, C', h, w
        else:
            ctx = self.context(code)
        ctx = self.context_decoder.forward(ctx.contiguous(), skips)
        m = self.merge1.forward([visual, ctx])
        m = self.merge3b.forward(self.merge3a.forward(m))
        return torch.softmax(self.classify.forward([m]), 1)

    def forward(self, seq: torch.Tensor) -> torch.Tensor:
        b, s = seq.shape[0], seq.shape[1]
        if not self.sequential:
            return self.segment(self.encode(seq[:, -1]), seq.new_zeros(b, 0))
        current, past = split_sequence(self.encode(seq.flatten(0, 1)), b, s)
        return self.segment(current, past)


def fuse_network(net: SequentialFCN) -> FusedFCN:
    """The fused twin of ``net`` (eval mode; weights are copied, ``net`` is not changed)."""
    with torch.no_grad():
        return FusedFCN(net).eval()
