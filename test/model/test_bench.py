"""`cropweed bench` runs end to end on a tiny model and reports every path with its check."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import torch

from cropweed_ros.cli import main
from cropweed_ros.model.artifact import ModelMetadata, export_model
from cropweed_ros.model.bench import PATHS, TOLERANCE, default_path, runner_step_ms
from cropweed_ros.model.inference import ModelRunner
from cropweed_ros.model.network import NetworkConfig, SequentialFCN, count_parameters
from cropweed_ros.model.profile import count_macs, roofline_counts

CFG = NetworkConfig(encoder_layers=(2, 2), decoder_layers=(2, 2), code_layers=2)


def test_bench_paths_json(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    torch.manual_seed(0)
    meta = ModelMetadata(network=CFG, input_width=64, input_height=48, ground_resolution_m=0.004)
    model = export_model(SequentialFCN(CFG), meta, tmp_path / "m.pt")
    out = tmp_path / "bench.json"
    assert main(["bench", "--sizes", "64x48", "--repeats", "1", "--paths", "--model", str(model),
                 "--json", str(out), "--train-steps", "1"]) == 0
    printed = capsys.readouterr()
    assert "bench:" in printed.err  # the progress bar
    assert "training step of m.pt's network" in printed.out and "no_grad" in printed.out
    data = json.loads(out.read_text())
    train = data["training_step"]
    assert train["size"] == "64x48" and train["batch"] == 2 and train["seq_len"] == 5  # the model's own size
    assert set(train["s_per_step"]) == {"backprop", "no_grad", "backprop_onednn_dilated"}
    assert all(v > 0 for v in train["s_per_step"].values()) and train["ratio_onednn_dilated_to_backprop"] > 0
    assert {(r["model"], r["path"]) for r in data["results"]} == {("sequential", "eager"), ("sequential", "fused")}
    counts = [n for n in (1, 2) if n <= (os.cpu_count() or 1)]
    assert data["thread_counts"] == counts and {r["threads"] for r in data["results"]} == set(counts)
    assert all(0 < r["of_roofline"] for r in data["results"] + data["paths"])
    assert set(data["peaks"]) >= {str(n) for n in counts}
    names = [r["path"] for r in data["paths"]]
    expected = [n for n, (_, thr) in PATHS.items() if thr is None or thr <= (os.cpu_count() or 1)]
    assert names == expected
    ref = data["paths"][0]
    assert ref["speedup"] == 1.0 and ref["max_abs_prob"] == 0.0
    for r in data["paths"]:
        ok = r["max_abs_prob"] <= TOLERANCE["max_abs_prob"] and r["label_agreement"] >= TOLERANCE["label_agreement"]
        assert r["within"] == ok
        if r["path"].startswith(("fused", "script", "eager-fp32")):  # every exact path passes
            assert r["within"], r
    defaults = [r["path"] for r in data["paths"] if r["default"]]
    assert defaults == [default_path()] == ["fused-fp32"]
    roof = data["roofline"][0]
    assert len(data["roofline"]) == len(counts)
    assert roof["bytes_min"] < roof["bytes_eager"] and roof["macs"] <= roof["lane_macs"]
    assert data["results_network"] == "NetworkConfig()"
    assert "random weights of the reference network (NetworkConfig() defaults" in printed.out
    assert {r["parameters"] for r in data["results"]} == {count_parameters(SequentialFCN(NetworkConfig()))}


def test_bench_arch_model_times_the_artifacts_network(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """``--arch model``: the naive/cached table is the --model artifact's network, not the reference one."""
    meta = ModelMetadata(network=CFG, input_width=64, input_height=48, ground_resolution_m=0.004)
    model = export_model(SequentialFCN(CFG), meta, tmp_path / "m.pt")
    out = tmp_path / "bench.json"
    assert main(["bench", "--sizes", "64x48", "--repeats", "1", "--model", str(model), "--arch", "model",
                 "--json", str(out), "--train-steps", "0", "--no-progress"]) == 0
    assert "random weights of the network of m.pt" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["results_network"] == str(model)
    assert {r["parameters"] for r in data["results"]} == {count_parameters(SequentialFCN(CFG))}


def test_thread_counts_are_parsed_and_capped() -> None:
    import pytest

    from cropweed_ros.commands.bench import parse_threads
    from cropweed_ros.errors import ConfigError
    assert parse_threads("1") == [1]
    assert parse_threads("1,1") == [1]
    assert parse_threads(f"1,{(os.cpu_count() or 1) + 1}") == [1]
    with pytest.raises(ConfigError, match="comma-separated integers"):
        parse_threads("one")
    with pytest.raises(ConfigError, match=">= 1"):
        parse_threads("0")


def test_roofline_counts_agree_with_macs() -> None:
    net = SequentialFCN(CFG)
    counts = roofline_counts(net, 64, 48)
    assert counts["macs"] == count_macs(net, 64, 48)["cached"]
    # every conv reads and writes at least its output once: bytes grow with the image
    assert roofline_counts(net, 128, 96)["bytes_min"] > 3.9 * counts["bytes_min"]


def test_runner_step_ms_times_only_full_history_steps(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    torch.manual_seed(0)
    meta = ModelMetadata(network=CFG, input_width=64, input_height=48, ground_resolution_m=0.004)
    runner = ModelRunner.from_artifact(export_model(SequentialFCN(CFG), meta, tmp_path / "m.pt"), expect_channels=4)
    seen: list[int] = []
    real = runner.step

    def step(image, codes):  # type: ignore[no-untyped-def]
        seen.append(len(codes))
        return real(image, codes)

    monkeypatch.setattr(runner, "step", step)
    images = [np.full((48, 64, 4), v, np.uint8) for v in (0, 128)]
    times = runner_step_ms(runner, images, 3)
    need = runner.seq_len - 1
    assert len(times) == 3 and all(t > 0 for t in times)
    assert seen == list(range(need)) + [need] * (3 + 1)  # history filled, one warm-up, 3 timed
