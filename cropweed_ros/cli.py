"""The ``cropweed`` command line. Each subcommand is a module of :mod:`cropweed_ros.commands`.

A subcommand module defines ``add_arguments(parser)`` and ``run(args) -> int``; it is imported
only when its subcommand runs, so ``cropweed --help`` stays fast and ROS-free.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from . import __version__
from .errors import CropweedError

__all__ = ["main", "COMMANDS", "CropweedParser", "DESCRIPTION"]

#: what `cropweed --help` opens with: what the tool does for its user, in one paragraph
DESCRIPTION = (
    "Crop vs weed segmentation of RGB+NIR field images for weeding robots: every pixel labelled soil, "
    "crop or weed by a sequential FCN that uses the crop row seen in earlier images, and the weeds' "
    "positions on the ground for a stamping tool. Start with `cropweed demo`; `cropweed COMMAND --help` "
    "explains each command, and the ROS 2 node is `segmenter` (docs/node.md).")

#: subcommand -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("cropweed_ros.commands.demo", "run the shipped model on shipped samples and report (README's main command)"),
    "info": ("cropweed_ros.commands.info", "print a model artifact's metadata"),
    "export": ("cropweed_ros.commands.export", "export a (random or checkpointed) network to a TorchScript artifact"),
    "bench": ("cropweed_ros.commands.bench", "benchmark naive vs cached inference latency"),
    "simulate": ("cropweed_ros.commands.simulate", "generate a synthetic field drive (dataset or bag)"),
    "train": ("cropweed_ros.commands.train", "train a model from a YAML config"),
    "evaluate": ("cropweed_ros.commands.evaluate", "object-wise evaluation of a model on a dataset"),
    "adapt": ("cropweed_ros.commands.adapt",
              "adapt a model to a new field from unlabelled drives (NDVI + row pseudo-labels, weak truth)"),
    "experiment": ("cropweed_ros.commands.experiment", "rerun one of the paper's experiments on simulated data"),
    "segment": ("cropweed_ros.commands.segment",
                "label a folder of images, a bag or sample:bonirob: masks, overlays, targets CSV, summary"),
    "process": ("cropweed_ros.commands.process", "run the node's pipeline offline over bags"),
    "bag": ("cropweed_ros.commands.bag", "bag utilities: a BoniRob chunk as a ROS 2 bag, a bag's topics and counts"),
    "replay": ("cropweed_ros.commands.replay", "publish a bag's messages through rclpy"),
    "fieldtest": ("cropweed_ros.commands.fieldtest",
                  "drive the simulator, stamp the weeds the model finds, score against the true field"),
}


class _DefaultsFormatter(argparse.HelpFormatter):
    """Appends ``(default: X)`` to an option's help unless it says its default already or has none
    worth showing (None, False, an empty list)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if (text and "default" not in text.lower() and "%(default)" not in text
                and default not in (None, False, argparse.SUPPRESS, [], ())
                and (action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE))):
            text += " (default: %(default)s)"
        return text


class CropweedParser(argparse.ArgumentParser):
    """No abbreviations (``--frame 5`` must not silently mean ``--frames 5``) and defaults shown;
    nested sub-commands (``cropweed bag info``) get the same, as argparse makes them of this class."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        kwargs.setdefault("allow_abbrev", False)
        kwargs.setdefault("formatter_class", _DefaultsFormatter)
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]


def _parser() -> tuple[argparse.ArgumentParser, argparse._SubParsersAction]:
    parser = CropweedParser(prog="cropweed", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"cropweed_ros {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, helptext) in COMMANDS.items():
        sub.add_parser(name, help=helptext, add_help=False)
    return parser, sub


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # progress and results as they happen, also when piped (`cropweed evaluate ... | tee log`)
    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            reconfigure(line_buffering=True)
    parser, _ = _parser()
    if not argv or argv[0] not in COMMANDS:
        parser.parse_args(argv or ["--help"])
        return 2
    name, rest = argv[0], argv[1:]
    modname, helptext = COMMANDS[name]
    try:
        module = importlib.import_module(modname)
    except ImportError as err:
        print(f"cropweed {name}: not available ({err})", file=sys.stderr)
        return 2
    sub = CropweedParser(prog=f"cropweed {name}", description=helptext)
    module.add_arguments(sub)
    args = sub.parse_args(rest)
    try:
        return int(module.run(args) or 0)
    except CropweedError as err:
        _close_bars()
        print(f"cropweed {name}: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        _close_bars()
        print(f"cropweed {name}: interrupted", file=sys.stderr)
        return 130


def _close_bars() -> None:
    """End the progress bars still open (their line), so that the error gets a line of its own."""
    tqdm = sys.modules.get("tqdm")
    for bar in list(getattr(getattr(tqdm, "tqdm", None), "_instances", None) or ()):
        try:
            bar.close()
        except Exception:  # a bar's own stream may be gone: the message matters more
            pass


if __name__ == "__main__":
    sys.exit(main())
