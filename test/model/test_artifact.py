from __future__ import annotations

import dataclasses
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from cropweed_ros.errors import ConfigError, MetadataMismatchError, ModelLoadError
from cropweed_ros.model.artifact import (
    DeployModule,
    ModelMetadata,
    export_model,
    load_artifact,
    read_metadata,
)
from cropweed_ros.model.inference import InferenceOptions, ModelRunner, model_input_size
from cropweed_ros.model.network import NetworkConfig, SequentialFCN
from cropweed_ros.types import CameraModel

CFG = NetworkConfig(encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2)


def _meta(cfg: NetworkConfig = CFG) -> ModelMetadata:
    return ModelMetadata(network=cfg, input_width=64, input_height=48, ground_resolution_m=0.004,
                         training={"data": "unit test"})


@pytest.fixture()
def artifact(tmp_path: Path) -> tuple[Path, SequentialFCN]:
    torch.manual_seed(0)
    net = SequentialFCN(CFG)
    return export_model(net, _meta(), tmp_path / "m.pt"), net


def test_scripted_equals_eager(artifact: tuple[Path, SequentialFCN]) -> None:
    path, net = artifact
    module, meta = load_artifact(path)
    eager = DeployModule(net.eval())
    seq = torch.rand(1, 5, 4, 48, 64) * 255
    with torch.no_grad():
        torch.testing.assert_close(module(seq), eager(seq))
        feats_s, feats_e = module.encode(seq[:, -1]), eager.encode(seq[:, -1])
        past = torch.stack([feats_e[-1]] * 4, 1)
        torch.testing.assert_close(module.segment(feats_s, past), eager.segment(feats_e, past))
    assert meta.training["data"] == "unit test"


def test_metadata_round_trip(artifact: tuple[Path, SequentialFCN]) -> None:
    meta = read_metadata(artifact[0])
    assert meta.network == CFG
    assert meta.channels == ("R", "G", "B", "NIR") and meta.classes == ("soil", "crop", "weed")
    assert meta.created and meta.package_version
    assert ModelMetadata.from_json(meta.to_json()) == meta


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ModelLoadError, match="no such model file"):
        load_artifact(tmp_path / "nope.pt")


def test_corrupt_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a zip at all")
    with pytest.raises(ModelLoadError, match="corrupt"):
        load_artifact(bad)


def test_truncated_file(artifact: tuple[Path, SequentialFCN], tmp_path: Path) -> None:
    data = artifact[0].read_bytes()
    cut = tmp_path / "cut.pt"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelLoadError, match="cut.pt"):
        load_artifact(cut)


def test_plain_torchscript_without_metadata(tmp_path: Path) -> None:
    p = tmp_path / "plain.pt"
    torch.jit.save(torch.jit.script(torch.nn.Linear(2, 2)), str(p))
    with pytest.raises(ModelLoadError, match="not a cropweed_ros model"):
        read_metadata(p)


def _rewrite_metadata(src: Path, dst: Path, change: dict) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename.endswith("extra/metadata.json"):
                meta = json.loads(data)
                meta.update(change)
                data = json.dumps(meta).encode()
            zout.writestr(item, data)


@pytest.mark.parametrize("change, match", [
    ({"format_version": 99}, "format_version 99 is not supported"),
    ({"format": "something.else"}, "format is 'something.else'"),
    ({"channels": ["R", "G", "B"]}, "do not match in_channels"),
    ({"surprise": 1}, "unknown key"),
    ({"input_width": 50}, "multiples of 4"),
])
def test_invalid_metadata(artifact: tuple[Path, SequentialFCN], tmp_path: Path, change: dict, match: str) -> None:
    dst = tmp_path / "edited.pt"
    _rewrite_metadata(artifact[0], dst, change)
    with pytest.raises(ModelLoadError, match=match):
        read_metadata(dst)


def test_expectations_mismatch(artifact: tuple[Path, SequentialFCN]) -> None:
    with pytest.raises(MetadataMismatchError, match="takes 4 channels"):
        load_artifact(artifact[0], expect_channels=3)
    with pytest.raises(MetadataMismatchError, match="sequential model"):
        load_artifact(artifact[0], expect_sequential=False)


def test_export_refuses_wrong_metadata(tmp_path: Path) -> None:
    other = dataclasses.replace(CFG, growth=6)
    with pytest.raises(MetadataMismatchError, match="does not describe"):
        export_model(SequentialFCN(CFG), _meta(other), tmp_path / "x.pt")


def test_runner_input_checks(artifact: tuple[Path, SequentialFCN]) -> None:
    runner = ModelRunner.from_artifact(artifact[0])
    with pytest.raises(Exception, match="needs \\(H, W, 4\\)"):
        runner.step(np.zeros((48, 64, 3), np.uint8), [])
    with pytest.raises(Exception, match="not a multiple of 4"):
        runner.step(np.zeros((50, 64, 4), np.uint8), [])


def test_model_input_size_matches_ground_resolution() -> None:
    meta = dataclasses.replace(_meta(NetworkConfig()), input_width=512, input_height=384,
                               ground_resolution_m=0.001)
    bonirob = CameraModel(1296, 966, 2150.04, 2150.04, 649.23, 480.68)
    w, h = model_input_size(bonirob, 0.85, meta)
    assert (w, h) == (512, 384)  # the paper: ~1 mm/px at 512x384
    half = bonirob.scaled(648, 483)
    assert model_input_size(half, 0.85, meta) == (512, 384)


