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
