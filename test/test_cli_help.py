"""Every subcommand's parser builds without importing torch, so ``--help`` is fast (measured: 0.1-0.6 s,
against 4-6 s when torch was imported first)."""
from __future__ import annotations

import json
import subprocess
import sys

from cropweed_ros.cli import COMMANDS

_PROBE = """
import argparse, importlib, json, sys
out = {}
for name, mod in json.loads(sys.argv[1]).items():
    before = set(sys.modules)
    m = importlib.import_module(mod)
    m.add_arguments(argparse.ArgumentParser(prog=name))
    out[name] = sorted(k for k in set(sys.modules) - before if k == "torch")
print(json.dumps(out))
"""


def test_no_subcommand_parser_imports_torch() -> None:
    mods = {name: mod for name, (mod, _help) in COMMANDS.items()}
    res = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(mods)], capture_output=True, text=True,
                         timeout=120, check=True)
    heavy = {name: found for name, found in json.loads(res.stdout).items() if found}
    assert not heavy, f"these subcommands import {heavy} just to build their --help"


def _walk(parser):  # type: ignore[no-untyped-def]
    import argparse
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                yield from _walk(child)
        else:
            yield parser.prog, action


def test_every_option_is_documented_with_its_default() -> None:
    import argparse
    import importlib

    from cropweed_ros.cli import CropweedParser
    missing = []
    for name, (mod, _help) in COMMANDS.items():
        parser = CropweedParser(prog=f"cropweed {name}")
        importlib.import_module(mod).add_arguments(parser)
        formatter = parser._get_formatter()
        for prog, action in _walk(parser):
            if action.help == argparse.SUPPRESS or isinstance(action, argparse._HelpAction):
                continue
            text = formatter._get_help_string(action) or ""  # what --help prints for it
            if not text:
                missing.append(f"{prog} {action.dest}: no help")
            elif (action.option_strings and action.default not in (None, False, [], ())
                  and "default" not in text.lower()):
                missing.append(f"{prog} {action.dest}: default {action.default!r} not shown")
    assert not missing, missing


def test_no_abbreviations_in_nested_commands(capsys) -> None:  # type: ignore[no-untyped-def]
    import pytest

    from cropweed_ros.cli import main
    with pytest.raises(SystemExit) as exc:  # `--sep` must not be taken as `--separate-channels`
        main(["bag", "from-bonirob", "--sample", "--out", "unused", "--sep"])
    assert exc.value.code == 2 and "unrecognized arguments: --sep" in capsys.readouterr().err


def _imported(args: list[str]) -> tuple[subprocess.CompletedProcess[str], set[str]]:
    res = subprocess.run([sys.executable, "-X", "importtime", "-m", "cropweed_ros.cli", *args],
                         capture_output=True, text=True, timeout=120)
    return res, {line.split("|")[-1].strip() for line in res.stderr.splitlines() if line.startswith("import time:")}


def test_help_and_info_answer_without_torch() -> None:
    """`cropweed --help` opens with what the tool does; `cropweed info` reads the metadata from the
    archive with zipfile: neither imports torch (info took 2.5 s with it, 0.4 s without)."""
    res, mods = _imported(["--help"])
    assert res.returncode == 0 and "torch" not in mods
    assert res.stdout.split("\n\n")[1].startswith("Crop vs weed segmentation")
    res, mods = _imported(["info"])
    assert res.returncode == 0, res.stderr[-2000:]
    assert "torch" not in mods
    assert "sha256:" in res.stdout and "runs/" not in res.stdout and "models/" not in res.stdout.split("\n", 1)[1]


def test_bag_actions_have_descriptions() -> None:
    for action in ("from-bonirob", "info"):
        res = subprocess.run([sys.executable, "-m", "cropweed_ros.cli", "bag", action, "--help"],
                             capture_output=True, text=True, timeout=60)
        assert res.returncode == 0 and len(res.stdout.split("\n\n")[1]) > 60, res.stdout


def test_parent_models_named_by_hash_not_path(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from cropweed_ros.commands.info import model_label, training_summary
    from cropweed_ros.model.metadata import file_sha256, model_ref
    f = tmp_path / "m.pt"
    f.write_bytes(b"abc")
    ref = model_ref(f)
    assert ref == {"name": "m.pt", "sha256": file_sha256(f)} and len(ref["sha256"]) == 12
    assert model_label(ref, {ref["sha256"]: "shipped.pt"}) == f"m.pt (sha256 {ref['sha256']}, shipped as shipped.pt)"
    assert model_label(ref, {}) == f"m.pt (sha256 {ref['sha256']}, not a shipped model)"
    # older records: a path; only its name, marked unverified
    assert model_label("models/a.pt", {"x": "a.pt"}).startswith("a model then named a.pt (no hash recorded")
    assert model_label("runs/gen/model.pt", {}) == "an unshipped model model.pt (no hash recorded)"
    lines = training_summary({"config": {"init_from": "runs/x/model.pt"}, "init_from_model": ref,
                              "adaptation": {"from_model": "/abs/p.pt", "drives": [], "steps": 1}})
    text = "\n".join(lines)
    assert ref["sha256"] in text and "runs/" not in text and "/abs" not in text
