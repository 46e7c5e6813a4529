"""The shared body of the nodes' entry points: parse, start, spin, and exit with a status."""
from __future__ import annotations

import argparse
import dataclasses
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from ..errors import ConfigError, CropweedError
from ..resources import share_dirs
from .launcher import use_shipped_dds_profile

__all__ = ["run_node", "resolve_params_files", "given_parameters", "precheck_parameters", "segmenter_main"]

#: rcl's options that take a parameters file
_PARAMS_FLAGS = ("--params-file",)


def resolve_params_files(argv: Sequence[str], cwd: Path | None = None) -> tuple[list[str], list[str]]:
    """``argv`` with each ``--params-file FILE`` (inside ``--ros-args``) made absolute, and notes.

    A relative FILE that is not in the working directory is looked up in the package's share
    directories (``config/segmenter.yaml`` then works from anywhere, as after ``colcon build`` or
    ``pip install``); a file found nowhere raises a ConfigError that lists the places tried.
    """
    cwd = Path.cwd() if cwd is None else cwd
    out, notes = list(argv), []
    in_ros = False
    for i, arg in enumerate(out):
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg in _PARAMS_FLAGS:
            if i + 1 >= len(out) or out[i + 1].startswith("-"):
                raise ConfigError(f"{arg} needs a file: {arg} config/segmenter.yaml")
            given = Path(out[i + 1]).expanduser()
            here = given if given.is_absolute() else cwd / given
            if here.is_file():
                out[i + 1] = str(here)
                continue
            tried = [here] + ([] if given.is_absolute() else [share / given for share in share_dirs()])
            found = next((t for t in tried[1:] if t.is_file()), None)
            if found is None:
                raise ConfigError(f"params file {str(given)!r} not found (looked in: "
                                  + ", ".join(str(t) for t in tried) + ")")
            out[i + 1] = str(found)
            notes.append(f"params file {given} is not in {cwd}; using {found}")
    return out, notes


#: parameters every rclpy node declares itself (name -> type of its value)
_RCLPY_PARAMS: dict[str, type] = {"use_sim_time": bool, "start_type_description_service": bool}


def _section_matches(key: str, fqn: str) -> bool:
    """Whether a params-file section ``key`` (``/**``, ``/**/segmenter``, ``segmenter``) applies to
    the node ``fqn`` (``/segmenter``), with rcl's wildcards: ``**`` any number of tokens, ``*`` one."""
    key = "/" + key.strip("/") if key.strip("/") else "/"
    pattern = "".join("(/[^/]+)*" if tok == "**" else "/[^/]+" if tok == "*" else "/" + re.escape(tok)
                      for tok in key.strip("/").split("/") if tok)
    return re.fullmatch(pattern or "/", fqn) is not None


def _flatten(prefix: str, values: Mapping[str, Any], out: dict[str, Any]) -> None:
    for k, v in values.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            _flatten(name + ".", v, out)
        else:
            out[name] = v


def given_parameters(argv: Sequence[str], node_name: str) -> dict[str, Any] | None:
    """The parameters that ``argv`` (params files resolved) gives the node ``node_name``: each
    ``--params-file``'s sections that match the node, then each ``-p name:=value`` (values read as
    YAML, as rcl reads them); later ones win. None when the node is renamed or moved (``-r
    __node:=``, ``__ns:=``) or a file cannot be read: the node's own checks then decide."""
    import yaml
    values: dict[str, Any] = {}
    in_ros = False
    fqn = "/" + node_name
    args = list(argv)
    for i, arg in enumerate(args):
        if arg == "--ros-args":
            in_ros = True
            continue
        if arg == "--":
            in_ros = False
            continue
        if not in_ros or i + 1 >= len(args):
            continue
        nxt = args[i + 1]
        if arg in ("-r", "--remap") and nxt.split(":=")[0].split(":")[-1] in ("__node", "__name", "__ns"):
            return None
        if arg in _PARAMS_FLAGS:
            try:
                doc = yaml.safe_load(Path(nxt).read_text())
            except (OSError, yaml.YAMLError):
                return None
            if not isinstance(doc, Mapping):
                return None
            for key, section in doc.items():
                if (isinstance(key, str) and _section_matches(key, fqn) and isinstance(section, Mapping)
                        and isinstance(section.get("ros__parameters"), Mapping)):
                    _flatten("", section["ros__parameters"], values)
        elif arg in ("-p", "--param") and ":=" in nxt:
            name, text = nxt.split(":=", 1)
            if ":" in name:  # node:name:=value, for one node
                target, name = name.rsplit(":", 1)
                if target.lstrip("/") != node_name:
                    continue
            try:
                values[name] = yaml.safe_load(text) if text else text
            except yaml.YAMLError:
                values[name] = text
    return values


