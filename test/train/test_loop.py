"""End to end: train -> checkpoint -> export -> evaluate; resume; checkpoint compatibility."""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

from cropweed_ros.commands import evaluate as eval_commands
from cropweed_ros.errors import ConfigError
from cropweed_ros.model.artifact import read_metadata
from cropweed_ros.model.inference import ModelRunner
from cropweed_ros.train.config import TrainConfig
from cropweed_ros.train.loop import CSV_FIELDS, EpochRecord, load_checkpoint, train


@pytest.fixture(scope="module")
def trained(tiny_config: Callable[..., TrainConfig], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    train(tiny_config(), out)
    return out


def test_train_writes_log_checkpoints_and_artifact(trained: Path) -> None:
    for name in ("config.yaml", "log.csv", "last.ckpt", "best.ckpt", "model.pt", "result.json"):
        assert (trained / name).is_file(), name
    rows = list(csv.DictReader((trained / "log.csv").open()))
    assert tuple(rows[0]) == CSV_FIELDS and [r["epoch"] for r in rows] == ["1", "2"]
    assert rows[-1]["step"] == "4" and float(rows[0]["lr"]) > 0
    meta = read_metadata(trained / "model.pt")
    assert (meta.input_width, meta.input_height) == (64, 48)
    assert meta.ground_resolution_m == pytest.approx(0.008, rel=0.01)
    t = meta.training
    assert t["total_steps"] == 4 and t["synthetic"] and t["data"]["source"] == "sim"
    assert t["config"]["network"]["encoder_layers"] == [2, 2] and "git_commit" in t
    assert t["package_version"] and t["wall_time_s"] > 0 and "avg_f1" in t["final_val"]


def test_artifact_matches_the_checkpoint(trained: Path) -> None:
    from cropweed_ros.config import from_dict
    from cropweed_ros.model.network import NetworkConfig, SequentialFCN
    ckpt = load_checkpoint(trained / "best.ckpt")
    net = SequentialFCN(from_dict(NetworkConfig, ckpt["network"])).eval()
    net.load_state_dict(ckpt["model"])
    runner = ModelRunner.from_artifact(trained / "model.pt")
    x = torch.rand(1, 5, 4, 48, 64) * 255
    torch.testing.assert_close(runner.module(x), torch.softmax(net(x), 1), rtol=1e-4, atol=1e-5)


def test_checkpoint_exports_with_cropweed_export(trained: Path, tmp_path: Path) -> None:
    from cropweed_ros.commands import export as commands_export
    ns = argparse.Namespace(out=str(tmp_path / "m.pt"), checkpoint=str(trained / "last.ckpt"), network=None,
                            baseline=False, width=None, height=None, mm_per_px=None)
    assert commands_export.run(ns) == 0
    meta = read_metadata(tmp_path / "m.pt")
    assert (meta.input_width, meta.input_height) == (64, 48) and meta.training["steps"] == 4


def test_evaluate_command_on_sim_and_dataset(trained: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                            ) -> None:
    out = tmp_path / "ev.json"
    ns = argparse.Namespace(model=str(trained / "model.pt"), data="sim:arrangement:3:5", json=str(out),
                            report=str(tmp_path / "rep"), name="tiny", seq_len=None, max_sequences=None,
                            pad=False, device="cpu", threads=1)
    assert eval_commands.run(ns) == 0
    text = capsys.readouterr().out
    assert "SYNTHETIC" in text and "avg. F1" in text and "intra-row weed recall" in text
    res = json.loads(out.read_text())
    assert res["n_sequences"] == 3 and res["synthetic"] and res["metrics"]["intra_weed"] is not None
    assert (tmp_path / "rep" / "montage.png").is_file() and (tmp_path / "rep" / "confusion_matrix.png").is_file()

    # the same frames written as a Sugar Beets layout folder, at 2x the resolution (resized back)
    from cropweed_ros.data.dataset import write_labelled_dataset
    from cropweed_ros.train.data import sim_drive
    drive = sim_drive("realistic", "bonn2016", 128, 96, None, 3, 20)
    root = write_labelled_dataset(tmp_path / "ds", [drive.get(i) for i in range(20)])
    ns.data, ns.report, ns.json = str(root), None, str(tmp_path / "ds.json")
    assert eval_commands.run(ns) == 0
    res = json.loads((tmp_path / "ds.json").read_text())
    assert not res["synthetic"] and res["input_size"] == [64, 48] and res["n_sequences"] >= 1


def test_evaluate_rejects_bad_data_specs(tmp_path: Path) -> None:
    from cropweed_ros.errors import DatasetError
    with pytest.raises(ConfigError, match="unknown simulator data 'mars'"):
        eval_commands.parse_data_spec("sim:mars")
    with pytest.raises(ConfigError, match="N and SEED must be integers"):
        eval_commands.parse_data_spec("sim:bonn2016:x")
    with pytest.raises(DatasetError, match="no such dataset folder"):
        eval_commands.parse_data_spec(str(tmp_path / "missing"))
    spec = eval_commands.parse_data_spec("sim:stuttgart:7")
    assert (spec.name, spec.count, spec.seed) == ("stuttgart", 7, eval_commands.DEFAULT_SIM_SEED)


def test_resume_continues_from_the_checkpoint(tiny_config: Callable[..., TrainConfig], tmp_path: Path) -> None:
    cfg = tiny_config(epochs=1, steps_per_epoch=1)
    train(cfg, tmp_path)
    first = load_checkpoint(tmp_path / "last.ckpt")
    res = train(tiny_config(epochs=2, steps_per_epoch=1), tmp_path, resume=True)
    ckpt = load_checkpoint(tmp_path / "last.ckpt")
    assert first["epoch"] == 1 and ckpt["epoch"] == 2 and res.steps == 2
    assert [h["epoch"] for h in ckpt["history"]] == [1, 2]
    assert [r["epoch"] for r in csv.DictReader((tmp_path / "log.csv").open())] == ["1", "2"]
    # the resumed run equals an uninterrupted one (data and dropout seeded per epoch)
    full = tmp_path / "full"
    train(tiny_config(epochs=2, steps_per_epoch=1), full)
    ref = load_checkpoint(full / "last.ckpt")
    for k, v in ref["model"].items():
        torch.testing.assert_close(ckpt["model"][k], v, msg=k)


def test_epoch_lines_are_printed_without_the_progress_bar(tiny_config: Callable[..., TrainConfig], tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    """``--no-progress`` (a run logged to a file) drops the bar, not the line per epoch."""
    train(dataclasses.replace(tiny_config(epochs=2, steps_per_epoch=1), progress=False), tmp_path)
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("epoch ")]
    assert [ln.split(":")[0] for ln in lines] == ["epoch 1/2 step 1", "epoch 2/2 step 2"], lines
    assert all("val avg F1 " in ln and "steps/s, ETA" in ln for ln in lines), lines


def test_resume_errors(tiny_config: Callable[..., TrainConfig], tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no checkpoint to resume from"):
        train(tiny_config(), tmp_path, resume=True)
    train(tiny_config(epochs=1), tmp_path)
    from cropweed_ros.model.network import NetworkConfig
    other = tiny_config(network=NetworkConfig(encoder_layers=(1, 1), decoder_layers=(1, 1), code_layers=1))
    with pytest.raises(ConfigError, match="checkpoint network differs"):
        train(other, tmp_path, resume=True)


def test_evaluate_cached_inference_equals_full_recomputation(trained: Path) -> None:
    import numpy as np

    from cropweed_ros.train.data import drive_sequences, field_seed, sim_drive
    runner = ModelRunner.from_artifact(trained / "model.pt")
    spec = eval_commands.DataSpec("sim", name="bonn2016", count=3, seed=9)
    ev = eval_commands.evaluate(runner, spec, n_samples=3)
    drive = sim_drive("realistic", "bonn2016", 64, 48, None, field_seed(9, 0xE7A1, 0), 40)
    for (_, pred, _), seq in zip(ev.samples, drive_sequences(drive, 5)[:3], strict=True):
        full = runner.full([drive.get(i).image for i in seq]).argmax(0)
        assert np.mean(full == pred) > 0.999


@pytest.mark.parametrize("source", ["last.ckpt", "model.pt"])
def test_init_from_starts_with_the_given_weights(trained: Path, tiny_config: Callable[..., TrainConfig],
                                                 tmp_path: Path, source: str) -> None:
    """Fine-tuning: the weights of a checkpoint or an artifact, a fresh optimiser, schedule and history."""
    from cropweed_ros.model.network import SequentialFCN
    from cropweed_ros.train.loop import initial_weights
    cfg = tiny_config(epochs=1, steps_per_epoch=1, init_from=str(trained / source))
    weights = initial_weights(cfg.init_from, cfg.network)
    ref = load_checkpoint(trained / "last.ckpt")["model"] if source == "last.ckpt" else None
    net = SequentialFCN(cfg.network)
    net.load_state_dict(weights, strict=True)  # every key of the network, nothing else
    if ref is not None:
        for k, v in ref.items():
            torch.testing.assert_close(weights[k], v, msg=k)
    res = train(cfg, tmp_path)
    ckpt = load_checkpoint(tmp_path / "last.ckpt")
    assert res.steps == 1 and [h["epoch"] for h in ckpt["history"]] == [1]
    ref_record = ckpt["provenance"]["init_from_model"]  # by name and hash, never by path
    assert ref_record["name"] == source and len(ref_record["sha256"]) >= 12 and "/" not in str(ref_record)


def test_init_from_errors(trained: Path, tiny_config: Callable[..., TrainConfig], tmp_path: Path) -> None:
    from cropweed_ros.model.network import NetworkConfig
    with pytest.raises(ConfigError, match="no such checkpoint"):
        train(tiny_config(init_from=str(tmp_path / "nope.ckpt")), tmp_path / "a")
    other = NetworkConfig(encoder_layers=(1, 1), decoder_layers=(1, 1), code_layers=1)
    with pytest.raises(ConfigError, match="network differs from the config's in"):
        train(tiny_config(network=other, init_from=str(trained / "model.pt")), tmp_path / "b")


def test_past_frames_no_grad_equals_the_full_forward_and_trains(tiny_config: Callable[..., TrainConfig],
                                                                tmp_path: Path) -> None:
    """The no_grad forward computes the same logits; only the current frame's pass gets gradients."""
    from cropweed_ros.model.network import SequentialFCN
    from cropweed_ros.train.loop import PastNoGrad
    cfg = tiny_config(past_frames="no_grad")
    torch.manual_seed(0)
    net = SequentialFCN(cfg.network).eval()
    x = torch.rand(2, cfg.network.seq_len, 4, 48, 64) * 255
    torch.testing.assert_close(PastNoGrad(net)(x), net(x))
    res = train(tiny_config(past_frames="no_grad", epochs=1, steps_per_epoch=2), tmp_path)
    assert res.steps == 2 and res.model_path is not None
    with pytest.raises(ConfigError, match="past_frames"):
        tiny_config(past_frames="sometimes")


def _val(f1: float | None, intra: float | None) -> dict[str, object]:
    return {"avg_f1": f1, "intra_weed": None if intra is None else {"recall": intra}}


def _rec(epoch: int, f1: float | None, intra: float | None) -> EpochRecord:
    """An epoch of the history as a checkpoint holds it (rows of earlier versions: no wall_s)."""
    return EpochRecord.from_dict({"epoch": epoch, "step": 10 * epoch, "loss": 0.5, "lr": 1e-3,
                                  "val": _val(f1, intra), "seconds": 1.0})


def test_selection_score_weighs_intra_row_recall_when_asked() -> None:
    from cropweed_ros.train.loop import selection_score
    nan = float("nan")
    assert selection_score(0.9, 0.6, "avg_f1") == pytest.approx(0.9)
    assert selection_score(0.9, 0.6, "avg_f1_intra") == pytest.approx(0.75)
    # no intra-row weeds in the validation set: avg F1 alone; no score at all: -inf
    assert selection_score(0.9, nan, "avg_f1_intra") == pytest.approx(0.9)
    assert selection_score(nan, 0.5, "avg_f1_intra") == float("-inf")
    assert _rec(1, None, None).score("avg_f1") == float("-inf")
    assert _rec(1, 0.9, 0.6).score("avg_f1_intra") == pytest.approx(0.75)


def test_best_epoch_follows_the_selection_criterion() -> None:
    from cropweed_ros.train.loop import best_record
    history = [_rec(1, 0.92, 0.60), _rec(2, 0.90, 0.80), _rec(3, 0.91, 0.70)]
    assert best_record(history, "avg_f1") == history[0]
    assert best_record(history, "avg_f1_intra") == history[1]
    assert best_record([_rec(1, None, None)], "avg_f1") is None


def test_epoch_record_round_trips_through_the_checkpoint_history() -> None:
    rec = _rec(2, 0.9, 0.6)
    assert rec.val_avg_f1 == 0.9 and rec.val_intra_recall == 0.6 and math.isnan(rec.wall_s)
    assert EpochRecord.from_dict(rec.to_dict()).csv_row() == rec.csv_row()
    assert rec.csv_row()[:2] == ["2", "20"] and len(rec.csv_row()) == len(CSV_FIELDS)


def test_select_is_validated_and_recorded(tiny_config: Callable[..., TrainConfig], tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="select must be"):
        tiny_config(select="loss")
    from cropweed_ros.train.config import DataConfig
    cfg = tiny_config(epochs=1, select="avg_f1_intra",
                      data=DataConfig(mode="arrangement", sequences_per_field=1, val_sequences=2, prefetch=0))
    res = train(cfg, tmp_path)
    t = read_metadata(tmp_path / "model.pt").training
    assert t["select"] == "avg_f1_intra" and t["best_val_avg_f1"] == t["final_val"]["avg_f1"]
    # the command's closing line names the score it printed, with both parts
    from cropweed_ros.commands.train import best_summary
    assert res.select == "avg_f1_intra" and res.best_val_avg_f1 == t["best_val_avg_f1"]
    line = best_summary(res)
    assert line.startswith("best val score ") and "mean of avg F1" in line and "intra-row weed recall" in line
    assert best_summary(dataclasses.replace(res, select="avg_f1")).startswith("best val avg F1 ")
    assert "best_val_intra_recall" in t and t["best_val_score"] is not None
    rows = list(csv.DictReader((tmp_path / "log.csv").open()))
    assert tuple(rows[0]) == CSV_FIELDS and "val_intra_recall" in CSV_FIELDS


def test_resume_upgrades_a_log_written_before_the_intra_row_column(tiny_config: Callable[..., TrainConfig],
                                                                  tmp_path: Path) -> None:
    train(tiny_config(epochs=1, steps_per_epoch=1), tmp_path)
    log = tmp_path / "log.csv"
    old_fields = [f for f in CSV_FIELDS if f != "val_intra_recall"]
    rows = list(csv.DictReader(log.open()))
    with log.open("w", newline="") as fh:  # the file as the previous version wrote it
        w = csv.writer(fh)
        w.writerow(old_fields)
        w.writerows([[r[f] for f in old_fields] for r in rows])
    train(tiny_config(epochs=2, steps_per_epoch=1), tmp_path, resume=True)
    lines = log.read_text().splitlines()
    assert lines[0].split(",") == list(CSV_FIELDS)
    assert all(len(line.split(",")) == len(CSV_FIELDS) for line in lines)
    assert [r["epoch"] for r in csv.DictReader(log.open())] == ["1", "2"]


def test_resume_under_another_select_rescores_the_history(tiny_config: Callable[..., TrainConfig],
                                                          tmp_path: Path) -> None:
    train(tiny_config(epochs=1, steps_per_epoch=1), tmp_path)
    train(tiny_config(epochs=2, steps_per_epoch=1, select="avg_f1_intra"), tmp_path, resume=True)
    ckpt = load_checkpoint(tmp_path / "last.ckpt")
    scores = [EpochRecord.from_dict(h).score("avg_f1_intra") for h in ckpt["history"]]
    assert ckpt["best_val_f1"] == pytest.approx(max(scores))


def test_resume_reads_a_checkpoint_of_an_earlier_version(tiny_config: Callable[..., TrainConfig],
                                                         tmp_path: Path) -> None:
    """Checkpoints written before options were retired name them (at their neutral values) in
    'network': they resume, under ``past_frames: no_grad`` too; one that used such an option is
    refused with the tag to use."""
    from cropweed_ros.errors import ModelLoadError
    from cropweed_ros.model.retired import RETIRED
    train(tiny_config(epochs=1, steps_per_epoch=1), tmp_path)
    path = tmp_path / "last.ckpt"
    ckpt = torch.load(path, weights_only=False)
    ckpt["network"].update(RETIRED["network"])
    for row in ckpt["history"]:  # rows of the oldest format
        row.pop("wall_s")
        row.pop("steps_per_s")
    torch.save(ckpt, path)
    res = train(tiny_config(epochs=2, steps_per_epoch=1, past_frames="no_grad"), tmp_path, resume=True)
    assert res.steps == 2 and [h["epoch"] for h in load_checkpoint(path)["history"]] == [1, 2]
    ckpt = torch.load(path, weights_only=False)
    ckpt["network"]["seq_module"] = "strip"
    torch.save(ckpt, path)
    with pytest.raises(ModelLoadError, match="seq_module = 'strip' .*research-variants"):
        train(tiny_config(epochs=3, steps_per_epoch=1), tmp_path, resume=True)
