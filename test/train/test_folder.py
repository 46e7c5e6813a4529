"""A user's own labelled folder trains without surgery: single RGB images named NNN_image.png /
NNN_annotation.png, no calibration (mm/px given), no odometry -> a 3-channel baseline whose
validation avg F1 beats the one-class score, and a model.pt that loads and segments RGB images.
Also: the CLI options that point training at such a folder, the dataset branch of the training
stream (seeded hold-out, channel and sequence checks) and what ``cropweed evaluate`` scores."""
from __future__ import annotations

import argparse
import dataclasses
import json
import re
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from cropweed_ros.commands import evaluate as eval_commands
from cropweed_ros.commands import train as train_commands
from cropweed_ros.data import bonirob as br
from cropweed_ros.data.dataset import LabelledDataset, write_annotation, write_labelled_dataset
from cropweed_ros.errors import ConfigError, DatasetError, InputError
from cropweed_ros.eval.metric import ObjectMetric
from cropweed_ros.model.artifact import ModelMetadata, channels_for, export_model, read_metadata
from cropweed_ros.model.inference import ModelRunner
from cropweed_ros.model.network import NetworkConfig, SequentialFCN
from cropweed_ros.train.config import DataConfig, OptimConfig, TrainConfig, config_with_overrides
from cropweed_ros.train.data import TrainStream, dataset_drive
from cropweed_ros.train.loop import TrainResult, train
from cropweed_ros.types import CameraMount, ClassId, Frame, Pose2D

W, H = 64, 48
MM_PER_PX = 4.0
#: the tiny network of conftest.py's tiny_config, RGB-only baseline
RGB_NET = NetworkConfig(in_channels=3, sequential=False, encoder_layers=(2, 2), decoder_layers=(2, 2),
                        code_layers=2, growth=4, first_filters=8, seq_filters=8)


