"""A labelled folder trains and scores as it is: JPEG images, class-index masks in another order
(data.classes / --classes), no calibration (1.0 mm/px assumed, said so), class weights from the
masks, the expectations printed before the first step; and the few-image augmentations."""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from cropweed_ros.commands import evaluate as eval_commands
from cropweed_ros.errors import ConfigError, DatasetError
from cropweed_ros.model.network import NetworkConfig
from cropweed_ros.train.config import AugmentConfig, DataConfig, InputConfig, OptimConfig, TrainConfig
from cropweed_ros.train.data import SeqSample, augment, inverse_frequency_weights, pixel_shares
from cropweed_ros.train.loop import TrainResult, train

W, H, N = 64, 48, 12
NET = NetworkConfig(in_channels=3, sequential=False, encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2,
                    growth=4, first_filters=8, seq_filters=8)
THEIRS = "0:soil,1:weed,2:crop"


def make_folder(root: Path) -> tuple[Path, list[np.ndarray]]:
    """``images/IMG_i.jpg`` and ``masks/IMG_i.png`` with 0 soil, 1 weed, 2 crop; our labels returned."""
    rng = np.random.default_rng(0)
    (root / "images").mkdir(parents=True)
    (root / "masks").mkdir()
    ours = []
    for i in range(N):
        lab = np.zeros((H, W), np.uint8)
        cv2.circle(lab, (int(rng.integers(10, W - 10)), int(rng.integers(10, H - 10))), 7, 1, -1)   # crop
        x, y = int(rng.integers(0, W - 6)), int(rng.integers(0, H - 6))
        lab[y:y + 5, x:x + 5] = 2                                                              # weed
        img = np.clip(rng.normal((120, 85, 55), 10, (H, W, 3)), 0, 255).astype(np.uint8)
        img[lab == 1], img[lab == 2] = (40, 170, 40), (200, 40, 190)
        assert cv2.imwrite(str(root / "images" / f"IMG_{i:04d}.jpg"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        assert cv2.imwrite(str(root / "masks" / f"IMG_{i:04d}.png"), np.array([0, 2, 1], np.uint8)[lab])
        ours.append(lab)
    return root, ours


def own_config(path: Path, **kwargs: object) -> TrainConfig:
    base: dict[str, object] = dict(
        data=DataConfig(source="dataset", path=str(path), classes=THEIRS, val_fraction=0.25, prefetch=0),
        input=InputConfig(W, H), network=NET, optim=OptimConfig(class_weights="auto", class_weight_max=8.0),
        augment=AugmentConfig(crop=(32, 32), rot90=True, scale=(0.8, 1.25), hue=10.0, saturation=0.2),
        epochs=1, steps_per_epoch=2, progress=False)
    base.update(kwargs)
    return TrainConfig(**base)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[np.ndarray], TrainResult, str]:
    folder, ours = make_folder(tmp_path_factory.mktemp("own"))
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        res = train(own_config(folder), tmp_path_factory.mktemp("run"))
    return folder, ours, res, buf.getvalue()


def test_expectations_are_printed_before_training(run: tuple[Path, list[np.ndarray], TrainResult, str]) -> None:
    folder, ours, res, out = run
    lines = out.splitlines()
    first_epoch = next(i for i, line in enumerate(lines) if line.startswith("epoch 1/1"))
    head = "\n".join(lines[:first_epoch])
    assert f"data: {folder}: {N} images (R, G, B), 9 for training, 3 for validation (seeded random" in head
    assert re.search(r"warning: .* no calibration and no data.mm_per_px: ASSUMED 1.00 mm/px; object sizes", head)
    assert "scale: 1.000 mm/px in the images (assumed), 1.000 mm/px at the input 64x48" in head
    assert re.search(r"plan: 1 epochs x 2 steps = 2 steps of 2; ~[\d.]+ s/step \([\d.]+ steps/s\), ETA \d+:\d\d", head)
    # the printed shares are those of our labels (the file's order mapped), training / validation
    m = re.search(r"classes \(pixel share, training / validation\): soil ([\d.]+) / ([\d.]+) %, crop ([\d.]+) / "
                  r"([\d.]+) %, weed ([\d.]+) / ([\d.]+) %", head)
    assert m, head
    everything = pixel_shares(ours, 3)
    train_s, val_s = np.array(m.groups()[0::2], float), np.array(m.groups()[1::2], float)
    np.testing.assert_allclose((9 * train_s + 3 * val_s) / 12, 100 * everything, atol=0.1)
    weights = inverse_frequency_weights(train_s / 100, 8.0)
    assert f"class weights: {', '.join(f'{w:.2f}' for w in weights)} (auto: inverse pixel frequency" in head
    assert res.model_path is not None and res.model_path.is_file()


def test_every_image_for_training_without_validation(run: tuple[Path, list[np.ndarray], TrainResult, str],
                                                     tmp_path: Path) -> None:
    import dataclasses
    folder = run[0]
    cfg = own_config(folder)
    cfg = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, val_sequences=0))
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        res = train(cfg, tmp_path / "run")
    out = buf.getvalue()
    assert f"{N} for training, none for validation (data.val_sequences 0): the last weights are exported" in out
    assert re.search(r"classes \(pixel share\): soil [\d.]+ %, crop [\d.]+ %, weed [\d.]+ %", out), out
    epoch_line = next(line for line in out.splitlines() if line.startswith("epoch 1/1"))
    assert "val avg F1" not in epoch_line and "plus validation" not in out
    assert res.model_path is not None and res.model_path.is_file()


