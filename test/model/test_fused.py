"""The fused CPU path (model/fused.py) computes what the eager network computes."""
from __future__ import annotations

import dataclasses

import pytest
import torch

from cropweed_ros.model.fused import FusedFCN, _BorderFix, fuse_network
from cropweed_ros.model.network import NetworkConfig, SequentialFCN

SMALL = NetworkConfig(encoder_layers=(2, 3, 2), decoder_layers=(2, 3, 2), code_layers=2)
ATOL = 1e-5  # probabilities; fp32 rounding of folded weights only


def _trained_like(cfg: NetworkConfig, seed: int = 0) -> SequentialFCN:
    """A network whose BatchNorms are far from identity (large shifts make the border fix matter)."""
    torch.manual_seed(seed)
    net = SequentialFCN(cfg).eval()
    for m in net.modules():
        if isinstance(m, (torch.nn.BatchNorm2d, torch.nn.BatchNorm3d)):
            assert m.running_mean is not None and m.running_var is not None
            m.running_mean.uniform_(-1, 1)
            m.running_var.uniform_(0.3, 2.0)
            m.weight.data.uniform_(-1.5, 1.5)
            m.bias.data.uniform_(-1.0, 1.0)
    return net


def _reference(net: SequentialFCN, x: torch.Tensor, past: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    feats = net.encode(x)
    return feats[-1], torch.softmax(net.segment(feats, past), 1)


@pytest.mark.parametrize("sequential", [True, False])
@pytest.mark.parametrize("size", [(64, 32), (48, 80), (16, 16)])
def test_fused_matches_eager(sequential: bool, size: tuple[int, int]) -> None:
    cfg = dataclasses.replace(SMALL, sequential=sequential)
    net = _trained_like(cfg)
    fused = fuse_network(net)
    w, h = size
    x = torch.rand(1, 4, h, w) * 255
    with torch.inference_mode():
        code_ref = net.encode(x)[-1]
        past = torch.randn(1, max(net.seq_len - 1, 0), *code_ref.shape[1:])
        code, probs = _reference(net, x, past)
        feats = fused.encode(x)
        torch.testing.assert_close(feats[-1], code, atol=1e-4, rtol=1e-4)  # codes are true values
        torch.testing.assert_close(fused.segment(feats, past), probs, atol=ATOL, rtol=0)


@pytest.mark.parametrize("full_add_max", [0, 10**9])
def test_border_fix_bands_equal_full_add(monkeypatch: pytest.MonkeyPatch, full_add_max: int) -> None:
    """Both ways of applying the correction (band slices for large maps, one add for small)."""
    monkeypatch.setattr(_BorderFix, "FULL_ADD_MAX", full_add_max)
    net = _trained_like(SMALL, seed=4)
    fused = fuse_network(net)
    x = torch.rand(1, 4, 48, 64) * 255
    with torch.inference_mode():
        past = torch.zeros(1, net.seq_len - 1, *net.encode(x)[-1].shape[1:])
        _, ref = _reference(net, x, past)
        torch.testing.assert_close(fused.segment(fused.encode(x), past), ref, atol=ATOL, rtol=0)


@pytest.mark.parametrize("change", [{"in_channels": 3}, {"in_channels": 1, "seq_len": 3},
                                    {"growth": 6, "first_filters": 24}])
def test_fused_follows_the_architecture(change: dict[str, object]) -> None:
    cfg = dataclasses.replace(SMALL, **change)  # type: ignore[arg-type]
    net = _trained_like(cfg, seed=5)
    fused = fuse_network(net)
    x = torch.rand(1, cfg.in_channels, 32, 48) * 255
    with torch.inference_mode():
        past = torch.randn(1, net.seq_len - 1, *net.encode(x)[-1].shape[1:])
        _, ref = _reference(net, x, past)
        torch.testing.assert_close(fused.segment(fused.encode(x), past), ref, atol=ATOL, rtol=0)


def test_fused_batches_and_full_recomputation() -> None:
    net = _trained_like(SMALL, seed=1)
    fused = fuse_network(net)
    seq = torch.rand(2, net.seq_len, 4, 32, 48) * 255
    with torch.inference_mode():
        torch.testing.assert_close(fused(seq), torch.softmax(net(seq), 1), atol=ATOL, rtol=0)
        x = seq[:, -1]
        feats = fused.encode(x)
        one = fused.encode(x[1:])
        torch.testing.assert_close(feats[-1][1:], one[-1])


def test_border_fix_is_what_makes_the_fold_exact(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without the border correction the folded BN shifts leak into the edge pixels."""
    net = _trained_like(SMALL, seed=2)
    x = torch.rand(1, 4, 32, 32) * 255
    with torch.inference_mode():
        _, ref = _reference(net, x, torch.zeros(1, net.seq_len - 1, *net.encode(x)[-1].shape[1:]))
        past = torch.zeros(1, net.seq_len - 1, *net.encode(x)[-1].shape[1:])
        good = fuse_network(net)
        torch.testing.assert_close(good.segment(good.encode(x), past), ref, atol=ATOL, rtol=0)
        monkeypatch.setattr(_BorderFix, "apply", lambda self, y, h, w: None)
        bad = fuse_network(net)
        err = (bad.segment(bad.encode(x), past) - ref).abs()
    assert err.max() > 1e-3
    assert err[..., 4:-4, 4:-4].max() < err.max()  # the damage is at the border


def test_fuse_does_not_touch_the_network() -> None:
    net = _trained_like(SMALL, seed=3)
    before = {k: v.clone() for k, v in net.state_dict().items()}
    fused = fuse_network(net)
    assert isinstance(fused, FusedFCN)
    for k, v in net.state_dict().items():
        torch.testing.assert_close(v, before[k], atol=0, rtol=0)
    assert not any(p.requires_grad for p in fused.parameters())


def test_fused_default_on_the_shipped_model_within_tolerance() -> None:
    """The default CPU path on the shipped model and simulator frames, against eager fp32, with the
    tolerance `cropweed bench --paths` applies (it is in fact ~1e-6)."""
    import numpy as np

    from cropweed_ros.commands.bench import sim_frames
    from cropweed_ros.model import default_model_path
    from cropweed_ros.model.bench import TOLERANCE
    from cropweed_ros.model.inference import InferenceOptions, ModelRunner
    path = default_model_path()
    ref = ModelRunner.from_artifact(path, options=InferenceOptions(backend="eager"))
    run = ModelRunner.from_artifact(path)
    assert run.options.backend == "fused"
    codes_a: list[torch.Tensor] = []
    codes_b: list[torch.Tensor] = []
    for img in sim_frames(ref.meta.input_width, ref.meta.input_height, 4):
        a, b = ref.step(img, codes_a), run.step(img, codes_b)
        assert np.abs(a.probs - b.probs).max() <= min(TOLERANCE["max_abs_prob"], 1e-4)
        assert (a.labels == b.labels).mean() >= TOLERANCE["label_agreement"]
        codes_a, codes_b = (codes_a + [a.code])[-4:], (codes_b + [b.code])[-4:]
