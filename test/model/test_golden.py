"""Golden outputs of every shipped model: the saved TorchScript graph and the default (fused) path
still give the stored probabilities on a fixed input (scripts/update_golden.py writes them)."""
from __future__ import annotations

import hashlib
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from script_loader import load_script

from cropweed_ros.model.inference import InferenceOptions, ModelRunner

ROOT = Path(__file__).resolve().parents[2]
MODELS = sorted((ROOT / "models").glob("*.pt"))


def _script() -> ModuleType:
    return load_script("update_golden")


def test_every_shipped_model_has_a_golden_output() -> None:
    assert MODELS
    missing = [m.stem for m in MODELS if not (ROOT / "test" / "golden" / f"{m.stem}.npz").is_file()]
    assert not missing, f"no golden output for {missing}: run python scripts/update_golden.py"


@pytest.mark.parametrize("model", MODELS, ids=[m.stem for m in MODELS])
@pytest.mark.parametrize("backend", ["script", "auto"])
def test_shipped_model_gives_its_golden_output(model: Path, backend: str) -> None:
    g = np.load(ROOT / "test" / "golden" / f"{model.stem}.npz")
    assert str(g["sha256"]) == hashlib.sha256(model.read_bytes()).hexdigest(), (
        f"{model.name} changed; if on purpose, run python scripts/update_golden.py")
    runner = ModelRunner.from_artifact(model, options=InferenceOptions(backend=backend))  # type: ignore[arg-type]
    m = runner.meta
    codes: list = []
    probs = None
    for img in _script().fixed_input(m.input_width, m.input_height, m.network.in_channels):
        r = runner.step(img, codes)
        codes = (codes + [r.code])[-4:]
        probs = r.probs
    assert probs is not None
    ref = g["probs"].astype(np.float32)
    assert np.abs(probs - ref).max() <= 2e-3          # float16 storage
    assert (probs.argmax(0) == ref.argmax(0)).mean() >= 0.999


def test_info_prints_a_short_human_summary_and_json_on_request(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from cropweed_ros.cli import main
    assert main(["info", str(MODELS[0])]) == 0
    text = capsys.readouterr().out
    assert "training:" in text and "--json" in text and len(text.splitlines()) < 20
    assert main(["info", "--json", str(MODELS[0])]) == 0
    assert json.loads(capsys.readouterr().out)["format"]


def test_info_says_what_a_baseline_has_in_the_modules_place(capsys: pytest.CaptureFixture[str]) -> None:
    from cropweed_ros.cli import main
    base = [m for m in MODELS if m.name.endswith("_baseline.pt")]
    assert base
    assert main(["info", str(base[0])]) == 0
    assert "context:      the sequential module's convs in 2D" in capsys.readouterr().out


def test_an_arrangement_model_says_it_is_not_for_camera_images(capsys: pytest.CaptureFixture[str]) -> None:
    """The arrangement models take binary blobs: `cropweed info` and `cropweed evaluate` on camera-like
    data say so (a user who runs one on a field gets labels that mean nothing); the others stay quiet."""
    from cropweed_ros.cli import main
    from cropweed_ros.model.artifact import blob_model_note, read_metadata
    noted = {m.name for m in MODELS if blob_model_note(read_metadata(m))}
    assert noted == {m.name for m in MODELS if m.name.startswith("cropweed_arrangement_")} and noted
    arrangement = next(m for m in MODELS if m.name in noted)
    assert main(["info", str(arrangement)]) == 0
    assert "warning:      this model was trained on arrangement-only data" in capsys.readouterr().out
    other = next(m for m in MODELS if m.name not in noted)
    assert main(["info", str(other)]) == 0
    assert "warning:" not in capsys.readouterr().out
