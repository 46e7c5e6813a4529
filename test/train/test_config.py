"""Training config: YAML loading, validation, the paper's recipe (schedule, class weights)."""
from __future__ import annotations

from pathlib import Path

import pytest
import torch

from cropweed_ros.errors import ConfigError
from cropweed_ros.train.config import TrainConfig, config_with_overrides, load_train_config
from cropweed_ros.train.experiments import recipe
from cropweed_ros.train.loop import make_loss, make_optimizer

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"


def test_unknown_keys_are_rejected(tmp_path: Path) -> None:
    p = tmp_path / "c.yaml"
    p.write_text("epochs: 3\nlearning_rate: 0.1\n")
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['learning_rate'\]"):
        load_train_config(p)
    p.write_text("optim:\n  lr: 0.1\n  betas: [0.9, 0.99]\n")
    with pytest.raises(ConfigError, match=r"optim: unknown key\(s\) \['betas'\]"):
        load_train_config(p)
    p.write_text("network:\n  sequentiall: false\n")
    with pytest.raises(ConfigError, match="network: unknown key"):
        load_train_config(p)


def test_yaml_round_trip_and_baseline_switch(tmp_path: Path) -> None:
    p = tmp_path / "c.yaml"
    p.write_text("name: b\nnetwork:\n  sequential: false\ninput: {width: 64, height: 48}\nepochs: 3\n")
    cfg = load_train_config(p)
    assert not cfg.network.sequential and cfg.input.width == 64 and cfg.epochs == 3
    assert cfg.seq_len == 1 and cfg.network.seq_len == 5 and cfg.batch_size == 2  # the baseline sees one frame


@pytest.mark.parametrize("text, match", [
    ("input: {width: 100, height: 96}", "multiple of the network stride 16"),
    ("data: {source: dataset}", "data.path is required"),
    ("data: {preset: mars}", "unknown simulator preset 'mars'"),
    ("optim: {class_weights: [1, 10]}", "class_weights has 2 values"),
    ("optim: {warmup_steps: -1}", "warmup_steps >= 0"),
    ("device: tpu", "device must be"),
    ("epochs: 0", "must be >= 1"),
    ("data: {seed: 3, val_seed: 3}", "val_seed must differ"),
])
def test_invalid_values(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "c.yaml"
    p.write_text(text + "\n")
    with pytest.raises(ConfigError, match=match):
        load_train_config(p)


def test_overrides() -> None:
    cfg = config_with_overrides(TrainConfig(), {"network.sequential": False, "epochs": 2})
    assert not cfg.network.sequential and cfg.epochs == 2
    with pytest.raises(ConfigError, match="unknown key 'nope'"):
        config_with_overrides(TrainConfig(), {"optim.nope": 1})


def _lrs(cfg: TrainConfig, steps: int, total: int) -> list[float]:
    opt, sched = make_optimizer(cfg.optim, [torch.nn.Parameter(torch.zeros(1))], total)
    out = []
    for _ in range(steps):
        out.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    return out


def test_default_schedule_is_adam_with_warmup_and_cosine_in_steps() -> None:
    cfg = TrainConfig()
    opt, _ = make_optimizer(cfg.optim, [torch.nn.Parameter(torch.zeros(1))], 100)
    assert isinstance(opt, torch.optim.Adam)
    lrs = _lrs(cfg, 1000, 1000)
    w = cfg.optim.warmup_steps
    assert lrs[0] == pytest.approx(1e-3 / w) and lrs[w - 1] == pytest.approx(1e-3)
    assert all(b <= a + 1e-12 for a, b in zip(lrs[w:], lrs[w + 1:], strict=False))  # decays
    assert lrs[-1] == pytest.approx(1e-3 * cfg.optim.min_lr_ratio, rel=0.05)


def test_class_weights_default() -> None:
    cfg = TrainConfig()
    loss = make_loss(cfg.optim)
    assert isinstance(loss, torch.nn.CrossEntropyLoss)
    assert loss.weight is not None and loss.weight.tolist() == [1.0, 10.0, 10.0]
    # a crop pixel misclassified costs 10x a soil pixel misclassified
    logits = torch.tensor([[[[5.0]], [[0.0]], [[0.0]]]])
    soil = torch.nn.functional.cross_entropy(logits, torch.tensor([[[0]]]), weight=loss.weight, reduction="sum")
    crop = torch.nn.functional.cross_entropy(logits, torch.tensor([[[1]]]), weight=loss.weight, reduction="sum")
    assert float(crop) > 100 * float(soil)


@pytest.mark.parametrize("name, experiment, variant", [
    ("train_arrangement", "arrangement", "sequential"),
    ("train_arrangement_baseline", "arrangement", "baseline"),
    ("train_arrangement_tight", "arrangement-tight", "sequential"),
    ("train_arrangement_tight_baseline", "arrangement-tight", "baseline"),
    ("train_bonn2016", "generalisation", "sequential"),
    ("train_bonn2016_baseline", "generalisation", "baseline"),
    ("train_arrangement_paper_baseline", "arrangement", "paper-baseline"),
    ("train_arrangement_tight_paper_baseline", "arrangement-tight", "paper-baseline"),
    ("train_bonn2016_paper_baseline", "generalisation", "paper-baseline"),
])
def test_shipped_configs_equal_the_experiment_recipes(name: str, experiment: str, variant: str) -> None:
    assert load_train_config(CONFIG_DIR / f"{name}.yaml") == recipe(experiment, variant)


def test_retired_keys_at_their_neutral_values_are_dropped(tmp_path: Path) -> None:
    """A config written by an earlier version names options since retired: at the value that did
    what this version does they are dropped, any other value is refused with the tag to use."""
    p = tmp_path / "old.yaml"
    p.write_text("network:\n  seq_module: conv3d\n  dropout: 0.0\n  seq_periods: [7.0, 19.0, 49]\n"
                 "optim:\n  optimizer: adam\n  alpha: 0.9\n  milestones: []\n  lr: 0.002\n")
    assert load_train_config(p) == config_with_overrides(TrainConfig(), {"optim.lr": 0.002})
    for text in ("network:\n  seq_module: strip\n", "optim:\n  optimizer: rmsprop\n",
                 "optim:\n  milestones: [600]\n", "network:\n  layer_order: conv_bn_relu\n"):
        p.write_text(text)
        with pytest.raises(ConfigError, match="no longer has .*research-variants"):
            load_train_config(p)
