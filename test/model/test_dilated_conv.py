"""The dense sub-grid form of the dilated convs (``network.dilated_conv``) is the dilated conv."""
from __future__ import annotations

import pytest
import torch
from torch import nn

from cropweed_ros.model.network import (
    ConvLayer,
    NetworkConfig,
    SequentialFCN,
    dilated_conv,
    onednn_dilated_convs,
)


@pytest.mark.parametrize("shape", [(2, 6, 5, 24, 32), (1, 6, 5, 25, 31), (3, 6, 24, 32), (1, 6, 23, 33)])
@pytest.mark.parametrize("dilation", [2, 4])
def test_dilated_conv_equals_the_dilated_conv(shape: tuple[int, ...], dilation: int) -> None:
    """Values and gradients agree for 2D and 3D (time padding 2 and 0), sizes that are and are not
    multiples of the dilation."""
    torch.manual_seed(0)
    k = 5
    sp = dilation * (k - 1) // 2
    for tpad in ((2, 0) if len(shape) == 5 else (0,)):
        if len(shape) == 5:
            conv: nn.Module = nn.Conv3d(6, 4, (5, k, k), padding=(tpad, sp, sp), dilation=(1, dilation, dilation))
        else:
            conv = nn.Conv2d(6, 4, k, padding=sp, dilation=dilation)
        x = torch.randn(*shape, requires_grad=True)
        ref = conv(x)
        got = dilated_conv(x, conv.weight, conv.bias, dilation, tpad)
        torch.testing.assert_close(got, ref, atol=2e-5, rtol=1e-5)
        g = torch.randn_like(ref)
        ga = torch.autograd.grad((ref * g).sum(), (x, conv.weight))
        gb = torch.autograd.grad((got * g).sum(), (x, conv.weight))
        for a, b in zip(ga, gb, strict=True):
            torch.testing.assert_close(b, a, atol=1e-4, rtol=1e-4)


def test_sequential_module_uses_the_dense_form_and_keeps_its_output() -> None:
    """The dilated layers of the 3D module take the dense form; switching it off gives the same
    logits (scripted too), and the state dict is the plain conv's."""
    torch.manual_seed(1)
    cfg = NetworkConfig(encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2, first_filters=8, seq_filters=8)
    net = SequentialFCN(cfg).eval()
    layers = [m for m in net.context if isinstance(m, ConvLayer)]
    assert [m.dense_dilation for m in layers] == [1, 2, 4]
    x = torch.rand(1, 5, 4, 48, 64) * 255
    with torch.no_grad():
        dense = net(x)
        scripted = torch.jit.script(net)(x)
        assert onednn_dilated_convs(net) == 2
        plain = net(x)
    torch.testing.assert_close(dense, plain, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(scripted, dense)
    assert all("dense" not in k for k in net.state_dict())