def precheck_parameters(values: Mapping[str, Any], node_name: str, defaults: object,
                        validate: Callable[[str, Any], str | None]) -> None:
    """Reject what the node would reject, before it imports torch and the pipeline (seconds):
    unknown names (with a did-you-mean), wrong types and values out of range. ``defaults`` is the
    node's parameter dataclass, ``validate`` its per-parameter check."""
    from .parameters import FOREIGN_PREFIXES, unknown_message
    fields = {f.name for f in dataclasses.fields(defaults)}  # type: ignore[arg-type]
    known = fields | set(_RCLPY_PARAMS)
    unknown = sorted(n for n in values if n not in known and not n.startswith(FOREIGN_PREFIXES))
    if unknown:
        raise ConfigError(unknown_message(unknown, sorted(known), node_name))
    for name, value in values.items():
        if name in _RCLPY_PARAMS:
            if not isinstance(value, _RCLPY_PARAMS[name]):
                raise ConfigError(f"{name}: expected {_RCLPY_PARAMS[name].__name__}, got {value!r}")
        elif name in fields and value is not None:
            reason = validate(name, value)
            if reason:
                raise ConfigError(reason)


def segmenter_main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``segmenter``: its parameters (and the model file's metadata) are checked
    first, in well under a second, then the node (torch, the pipeline) is imported and started."""
    from ..model.metadata import read_metadata
    from .params import SegmenterParams, validate_value
    argv = list(sys.argv if args is None else args)
    try:
        resolved, notes = resolve_params_files(argv)
        for note in notes:
            print(f"segmenter: {note}", file=sys.stderr)
        values = given_parameters(resolved, "segmenter")
        if values is not None:
            precheck_parameters(values, "segmenter", SegmenterParams(), validate_value)
            if values.get("model_path"):
                read_metadata(str(values["model_path"]))
    except CropweedError as err:
        print(f"segmenter: fatal: {err}", file=sys.stderr)
        return 1
    from .node import main
    return main(resolved)  # params files made absolute: the node finds them without a second note


def run_node(name: str, factory: Callable[[], Node], parser: argparse.ArgumentParser,
             argv: Sequence[str]) -> int:
    """0 after a clean shutdown (Ctrl-C after ``ready`` included); 1 with one ``<name>: fatal: ...``
    line when the node cannot start (bad model, bad parameter, missing params file); 2 for ROS
    arguments rcl cannot parse; 130 when interrupted during start-up.

    The node's ``ready_message`` (if any) is logged here, once the executor holds the node, so a
    signal that follows the ``ready`` line always lands in the spin and stops the node cleanly.

    This is an entry point's body and owns the process's SIGINT: the first one stops the node,
    later ones (a second Ctrl-C, a supervisor that repeats the signal) are ignored while it stops.
    """
    try:
        from rclpy._rclpy_pybind11 import RCLError  # rcl's argument errors derive from it
    except ImportError:  # another rclpy layout: fall back to any exception rcl raises
        RCLError = Exception  # type: ignore[assignment,misc]
    try:
        argv, notes = resolve_params_files(argv)
    except CropweedError as err:
        print(f"{name}: fatal: {err}", file=sys.stderr)
        return 1
    try:
        rest = remove_ros_args(argv)
    except RCLError as err:  # RCLInvalidROSArgsError and friends: one line, not a traceback
        print(f"{name}: fatal: bad ROS arguments: {_rcl_reason(err)}", file=sys.stderr)
        return 2
    parser.parse_args(rest[1:])  # --help exits here, before rclpy starts
    for note in notes:
        print(f"{name}: {note}", file=sys.stderr)
    _interrupt_once()  # before rclpy.init: rclpy's own handler chains to this one
    use_shipped_dds_profile()  # unless one is set: the larger SHM segment for image-sized messages
    try:
        rclpy.init(args=argv)
    except RCLError as err:
        print(f"{name}: fatal: bad ROS arguments: {_rcl_reason(err)}", file=sys.stderr)
        return 2
    try:
        node = factory()
    except CropweedError as err:
        print(f"{name}: fatal: {err}", file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    except KeyboardInterrupt:
        rclpy.try_shutdown()
        return 130
    executor = SingleThreadedExecutor()
    try:
        executor.add_node(node)
        ready = getattr(node, "ready_message", None)
        if ready:
            node.get_logger().info(ready)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # rclpy's SIGINT handler shuts the context down; a signal that comes while the executor is
        # building its wait set surfaces as "context is not valid": that is a clean stop too
        if rclpy.ok():
            raise
    finally:
        _stop_quietly([executor.shutdown, node.destroy_node, rclpy.try_shutdown])
    return 0


def _stop_quietly(steps: Sequence[Callable[[], object]]) -> None:
    """Run the clean-up steps to the end although a Ctrl-C comes while the node stops (the first
    one, when the spin ended for another reason; later ones never raise, see _interrupt_once). A
    step that a signal interrupts is run again (each is safe to repeat; the node's worker join is
    bounded)."""
    for step in steps:
        while True:
            try:
                step()
                break
            except KeyboardInterrupt:
                continue


def _interrupt_once() -> None:
    """SIGINT raises KeyboardInterrupt once; later ones are ignored.

    A second SIGINT used to arrive in the ``finally`` of the spin before the clean-up had ignored
    SIGINT (Python runs the handler between any two bytecodes), and the node exited with -2 and a
    traceback. Deciding in the handler itself leaves no such window.
    """
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        return
    fired = False

    def handler(signum: int, frame: object) -> None:
        nonlocal fired
        if not fired:
            fired = True
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)


def _rcl_reason(err: Exception) -> str:
    """rcl's message without the C source locations (``, at /project/src/...``)."""
    text = str(err).strip()
    return text.split(", at /")[0].removeprefix("Failed to parse ROS arguments: ")


if __name__ == "__main__":
    sys.exit(segmenter_main())
