from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from cropweed_ros.errors import InputError
from cropweed_ros.model.artifact import DeployModule, ModelMetadata
from cropweed_ros.model.inference import ModelRunner
from cropweed_ros.model.network import NetworkConfig, SequentialFCN, count_parameters, strip_canvas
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
    with pytest.raises(ValueError, match="layer_order"):
        NetworkConfig(layer_order="bn_first")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="seq_module"):
        NetworkConfig(seq_module="lstm")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="seq_gap"):
        NetworkConfig(seq_gap=-1)


def test_strip_canvas_lays_the_frames_out_along_the_drive() -> None:
    """Current code on top, the most recent keyframe below it, the oldest at the bottom, ``gap``
    empty rows between frames, and a validity channel that is 1 on frames and 0 in the gaps."""
    b, c, h, w, gap = 2, 3, 4, 5, 2
    code = torch.full((b, c, h, w), 9.0)
    past = torch.stack([torch.full((b, c, h, w), float(i)) for i in range(4)], 1)  # 0 = oldest
    canvas = strip_canvas(code, past, gap)
    assert canvas.shape == (b, c + 1, h + 4 * (h + gap), w)
    rows = canvas[0, 0, :, 0].tolist()
    valid = canvas[0, c, :, 0].tolist()
    step = h + gap
    assert rows[:h] == [9.0] * h
    for j, value in enumerate([3.0, 2.0, 1.0, 0.0], start=1):  # most recent first, downwards
        assert rows[j * step:j * step + h] == [value] * h
        assert rows[j * step - gap:j * step] == [0.0] * gap
        assert valid[j * step - gap:j * step] == [0.0] * gap
        assert valid[j * step:j * step + h] == [1.0] * h
    assert valid[:h] == [1.0] * h


def test_strip_canvas_places_frames_by_odometry() -> None:
    """Offsets in frame lengths put each past code round(offset h) rows below the current one's top;
    the current frame's rows are never overwritten; what falls outside the strip is dropped."""
    b, c, h, w, gap = 1, 1, 4, 3, 1
    code = torch.full((b, c, h, w), 9.0)
    past = torch.stack([torch.full((b, c, h, w), float(i + 1)) for i in range(4)], 1)
    rows = h + 4 * (h + gap)
    # nominal offsets reproduce the default layout exactly
    nominal = torch.tensor([[(4 - i) * (h + gap) / h for i in range(4)]])
    torch.testing.assert_close(strip_canvas(code, past, gap, nominal), strip_canvas(code, past, gap))
    # frame 3 (most recent) half over the current frame, frame 2 two frames back, frame 1 ahead,
    # frame 0 beyond the strip
    offs = torch.tensor([[100.0, -1.0, 2.0, 0.5]])
    canvas = strip_canvas(code, past, gap, offs)
    col = canvas[0, 0, :, 0].tolist()
    valid = canvas[0, c, :, 0].tolist()
    assert col[:h] == [9.0] * h  # the current frame wins where the most recent overlaps it
    assert col[h:h + 2] == [4.0, 4.0]  # the lower half of the overlapping frame (rows 2..5)
    assert col[2 * h:3 * h] == [3.0] * h  # two frames back
    assert 1.0 not in col and 2.0 not in col  # ahead / beyond the strip: dropped
    assert valid[:h + 2] == [1.0] * (h + 2) and valid[h + 2:2 * h] == [0.0] * (h - 2)
    assert len(col) == rows


def test_strip_runner_start_up_sees_the_current_frame_alone() -> None:
    """With odometry and no history, the padded slots lie on the current frame, so they add nothing:
    the same as every past slot empty. One past frame fills every slot at its own place."""
    cfg = dataclasses.replace(SMALL, seq_module="strip", seq_gap=2)
    torch.manual_seed(0)
    net = SequentialFCN(cfg).eval()
    runner = ModelRunner(DeployModule(net), ModelMetadata(network=cfg, input_width=32, input_height=32,
                                                          ground_resolution_m=0.004))
    assert runner.uses_offsets
    rng = np.random.default_rng(3)
    a, b = (rng.integers(0, 256, (32, 32, 4), dtype=np.uint8) for _ in range(2))
    code_a = runner.step(a, []).code
    feats = runner.encode(b)
    zeros = torch.zeros(1, 4, *feats[-1].shape[1:])
    with torch.no_grad():
        alone = torch.softmax(net.segment(feats, zeros, torch.full((1, 4), -9.0)), 1)[0].numpy()
        one = torch.softmax(net.segment(feats, torch.cat([zeros[:, :3], code_a.unsqueeze(1)], 1),
                                        torch.tensor([[-9.0, -9.0, -9.0, 1.25]])), 1)[0].numpy()
    np.testing.assert_allclose(runner.segment(feats, [], []), alone, atol=1e-6)
    np.testing.assert_allclose(runner.segment(feats, [code_a], [1.25]), one, atol=1e-6)
    assert np.abs(runner.segment(feats, [code_a], [1.25]) - runner.segment(feats, [code_a], [3.0])).max() > 1e-5
    with pytest.raises(InputError, match="past offsets"):
        runner.segment(feats, [code_a], [1.0, 2.0])


