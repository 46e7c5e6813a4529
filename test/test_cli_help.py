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
