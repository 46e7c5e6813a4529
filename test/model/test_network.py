from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from cropweed_ros.model.artifact import DeployModule, ModelMetadata
from cropweed_ros.model.inference import ModelRunner
from cropweed_ros.model.network import NetworkConfig, SequentialFCN, count_parameters
from cropweed_ros.model.profile import count_macs

SMALL = NetworkConfig(encoder_layers=(2, 2, 2), decoder_layers=(2, 2, 2), code_layers=2)


@pytest.mark.parametrize("sequential", [True, False])
@pytest.mark.parametrize("size", [(64, 48), (96, 64), (32, 128)])
def test_output_shapes(sequential: bool, size: tuple[int, int]) -> None:
    w, h = size
    net = SequentialFCN(dataclasses.replace(SMALL, sequential=sequential)).eval()
    with torch.no_grad():
        out = net(torch.rand(2, SMALL.seq_len, 4, h, w) * 255)
    assert out.shape == (2, 3, h, w)


def test_rgb_only_model() -> None:
    net = SequentialFCN(dataclasses.replace(SMALL, in_channels=3)).eval()
    with torch.no_grad():
        assert net(torch.rand(1, 5, 3, 32, 32)).shape == (1, 3, 32, 32)


def test_default_parameter_counts_are_comparable() -> None:
    seq = count_parameters(SequentialFCN(NetworkConfig()))
    base = count_parameters(SequentialFCN(NetworkConfig(sequential=False)))
    print(f"parameters: sequential {seq:,}, baseline {base:,}")
    assert 250_000 < seq < 450_000
    assert abs(seq - base) / seq < 0.02


def test_paper_structure() -> None:
    net = SequentialFCN(NetworkConfig())
    convs3d = [m for m in net.context.modules() if isinstance(m, torch.nn.Conv3d)]
    assert [c.kernel_size for c in convs3d] == [(5, 5, 5), (5, 7, 7), (5, 9, 9)]
    assert [c.dilation for c in convs3d] == [(1, 1, 1), (1, 2, 2), (1, 4, 4)]
    assert all(c.out_channels == 16 for c in convs3d)
    assert net.encoder.first.conv.out_channels == 32 and net.encoder.first.conv.kernel_size == (5, 5)
    downs = [m for m in net.encoder.modules() if isinstance(m, torch.nn.Conv2d) and m.stride == (2, 2)]
    assert len(downs) == 4 and all(d.kernel_size == (5, 5) for d in downs)
    ups = [m for m in net.modules() if isinstance(m, torch.nn.ConvTranspose2d)]
    assert all(u.kernel_size == (2, 2) and u.stride == (2, 2) for u in ups)


def test_mac_counts() -> None:
    macs = count_macs(SequentialFCN(NetworkConfig()), 512, 384)
    assert 4e9 < macs["cached"] < 7e9
    assert 2.4 < macs["naive"] / macs["cached"] < 3.0


def test_rejects_bad_config() -> None:
    with pytest.raises(ValueError, match="seq_len"):
        NetworkConfig(seq_len=4)
    with pytest.raises(ValueError, match="same"):
        NetworkConfig(encoder_layers=(2, 2), decoder_layers=(2,))


def test_cached_equals_full_recomputation() -> None:
    """The node's cached path equals a full recomputation."""
    cfg = SMALL
    torch.manual_seed(0)
    net = SequentialFCN(cfg)
    # non-trivial BatchNorm statistics, then eval
    net.train()
    with torch.no_grad():
        net(torch.rand(2, 5, 4, 32, 48) * 255)
    runner = ModelRunner(DeployModule(net), ModelMetadata(network=cfg, input_width=48, input_height=32,
                                                          ground_resolution_m=0.004))
    rng = np.random.default_rng(1)
    frames = [rng.integers(0, 256, (32, 48, 4), dtype=np.uint8) for _ in range(7)]
    codes: list[torch.Tensor] = []
    for i, img in enumerate(frames):
        step = runner.step(img, codes)
        codes.append(step.code)
        if i >= 4:
            full = runner.full(frames[i - 4:i + 1])
            torch.testing.assert_close(torch.from_numpy(step.probs), torch.from_numpy(full),
                                       atol=1e-5, rtol=1e-4)


def test_startup_policy_pads_with_oldest_code() -> None:
    torch.manual_seed(0)
    net = SequentialFCN(SMALL)
    runner = ModelRunner(DeployModule(net), ModelMetadata(network=SMALL, input_width=32, input_height=32,
                                                          ground_resolution_m=0.004))
    rng = np.random.default_rng(2)
    a, b = (rng.integers(0, 256, (32, 32, 4), dtype=np.uint8) for _ in range(2))
    # no history: as if the sequence were five copies of the current frame
    torch.testing.assert_close(torch.from_numpy(runner.step(b, []).probs),
                               torch.from_numpy(runner.full([b] * 5)), atol=1e-5, rtol=1e-4)
    # one earlier frame: it fills every missing slot
    code_a = runner.step(a, []).code
    torch.testing.assert_close(torch.from_numpy(runner.step(b, [code_a]).probs),
                               torch.from_numpy(runner.full([a, a, a, a, b])), atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("context", ["module", "pointwise"])
def test_baseline_context_parameters_match_the_sequential_module(context: str) -> None:
    seq = count_parameters(SequentialFCN(NetworkConfig(encoder_layers=(4, 4), decoder_layers=(4, 4))))
    base = count_parameters(SequentialFCN(NetworkConfig(encoder_layers=(4, 4), decoder_layers=(4, 4),
                                                        sequential=False, baseline_context=context)))
    print(f"parameters: sequential {seq:,}, baseline ({context}) {base:,}")
    assert abs(seq - base) / seq < 0.1


def test_pointwise_baseline_context_has_no_spatial_reach() -> None:
    """The 'pointwise' baseline's context convs see one code cell; the 'module' ones reach 10 cells."""
    torch.manual_seed(0)
    reach = {}
    for context in ("module", "pointwise"):
        net = SequentialFCN(dataclasses.replace(SMALL, sequential=False, baseline_context=context)).eval()
        code = torch.rand(1, net.code_channels, 24, 32)
        moved = code.clone()
        moved[0, :, 0, 0] += 5.0
        no_past = code.unsqueeze(1)[:, :0]  # (1, 0, C, h, w): the baseline reads no history
        with torch.no_grad():
            reach[context] = (net.context_of(moved, no_past) - net.context_of(code, no_past)).abs().amax(1)[0]
    assert reach["pointwise"][0, 0] > 0
    assert float(reach["pointwise"].flatten()[1:].abs().max()) == 0.0
    assert float(reach["module"][10, 10]) > 0


def test_baseline_context_is_checked() -> None:
    with pytest.raises(ValueError, match="baseline_context"):
        NetworkConfig(baseline_context="wide")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="for the baseline"):
        NetworkConfig(sequential=True, baseline_context="pointwise")


def test_baseline_ignores_history() -> None:
    cfg = dataclasses.replace(SMALL, sequential=False)
    runner = ModelRunner(DeployModule(SequentialFCN(cfg)),
                         ModelMetadata(network=cfg, input_width=32, input_height=32, ground_resolution_m=0.004))
    img = np.full((32, 32, 4), 7, np.uint8)
    img[5:9, 5:9] = 200
    other = runner.step(np.flipud(img).copy(), []).code
    np.testing.assert_allclose(runner.step(img, []).probs, runner.step(img, [other] * 4).probs)