def test_strip_module_uses_the_history_and_keeps_the_shapes() -> None:
    cfg = dataclasses.replace(SMALL, seq_module="strip", seq_gap=1)
    torch.manual_seed(0)
    net = SequentialFCN(cfg).eval()
    seq = torch.rand(2, 5, 4, 32, 48) * 255
    other = seq.clone()
    other[:, :4] = torch.rand(2, 4, 4, 32, 48) * 255
    with torch.no_grad():
        out = net(seq)
        assert out.shape == (2, 3, 32, 48)
        assert (out - net(other)).abs().max() > 1e-4  # the history reaches the current frame
        # the baseline's context does not change with the module kind
        base = dataclasses.replace(cfg, sequential=False)
        assert count_parameters(SequentialFCN(base)) == count_parameters(
            SequentialFCN(dataclasses.replace(SMALL, sequential=False)))


@pytest.mark.parametrize("seq_module", ["conv3d", "strip"])
@pytest.mark.parametrize("layer_order", ["paper", "conv_bn_relu"])
def test_cached_equals_full_recomputation(layer_order: str, seq_module: str) -> None:
    """The node's cached path equals a full recomputation (for ``strip`` also with offsets)."""
    cfg = dataclasses.replace(SMALL, layer_order=layer_order, seq_module=seq_module, seq_gap=2)  # type: ignore[arg-type]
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
            offs = [4.4, 3.3, 2.2, 1.1]
            torch.testing.assert_close(torch.from_numpy(runner.step(img, codes[-5:-1], offs).probs),
                                       torch.from_numpy(runner.full(frames[i - 4:i + 1], offs)),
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
            reach[context] = (net.context_of(moved, no_past, None)
                              - net.context_of(code, no_past, None)).abs().amax(1)[0]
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


def test_lattice_layer_finds_the_spacing_and_phase_along_the_strip() -> None:
    """On evidence that is 1 every 12 rows from row 5 in one column (plants at a regular distance),
    the phase agreement is highest on those rows and on their continuation where nothing was seen,
    and lowest half a spacing away; the confidence is higher in that column than in a column of
    irregular evidence."""
    from cropweed_ros.model.network import LatticeLayer
    torch.manual_seed(0)
    layer = LatticeLayer(1, 1, (7.0, 19.0, 49))
    with torch.no_grad():
        layer.evidence.weight.fill_(20.0)
        layer.evidence.bias.fill_(-10.0)  # e = sigmoid(20 x - 10): ~1 where x = 1, ~0 where x = 0
    r, w = 96, 11
    x = torch.zeros(1, 1, r, w)
    x[0, 0, 5:72:12, 2] = 1.0  # a regular row, seen up to row 72
    rng = np.random.default_rng(0)
    x[0, 0, torch.from_numpy(rng.choice(r, 6, replace=False)), 9] = 1.0  # irregular plants
    valid = torch.ones(1, 1, r, w)
    valid[:, :, 72:] = 0.0
    with torch.no_grad():
        e = torch.sigmoid(layer.evidence(x)) * valid
        y = torch.arange(r, dtype=torch.float32)
        omega = layer.omega(x)
        ph = omega.unsqueeze(1) * y.unsqueeze(0)
        ac = torch.einsum("bgrw,kr->bgkw", e, torch.cos(ph))
        asn = torch.einsum("bgrw,kr->bgkw", e, torch.sin(ph))
    assert abs(float(2 * math.pi / omega[torch.hypot(ac, asn)[0, 0, :, 2].argmax()]) - 12.0) < 0.3
    feats: dict[str, torch.Tensor] = {}
    layer.mix.register_forward_hook(lambda _m, inp, _o: feats.update(cat=inp[0].detach()))
    with torch.no_grad():
        layer(x, valid)
    agree, conf = feats["cat"][0, 1, :, 2], feats["cat"][0, 2]
    assert float(agree[77]) > 0.8 and float(agree[83]) < -0.5  # row 77 = 5 + 6 x 12, unseen; 83 half-way
    assert float(agree[41]) > 0.8 and float(agree[47]) < -0.5
    assert float(conf[0, 2]) > float(conf[0, 9]) + 0.1


def test_lattice_strip_model_fused_and_scripted_equal_eager(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from cropweed_ros.model.artifact import export_model, load_artifact
    from cropweed_ros.model.fused import fuse_network
    cfg = dataclasses.replace(SMALL, seq_module="strip", seq_gap=2, seq_lattice=2)
    torch.manual_seed(0)
    net = SequentialFCN(cfg).eval()
    x = torch.rand(1, 5, 4, 32, 48) * 255
    offs = torch.tensor([[5.1, 3.9, 2.5, 1.2]])
    with torch.no_grad():
        ref = torch.softmax(net(x, offs), 1)
        torch.testing.assert_close(fuse_network(net)(x, offs), ref, atol=1e-5, rtol=0)
        module, meta = load_artifact(export_model(net, ModelMetadata(network=cfg, input_width=48, input_height=32,
                                                                     ground_resolution_m=0.004), tmp_path / "m.pt"))
        torch.testing.assert_close(module(x, offs), ref)
    assert meta.network.seq_lattice == 2
    with pytest.raises(ValueError, match="seq_lattice"):
        NetworkConfig(seq_lattice=2)
