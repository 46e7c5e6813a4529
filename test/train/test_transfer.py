"""init_from into a network of other input channels or class order (train/transfer.py): the mapped
model on RGB equals the RGB+NIR source on R, G, B, NIR=G (NIR folded into G), head rows follow the
class names, and every other difference is still refused."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from cropweed_ros.errors import ConfigError
from cropweed_ros.model.artifact import ModelMetadata, export_model
from cropweed_ros.model.network import NetworkConfig, SequentialFCN
from cropweed_ros.train.loop import initial_weights
from cropweed_ros.train.transfer import FIRST_CONV, head_key, map_state_dict

NET4 = NetworkConfig(in_channels=4, sequential=False, encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2,
                     growth=4, first_filters=8, seq_filters=8)
NET3 = dataclasses.replace(NET4, in_channels=3)


def seeded(cfg: NetworkConfig, seed: int = 0) -> SequentialFCN:
    torch.manual_seed(seed)
    net = SequentialFCN(cfg)
    with torch.no_grad():  # non-trivial BatchNorm statistics, so that eval mode is not the identity
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.2, 0.2)
                m.running_var.uniform_(0.5, 1.5)
    return net.eval().double()


def rgb(seed: int = 1) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return (torch.rand((2, 1, 3, 32, 48), generator=g) * 255).double()


@pytest.fixture(scope="module")
def artifact4(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, SequentialFCN]:
    net = seeded(NET4)
    meta = ModelMetadata(network=NET4, input_width=48, input_height=32, ground_resolution_m=0.004)
    path = export_model(net.float(), meta, tmp_path_factory.mktemp("src") / "m.pt")
    return path, net.double()


def test_rgb_model_from_rgbn_folds_nir_into_g(artifact4: tuple[Path, SequentialFCN]) -> None:
    path, src = artifact4
    notes: list[str] = []
    weights = initial_weights(path, NET3, notes)
    dst = SequentialFCN(NET3)
    dst.load_state_dict(weights, strict=True)
    dst = dst.eval().double()
    assert notes == ["first convolution R+G+B+NIR -> R+G+B: NIR weights folded into G"]
    w4, w3 = src.state_dict()[FIRST_CONV], dst.state_dict()[FIRST_CONV]
    torch.testing.assert_close(w3[:, [0, 2]], w4[:, [0, 2]])
    torch.testing.assert_close(w3[:, 1], w4[:, 1] + w4[:, 3])
    x = rgb()
    with torch.no_grad():
        theirs = src(torch.cat([x, x[:, :, 1:2]], 2))   # R, G, B, NIR = G
        ours = dst(x)
    # equal up to the float32 rounding of the summed G + NIR weights (the network runs in float64 here)
    torch.testing.assert_close(ours, theirs, rtol=1e-6, atol=1e-6)


def test_head_rows_follow_the_class_names() -> None:
    src = seeded(NET3, 3)
    dst = SequentialFCN(NET3).double()
    order = ("weed", "soil", "crop")          # the source's output order
    mapped, notes = map_state_dict(src.state_dict(), dst.state_dict(), src_classes=order,
                                   dst_classes=("soil", "crop", "weed"))
    assert notes == ["head rows by class name: soil <- row 1, crop <- row 2, weed <- row 0"]
    dst.load_state_dict(mapped, strict=True)
    dst.eval()
    with torch.no_grad():
        theirs, ours = src(rgb()), dst(rgb())
    torch.testing.assert_close(ours, theirs[:, [1, 2, 0]], rtol=0, atol=0)
    assert head_key(dst.state_dict()) == "merge.3"


def test_a_new_class_keeps_its_fresh_row() -> None:
    src, dst = seeded(NET3, 3), SequentialFCN(NET3).double()
    fresh = {k: v.clone() for k, v in dst.state_dict().items()}
    mapped, notes = map_state_dict(src.state_dict(), fresh, src_classes=("soil", "vegetation", "weed"))
    assert notes[-1].endswith("; crop fresh")
    torch.testing.assert_close(mapped["merge.3.weight"][1], fresh["merge.3.weight"][1])
    torch.testing.assert_close(mapped["merge.3.weight"][2], src.state_dict()["merge.3.weight"][0 + 2])


def test_other_differences_are_refused(artifact4: tuple[Path, SequentialFCN]) -> None:
    path, _ = artifact4
    with pytest.raises(ConfigError, match="network differs from the config's in first_filters"):
        initial_weights(path, dataclasses.replace(NET3, first_filters=16))
    with pytest.raises(ConfigError, match="cannot map 1 input channels"):
        initial_weights(path, dataclasses.replace(NET3, in_channels=1))