def field_image(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Brown noisy soil, 1-3 green crop discs (r 6-8 px), 2-4 magenta weed squares (4-5 px)."""
    img = np.clip(rng.normal((120, 85, 55), 14, (H, W, 3)), 0, 255).astype(np.uint8)
    labels = np.zeros((H, W), np.uint8)
    for _ in range(int(rng.integers(1, 4))):
        cx, cy, r = int(rng.integers(8, W - 8)), int(rng.integers(8, H - 8)), int(rng.integers(6, 9))
        cv2.circle(labels, (cx, cy), r, int(ClassId.CROP), -1)
    for _ in range(int(rng.integers(2, 5))):
        s = int(rng.integers(4, 6))
        x, y = int(rng.integers(0, W - s)), int(rng.integers(0, H - s))
        labels[y:y + s, x:x + s] = ClassId.WEED
    img[labels == ClassId.CROP] = np.clip(rng.normal((40, 170, 40), 12, (int((labels == 1).sum()), 3)), 0, 255)
    img[labels == ClassId.WEED] = np.clip(rng.normal((200, 40, 190), 12, (int((labels == 2).sum()), 3)), 0, 255)
    return img, labels


def make_folder(root: Path, n: int = 24, seed: int = 0) -> Path:
    """``n`` single images side by side with their annotations; no calibration, stamps or odometry."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        img, labels = field_image(rng)
        br.write_rgbn(img, root / f"{i:03d}_image.png", None)
        write_annotation(labels, root / f"{i:03d}_annotation.png")
    return root


def folder_config(tiny_config: Callable[..., TrainConfig], path: Path, **kwargs: object) -> TrainConfig:
    data = DataConfig(source="dataset", path=str(path), mm_per_px=MM_PER_PX, val_fraction=0.25, prefetch=0)
    return tiny_config(**{"data": data, "network": RGB_NET, **kwargs})


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_folder(tmp_path_factory.mktemp("my_images"))


def one_class_score(stream: TrainStream) -> float:
    """Validation avg F1 of predicting every vegetation pixel weed (and soil as soil)."""
    metric = ObjectMetric()
    for s in stream.validation():
        metric.update(np.where(s.labels > 0, ClassId.WEED, ClassId.SOIL).astype(np.uint8), s.labels,
                      stream.m_per_px)
    return metric.result().avg_f1


@pytest.fixture(scope="module")
def trained(tiny_config: Callable[..., TrainConfig], folder: Path, tmp_path_factory: pytest.TempPathFactory
            ) -> tuple[TrainConfig, TrainResult, float]:
    """45 steps of the RGB baseline on the folder (about 5 s on one core) and the one-class score.

    lr 3e-3 with 5 warm-up steps: with the defaults (1e-3, 50 warm-up steps) this net is still at
    the one-class level after 45 steps and learns by about 120 (avg F1 0.86)."""
    cfg = folder_config(tiny_config, folder, epochs=3, steps_per_epoch=15, batch_size=4,
                        optim=OptimConfig(lr=3e-3, warmup_steps=5))
    baseline = one_class_score(TrainStream(cfg))
    return cfg, train(cfg, tmp_path_factory.mktemp("run")), baseline


def test_rgb_baseline_trains_on_a_folder_of_single_images(trained: tuple[TrainConfig, TrainResult, float]
                                                         ) -> None:
    cfg, res, baseline = trained
    stream = TrainStream(cfg)
    assert len(stream.val_index) == 6 and stream.sequences_per_epoch == 18  # 25 % of 24, seeded
    assert stream.m_per_px == pytest.approx(MM_PER_PX / 1000)
    assert baseline < 0.5 and res.final_val["avg_f1"] > baseline + 0.3, (baseline, res.final_val["avg_f1"])

    assert res.model_path is not None
    meta = read_metadata(res.model_path)
    assert meta.channels == ("R", "G", "B") and meta.network.in_channels == 3
    assert meta.ground_resolution_m == pytest.approx(MM_PER_PX / 1000)
    assert meta.training["data"]["mm_per_px"] == MM_PER_PX and not meta.training["synthetic"]
    runner = ModelRunner.from_artifact(res.model_path, expect_channels=3)
    img, labels = field_image(np.random.default_rng(99))
    step = runner.step(img, [])
    assert step.probs.shape == (3, H, W) and np.mean(step.labels == labels) > 0.8


def test_rgb_model_runs_in_the_pipeline(trained: tuple[TrainConfig, TrainResult, float]) -> None:
    from cropweed_ros.pipeline.pipeline import Pipeline
    _, res, _ = trained
    assert res.model_path is not None
    pipe = Pipeline(ModelRunner.from_artifact(res.model_path))
    ds = LabelledDataset(trained[0].data.path, ground_resolution_m=MM_PER_PX / 1000)  # type: ignore[arg-type]
    out = pipe.process(ds[0])
    assert out.labels.shape == (H, W)
    with pytest.raises(InputError, match=r"has 4 channels but the model takes 3 \(R, G, B\)"):
        pipe.process(dataclasses.replace(ds[1], image=np.zeros((H, W, 4), np.uint8)))


def test_channel_names_follow_in_channels() -> None:
    assert [channels_for(c) for c in (4, 3, 1)] == [("R", "G", "B", "NIR"), ("R", "G", "B"), ("NIR",)]
    for c in (1, 3, 4):
        meta = ModelMetadata(network=dataclasses.replace(RGB_NET, in_channels=c), input_width=W,
                             input_height=H, ground_resolution_m=0.004)
        assert meta.channels == channels_for(c)
        assert ModelMetadata.from_json(meta.to_json()).channels == channels_for(c)
    with pytest.raises(ConfigError, match="no channel names for in_channels 2"):
        channels_for(2)


# ------------------------------------------------------------------------- cropweed train options
def _yaml(cfg: TrainConfig, path: Path) -> str:
    path.write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    return str(path)


def test_train_options_map_to_config_overrides(tiny_config: Callable[..., TrainConfig], folder: Path) -> None:
    parser = argparse.ArgumentParser()
    train_commands.add_arguments(parser)
    args = parser.parse_args(["--config", "c.yaml", "--out", "x", "--data", str(folder), "--mm-per-px", "4",
                              "--val-fraction", "0.25", "--in-channels", "3"])
    overrides = train_commands.data_overrides(args)
    assert overrides == {"data.source": "dataset", "data.path": str(folder), "data.mm_per_px": 4.0,
                         "data.val_fraction": 0.25, "network.in_channels": 3}
    cfg = config_with_overrides(tiny_config(), overrides)
    assert (cfg.data.source, cfg.data.path, cfg.data.mm_per_px, cfg.network.in_channels) == \
        ("dataset", str(folder), 4.0, 3)
    assert train_commands.data_overrides(parser.parse_args(["--config", "c", "--out", "x"])) == {}


def test_train_command_on_a_folder(tiny_config: Callable[..., TrainConfig], folder: Path, tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    """A shipped-style config (4-channel baseline, simulator data) pointed at the folder by options."""
    config = _yaml(tiny_config(network=dataclasses.replace(RGB_NET, in_channels=4)), tmp_path / "base.yaml")
    out = tmp_path / "run"
    argv = ["--config", config, "--out", str(out), "--epochs", "1", "--steps-per-epoch", "2", "--no-progress",
            "--data", str(folder), "--mm-per-px", "4", "--in-channels", "3"]
    assert train_commands.main(argv) == 0
    assert "wrote" in capsys.readouterr().out
    assert read_metadata(out / "model.pt").channels == ("R", "G", "B")


@pytest.mark.parametrize("args, match", [
    (["--data", "{folder}", "--mm-per-px", "4"], r"no NIR folder .* takes 4 channels \(R, G, B, NIR\)"),
    (["--data", "{folder}", "--in-channels", "3", "--classes", "0:soil,1:tree"], r"data.classes: .* unknown class"),
    (["--data", "{folder}", "--mm-per-px", "0"], r"data.mm_per_px must be > 0"),
    (["--data", "{folder}", "--mm-per-px", "4", "--val-fraction", "1.5"], r"data.val_fraction must be in \(0, 1\)"),
    (["--mm-per-px", "4"], r"data.mm_per_px and data.val_fraction apply to data.source 'dataset' only"),
])
def test_train_command_errors(tiny_config: Callable[..., TrainConfig], folder: Path, tmp_path: Path,
                              capsys: pytest.CaptureFixture[str], args: list[str], match: str) -> None:
    config = _yaml(tiny_config(network=dataclasses.replace(RGB_NET, in_channels=4)), tmp_path / "base.yaml")
    argv = ["--config", config, "--out", str(tmp_path / "run"), *[a.format(folder=folder) for a in args]]
    assert train_commands.main(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith("cropweed train: error: ") and re.search(match, err), err


# ------------------------------------------------------------------------------ the training stream
def test_sequential_model_on_single_images_is_refused(tiny_config: Callable[..., TrainConfig], folder: Path
                                                      ) -> None:
    cfg = folder_config(tiny_config, folder, network=dataclasses.replace(RGB_NET, sequential=True))
    with pytest.raises(DatasetError, match=r"24 single images \(no timestamps file\) make no sequences for a "
                                           r"sequential model \(seq_len 5\); train a baseline"):
        TrainStream(cfg)


def test_validation_is_a_seeded_random_holdout(tiny_config: Callable[..., TrainConfig], folder: Path) -> None:
    cfg = folder_config(tiny_config, folder)
    a, b = TrainStream(cfg), TrainStream(cfg, rank=1, world=2)
    assert a.val_index == b.val_index and len(a.val_index) == 6
    assert a.val_index != [(i,) for i in range(18, 24)]  # not the last files by name
    train_set = set(a._dataset[0])  # type: ignore[index]
    assert train_set.isdisjoint(a.val_index) and len(train_set) + 6 == 24
    other = TrainStream(folder_config(tiny_config, folder, data=dataclasses.replace(cfg.data, val_seed=7)))
    assert other.val_index != a.val_index
    counted = TrainStream(folder_config(tiny_config, folder,
                                        data=dataclasses.replace(cfg.data, val_fraction=None, val_sequences=5)))
    assert len(counted.val_index) == 5 and counted.sequences_per_epoch == 19
    x, y, *_ = next(iter(a.epoch(0)))
    assert x.shape == (2, 1, 3, H, W) and y.shape == (2, H, W)


def test_dataset_drive_takes_mm_per_px_for_a_folder_only(folder: Path) -> None:
    drive = dataset_drive(str(folder), mm_per_px=MM_PER_PX)
    assert drive.camera.ground_resolution(drive.mount.height) == pytest.approx(MM_PER_PX / 1000)
    with pytest.raises(InputError, match="mm_per_px applies when opening a folder"):
        dataset_drive(LabelledDataset(folder, ground_resolution_m=0.004), mm_per_px=MM_PER_PX)


# ------------------------------------------------------------------------------ cropweed evaluate
def _eval_args(model: Path, data: Path, out: Path, **kw: object) -> argparse.Namespace:
    base: dict[str, object] = dict(model=str(model), data=str(data), json=str(out), report=None, name=None,
                                   seq_len=None, max_sequences=None, pad=None, device="cpu", threads=1,
                                   mm_per_px=MM_PER_PX)
    base.update(kw)
    return argparse.Namespace(**base)


def test_evaluate_scores_every_single_image(trained: tuple[TrainConfig, TrainResult, float], folder: Path,
                                            tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _, res, _ = trained
    assert res.model_path is not None
    assert eval_commands.run(_eval_args(res.model_path, folder, tmp_path / "ev.json")) == 0
    text = capsys.readouterr().out
    assert "24 single images, each scored on its own (no history)" in text
    ev = json.loads((tmp_path / "ev.json").read_text())
    assert ev["n_sequences"] == 24 and ev["single_images"] and ev["n_left_out"] == 0
    assert ev["metrics"]["n_images"] == 24 and ev["m_per_px"] == pytest.approx(MM_PER_PX / 1000)
    runner = ModelRunner.from_artifact(res.model_path)
    with pytest.raises(ConfigError, match=r"single images have no history, so pad=False \(--no-pad\)"):
        eval_commands.evaluate(runner, eval_commands.parse_data_spec(str(folder), MM_PER_PX), pad=False)
    with pytest.raises(DatasetError, match=r"no calibration .* no ground resolution: .*\(--mm-per-px"):
        eval_commands.evaluate(runner, str(folder))
    with pytest.raises(ConfigError, match="--mm-per-px applies to dataset folders only"):
        eval_commands.parse_data_spec("sim:bonn2016", MM_PER_PX)
    with pytest.raises(ConfigError, match="mm/px must be > 0"):
        eval_commands.parse_data_spec(str(folder), -1.0)
    with pytest.raises(ConfigError, match=r"sim:bonn2016:20:12345: mm/px applies to dataset folders only"):
        eval_commands.DataSpec("sim", name="bonn2016", mm_per_px=MM_PER_PX)


def _model(tmp_path: Path, **net: object) -> Path:
    cfg = dataclasses.replace(RGB_NET, **net)  # type: ignore[arg-type]
    meta = ModelMetadata(network=cfg, input_width=W, input_height=H, ground_resolution_m=MM_PER_PX / 1000)
    return export_model(SequentialFCN(cfg), meta, tmp_path / f"model_{cfg.in_channels}_{cfg.sequential}.pt")


def test_evaluate_pads_by_default_and_counts_what_it_leaves_out(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    """8 keyframes of a drive: the first 4 lack 4 earlier keyframes; they are padded, or left out
    with --no-pad, and the output says so either way."""
    from cropweed_ros.data.dataset import camera_from_ground_resolution
    cam = camera_from_ground_resolution(W, H, MM_PER_PX / 1000)
    rng = np.random.default_rng(4)
    frames = []
    for i in range(8):
        img, labels = field_image(rng)
        frames.append(Frame(img, float(i), cam, Pose2D(float(i), 0.25 * i, 0.0, 0.0), labels))
    root = write_labelled_dataset(tmp_path / "drive", frames, mount=CameraMount())
    model = _model(tmp_path, sequential=True)
    runner = ModelRunner.from_artifact(model)
    ev = eval_commands.evaluate(runner, str(root))
    assert (ev.n_sequences, ev.n_padded, ev.n_left_out, ev.single_images) == (8, 4, 0, False)
    ev = eval_commands.evaluate(runner, str(root), pad=False)
    assert (ev.n_sequences, ev.n_padded, ev.n_left_out) == (4, 0, 4)
    assert eval_commands.run(_eval_args(model, root, tmp_path / "a.json", mm_per_px=None, pad=False)) == 0
    assert ("4 targets scored, 4 labelled keyframes left out (fewer than 4 earlier keyframes); --pad scores them"
            in capsys.readouterr().out)
    assert eval_commands.run(_eval_args(model, root, tmp_path / "b.json", mm_per_px=None)) == 0
    assert "8 targets scored, 4 of them padded (fewer than 4 earlier keyframes)" in capsys.readouterr().out
    assert json.loads((tmp_path / "b.json").read_text())["n_padded"] == 4
    # the baseline is scored on the same targets
    base = ModelRunner.from_artifact(_model(tmp_path, sequential=False))
    assert eval_commands.evaluate(base, str(root)).n_sequences == 8


def test_evaluate_a_4_channel_model_on_rgb_images_names_the_nir_folder(folder: Path, tmp_path: Path) -> None:
    runner = ModelRunner.from_artifact(_model(tmp_path, in_channels=4))
    with pytest.raises(DatasetError, match=r"no NIR folder .* but the model takes 4 channels \(R, G, B, NIR\)"):
        eval_commands.evaluate(runner, eval_commands.parse_data_spec(str(folder), MM_PER_PX))


def test_evaluate_command_shows_progress(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """`cropweed evaluate` draws a bar of sequences on stderr (--no-progress: none)."""
    import torch

    from cropweed_ros.cli import main
    from cropweed_ros.model.artifact import ModelMetadata, export_model
    from cropweed_ros.model.network import NetworkConfig, SequentialFCN
    cfg = NetworkConfig(encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2)
    torch.manual_seed(0)
    model = export_model(SequentialFCN(cfg), ModelMetadata(network=cfg, input_width=64, input_height=48,
                                                           ground_resolution_m=0.008), tmp_path / "m.pt")
    args = ["evaluate", "--model", str(model), "--data", "sim:arrangement:2:5", "--json", str(tmp_path / "e.json")]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "evaluate:" in err and "2/2" in err
    assert main([*args, "--no-progress"]) == 0
    assert "evaluate:" not in capsys.readouterr().err