@pytest.mark.parametrize("options", [InferenceOptions(), InferenceOptions(backend="eager"),
                                     InferenceOptions(backend="fused"), InferenceOptions(backend="script"),
                                     InferenceOptions(backend="eager", channels_last=True)])
def test_inference_paths_agree_with_fp32(artifact: tuple[Path, SequentialFCN], options: InferenceOptions) -> None:
    """Every exact path matches the TorchScript fp32 graph; cached codes stay interchangeable."""
    ref = ModelRunner.from_artifact(artifact[0], options=InferenceOptions(backend="script"))
    run = ModelRunner.from_artifact(artifact[0], options=options)
    rng = np.random.default_rng(3)
    imgs = [rng.integers(0, 256, (48, 64, 4), dtype=np.uint8) for _ in range(5)]
    codes = [run.encode(im)[-1] for im in imgs[:4]]
    np.testing.assert_allclose(run.step(imgs[4], codes).probs, ref.full(imgs), atol=1e-4)


def test_bf16_path_on_the_shipped_model_within_its_bound() -> None:
    """bf16 autocast is offered (not default): on simulator frames labels agree >= 99.5 % and
    probabilities move by at most BF16_MAX_ABS_PROB (measured 0.10-0.29, see `cropweed bench --paths`)."""
    from cropweed_ros.commands.bench import sim_frames
    from cropweed_ros.model import default_model_path
    from cropweed_ros.model.bench import BF16_MAX_ABS_PROB
    path = default_model_path()
    ref = ModelRunner.from_artifact(path)
    run = ModelRunner.from_artifact(path, options=InferenceOptions(backend="eager", precision="bf16",
                                                                   channels_last=True))
    for img in sim_frames(ref.meta.input_width, ref.meta.input_height, 3):
        a, b = ref.step(img, []).probs, run.step(img, []).probs
        assert np.abs(a - b).max() <= BF16_MAX_ABS_PROB
        assert (a.argmax(0) == b.argmax(0)).mean() >= 0.995


def test_inference_options_validation() -> None:
    with pytest.raises(ConfigError, match="precision"):
        InferenceOptions(precision="fp8")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="backend"):
        InferenceOptions(backend="onnx")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="runs fp32 only"):
        InferenceOptions(backend="script", precision="bf16")
    with pytest.raises(ConfigError, match="runs fp32 only"):
        InferenceOptions(backend="fused", channels_last=True)
    assert InferenceOptions().resolved("cpu").backend == "fused"
    assert InferenceOptions().resolved("cuda").backend == "script"
    assert InferenceOptions(precision="bf16").resolved("cpu").backend == "eager"


def test_allocator_tuning_on_glibc() -> None:
    import platform

    from cropweed_ros.model.inference import tune_allocator
    if platform.system() == "Linux" and platform.libc_ver()[0] == "glibc":
        assert tune_allocator()


def test_export_from_an_artifact_keeps_weights_and_metadata(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`cropweed export --artifact` writes the same model scripted with this code: same metadata
    (plus a `reexported` note), same outputs on every backend; other options are refused with it."""
    from cropweed_ros.cli import main
    torch.manual_seed(3)
    meta = ModelMetadata(network=CFG, input_width=64, input_height=48, ground_resolution_m=0.004,
                         training={"steps": 7})
    src = export_model(SequentialFCN(CFG), meta, tmp_path / "a.pt")
    out = tmp_path / "b.pt"
    assert main(["export", "--artifact", str(src), "--out", str(out)]) == 0
    new = read_metadata(out)
    assert new.training["steps"] == 7 and "a.pt" in new.training["reexported"]
    assert dataclasses.replace(new, training=meta.training) == dataclasses.replace(read_metadata(src))
    image = np.random.default_rng(0).integers(0, 255, (48, 64, 4), dtype=np.uint8)
    for backend in ("script", "eager"):
        a = ModelRunner.from_artifact(src, options=InferenceOptions(backend=backend))
        b = ModelRunner.from_artifact(out, options=InferenceOptions(backend=backend))
        np.testing.assert_allclose(b.step(image, []).probs, a.step(image, []).probs, atol=1e-5)
    assert main(["export", "--artifact", str(src), "--out", str(out), "--width", "32"]) != 0
    assert "--artifact" in capsys.readouterr().err


@pytest.mark.parametrize("key, neutral, other", [("seq_module", "conv3d", "strip"), ("dropout", 0.0, 0.33),
                                                 ("layer_order", "paper", "conv_bn_relu"),
                                                 ("seq_periods", [7.0, 19.0, 49], [5.0, 19.0, 49])])
def test_metadata_of_an_earlier_version_loads_unless_it_used_a_retired_option(
        artifact: tuple[Path, SequentialFCN], key: str, neutral: object, other: object) -> None:
    """The shipped artifacts name options since retired, at their neutral values: those load; an
    artifact that used another value needs the version that had the option."""
    path, _ = artifact
    data = json.loads(read_metadata(path).to_json())
    data["network"][key] = neutral
    assert ModelMetadata.from_json(json.dumps(data)) == read_metadata(path)
    data["network"][key] = other
    with pytest.raises(ConfigError, match=f"network.{key} = .* no longer has .*research-variants"):
        ModelMetadata.from_json(json.dumps(data), "old.pt")