def test_cross_validation_trains_every_fold(run: tuple[Path, list[np.ndarray], TrainResult, str],
                                            tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from cropweed_ros.commands import train as train_commands
    folder = run[0]
    cfg_path = tmp_path / "own.yaml"
    cfg_path.write_text(f"data: {{source: dataset, path: {folder}, classes: '{THEIRS}', prefetch: 0}}\n"
                        f"input: {{width: {W}, height: {H}}}\nnetwork: {{in_channels: 3, sequential: false, "
                        "encoder_layers: [2, 2], decoder_layers: [2, 2], code_layers: 2, growth: 4, first_filters: 8, "
                        "seq_filters: 8}\nepochs: 2\nsteps_per_epoch: 1\n")
    p = argparse.ArgumentParser()
    train_commands.add_arguments(p)
    args = p.parse_args(["--config", str(cfg_path), "--out", str(tmp_path / "cv"), "--folds", "3", "--no-progress"])
    assert train_commands.run(args) == 0
    out = capsys.readouterr().out
    assert out.count("for validation (fold ") == 3 and "fold 3 of 3, seeded random" in out
    summary = json.loads((tmp_path / "cv" / "cross_validation.json").read_text())
    assert [f["fold"] for f in summary["folds"]] == [1, 2, 3]
    assert sum(f["images"] for f in summary["folds"]) == N  # every image validated once
    assert all((tmp_path / "cv" / f"fold_{k}" / "model.pt").is_file() for k in (1, 2, 3))
    assert set(summary["last"]) == {"mean", "sd"} and "last: mean " in out


def test_evaluate_a_folder_as_it_is(run: tuple[Path, list[np.ndarray], TrainResult, str], tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    folder, _, res, _ = run
    p = argparse.ArgumentParser()
    eval_commands.add_arguments(p)
    args = p.parse_args(["--model", str(res.model_path), "--data", str(folder), "--classes", THEIRS,
                         "--json", str(tmp_path / "e.json"), "--no-progress"])
    assert eval_commands.run(args) == 0
    err = capsys.readouterr().err
    assert re.search(r"warning: .* no calibration and no --mm-per-px: ASSUMED 1.000 mm/px \(the images span the "
                     r"model's 64 px input at 1.000 mm/px\)", err), err
    out = json.loads((tmp_path / "e.json").read_text())
    assert out["n_sequences"] == N and out["m_per_px"] == pytest.approx(0.001)
    args.classes = "0:soil,1:weed"
    with pytest.raises(DatasetError, match=r"IMG_0000\.png: mask values \[2\] are not in the class map"):
        eval_commands.run(args)


def test_inverse_frequency_weights() -> None:
    assert inverse_frequency_weights(np.array([0.8, 0.15, 0.05]), 10.0) == pytest.approx((1.0, 0.8 / 0.15, 10.0))
    assert inverse_frequency_weights(np.array([0.5, 0.5, 0.0]), 4.0) == (1.0, 1.0, 4.0)


def _sample(seed: int = 0) -> SeqSample:
    rng = np.random.default_rng(seed)
    lab = rng.integers(0, 3, (40, 56)).astype(np.uint8)
    img = np.dstack([lab * 100, lab * 50 + 10, 255 - lab * 80, lab * 30 + 5]).astype(np.uint8)[None]
    return SeqSample(img, lab)


@pytest.mark.parametrize("seed", range(6))
def test_turns_and_flips_keep_image_and_labels_together(seed: int) -> None:
    cfg = AugmentConfig(crop=(32, 32), rot90=True, brightness=0, contrast=0)
    out = augment(_sample(), cfg, np.random.default_rng(seed))
    assert out.images.shape == (1, 32, 32, 4) and out.labels.shape == (32, 32)
    np.testing.assert_array_equal(out.images[0, ..., 0], out.labels * 100)


def test_scale_jitter_and_colour_jitter() -> None:
    cfg = AugmentConfig(crop=(32, 32), scale=(0.5, 2.0), brightness=0, contrast=0, hue=30.0, saturation=0.3)
    for seed in range(8):
        out = augment(_sample(seed), cfg, np.random.default_rng(seed))
        assert out.images.shape == (1, 32, 32, 4) and set(np.unique(out.labels)) <= {0, 1, 2}
    src = _sample()
    coloured = augment(src, AugmentConfig(brightness=0, contrast=0, hflip=False, vflip=False, hue=30.0,
                                          saturation=0.3), np.random.default_rng(1))
    np.testing.assert_array_equal(coloured.images[..., 3], src.images[..., 3])   # NIR is no colour
    np.testing.assert_array_equal(coloured.labels, src.labels)
    assert not np.array_equal(coloured.images[..., :3], src.images[..., :3])


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"rot90": True}, "rot90 needs a square augment.crop"),
    ({"rot90": True, "crop": (32, 16)}, "rot90 needs a square augment.crop"),
    ({"scale": (0.8, 1.2)}, "augment.scale needs augment.crop"),
    ({"hue": 120.0}, "0 <= hue <= 90"),
])
def test_augment_config_errors(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        AugmentConfig(**kwargs)  # type: ignore[arg-type]
