"""Every import in cropweed_ros runs down the layers, and the commands have a layer of their own.

:data:`LAYERS` is the one statement of the package's layering. A module may import its own package
and the packages of lower layers, never a package of its own layer or of a higher one; that holds
for function-local and ``TYPE_CHECKING`` imports too, so the table is the import graph's order
(it cannot have cycles). No module imports another package's private (``_name``) names. The
source is read with :mod:`ast`; nothing is imported, each file parsed once per run.
"""
from __future__ import annotations

import ast
import functools
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE = "cropweed_ros"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE

#: low to high; ``__init__`` is the package root (``__version__``). samples/ is package data, no code.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "__init__"),           # the exception types
    ("types", "config", "atomic", "strictjson", "resources", "imageops", "report"),
    #                                   value types, YAML -> dataclasses, atomic output, strict JSON,
    #                                   shipped files, image resizing, the HTML report helpers
    ("keyframes", "codec"),           # the keyframe rule; the message codec (parse/build)
    ("cdr",),                         # CDR (de)serialisation on the codec
    ("model", "data", "eval"),        # network, artifact, inference; dataset readers; metrics, weak truth
    ("pipeline",),                    # frames -> labels, targets, tracks
    ("outputs", "sim"),               # the pipeline's output messages; the field simulator
    ("bags", "actuator"),             # offline processing of bags; the stamping tool's scheduler
    ("train",),                       # training, adaptation, the experiments' recipes
    ("ros",),                         # the rclpy nodes (the only place rclpy is imported)
    ("commands",),                    # the `cropweed` subcommands: they may use every layer
    ("cli",),                         # the `cropweed` dispatcher
)

LAYER = {name: i for i, names in enumerate(LAYERS) for name in names}


@dataclass(frozen=True)
class Import:
    """One intra-package import: where it is, its text, the module it resolves to, the name it takes
    from that module ('' when it takes the module itself) and the local name bound to a module."""

    file: str
    line: int
    text: str
    target: str          # dotted module name, e.g. cropweed_ros.model.bench
    name: str = ""
    bound: str | None = None

    @property
    def where(self) -> str:
        return f"{self.file}:{self.line}"


def module_name(rel: str) -> str:
    """cropweed_ros/model/bench.py -> cropweed_ros.model.bench; a package's __init__.py -> the package."""
    parts = Path(rel).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def package_of(module: str) -> str:
    """The top-level package of a dotted module name: cropweed_ros.model.bench -> model."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


@functools.cache
def is_module(dotted: str) -> bool:
    rel = ROOT.parent.joinpath(*dotted.split("."))
    return rel.with_suffix(".py").is_file() or (rel / "__init__.py").is_file()


def sources() -> dict[str, str]:
    """Every module of the package: repository-relative path -> source text."""
    return dict(_sources())


@functools.lru_cache(maxsize=1)
def _sources() -> tuple[tuple[str, str], ...]:
    return tuple((str(p.relative_to(ROOT.parent)), p.read_text()) for p in sorted(ROOT.rglob("*.py")))


def _is_import_module(node: ast.Call) -> bool:
    func = node.func
    name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else ""
    return (name == "import_module" and bool(node.args) and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str) and node.args[0].value.startswith(PACKAGE + "."))


def imports(rel: str, text: str) -> Iterator[Import]:
    """Every import of a cropweed_ros module in one source file, wherever it stands (module level,
    in a function, under ``if TYPE_CHECKING``), and ``importlib.import_module`` of a literal name."""
    return iter(_imports(rel, text))


@functools.cache
def _imports(rel: str, text: str) -> tuple[Import, ...]:
    return tuple(_find_imports(rel, text))


def _source_lines(text: str, node: ast.stmt) -> str:
    """The statement's text, on one line (ast.get_source_segment re-splits the file on every call)."""
    lines = _lines(text)[node.lineno - 1:(node.end_lineno or node.lineno)]
    return " ".join(line.strip() for line in lines)


@functools.cache
def tree(rel: str, text: str) -> ast.Module:
    """The parsed module (parsed once per test session)."""
    return ast.parse(text, filename=rel)


@functools.cache
def _lines(text: str) -> tuple[str, ...]:
    return tuple(text.splitlines())


def _find_imports(rel: str, text: str) -> Iterator[Import]:
    here = module_name(rel).split(".")
    package = here if rel.endswith("__init__.py") else here[:-1]
    nodes = [n for n in ast.walk(tree(rel, text)) if isinstance(n, ast.ImportFrom | ast.Import | ast.Call)]
    for node in sorted(nodes, key=lambda n: (n.lineno, n.col_offset)):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                assert node.level <= len(package), f"{rel}:{node.lineno}: relative import beyond {PACKAGE}"
                base = package[:len(package) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            if module != PACKAGE and not module.startswith(PACKAGE + "."):
                continue
            segment = _source_lines(text, node)
            for alias in node.names:
                sub = f"{module}.{alias.name}"
                if is_module(sub):  # `from .. import strictjson` takes a module: the import goes there
                    yield Import(rel, node.lineno, segment, sub, bound=alias.asname or alias.name)
                else:
                    yield Import(rel, node.lineno, segment, module, alias.name)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == PACKAGE or alias.name.startswith(PACKAGE + "."):
                    yield Import(rel, node.lineno, f"import {alias.name}", alias.name, bound=alias.asname)
        elif isinstance(node, ast.Call) and _is_import_module(node):
            name = node.args[0].value  # type: ignore[attr-defined]
            yield Import(rel, node.lineno, f"import_module({name!r})", name)


def layer_violations(files: dict[str, str]) -> list[str]:
    wrong = []
    for rel, text in files.items():
        src = package_of(module_name(rel))
        for imp in imports(rel, text):
            dst = package_of(imp.target)
            if not is_module(imp.target):
                wrong.append(f"{imp.where}: `{imp.text}`: there is no module {imp.target}")
            elif dst not in LAYER or src not in LAYER:
                wrong.append(f"{imp.where}: `{imp.text}`: {dst if dst not in LAYER else src} is not in LAYERS")
            elif dst != src and LAYER[dst] >= LAYER[src]:
                whose = "its own layer" if LAYER[dst] == LAYER[src] else "a higher layer"
                wrong.append(f"{imp.where}: `{imp.text}` imports {dst} (layer {LAYER[dst]}: "
                             f"{', '.join(LAYERS[LAYER[dst]])}) into {src} (layer {LAYER[src]}), {whose}")
    return list(dict.fromkeys(wrong))  # several names of one import: one line


def private_violations(files: dict[str, str]) -> list[str]:
    def private(name: str) -> bool:
        return name.startswith("_") and not name.startswith("__")

    wrong = []
    for rel, text in files.items():
        src = package_of(module_name(rel))
        theirs: dict[str, str] = {}  # local name -> a module of another package
        for imp in imports(rel, text):
            dst = package_of(imp.target)
            if dst == src:
                continue
            taken = [n for n in (*imp.target.split(".")[1:], imp.name) if private(n)]
            if taken:
                wrong.append(f"{imp.where}: `{imp.text}` takes {', '.join(taken)} from {dst}")
            if imp.bound:
                theirs[imp.bound] = dst
        for node in ast.walk(tree(rel, text)):  # `from ..eval import weaktruth` ... `weaktruth._x`
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in theirs
                    and private(node.attr)):
                wrong.append(f"{rel}:{node.lineno}: `{node.value.id}.{node.attr}` is private to {theirs[node.value.id]}")
    return wrong


def test_layers_name_every_package_once() -> None:
    names = [n for layer in LAYERS for n in layer]
    twice = sorted({n for n in names if names.count(n) > 1})
    assert not twice, f"listed twice in LAYERS: {twice}"
    present = {package_of(module_name(rel)) for rel in sources()}
    assert not present - set(names), f"packages missing from LAYERS (add each at its layer): {sorted(present - set(names))}"
    assert not set(names) - present, f"LAYERS names what the package does not have: {sorted(set(names) - present)}"


def test_every_import_runs_down_the_layers() -> None:
    wrong = layer_violations(sources())
    assert not wrong, ("a module may import its own package and the layers below it (LAYERS in "
                       "test/test_layers.py):\n" + "\n".join(wrong))


#: third-party modules only one package may import: the ROS-free core stays installable without them
OWNED = {"rclpy": "ros"}


def test_rclpy_is_imported_only_by_the_node_adapter() -> None:
    wrong = []
    for rel, text in sources().items():
        owner = package_of(module_name(rel))
        for node in ast.walk(tree(rel, text)):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
            for name in names:
                top = name.split(".")[0]
                if top in OWNED and OWNED[top] != owner:
                    wrong.append(f"{rel}:{node.lineno}: imports {name}; only {PACKAGE}/{OWNED[top]}/ may")
    assert not wrong, "\n".join(wrong)


def test_no_package_imports_another_packages_private_names() -> None:
    wrong = private_violations(sources())
    assert not wrong, "a package's _private names are its own:\n" + "\n".join(wrong)


def registry() -> dict[str, str]:
    """cli.COMMANDS as written (subcommand -> module), read without importing the cli."""
    for node in ast.parse((ROOT / "cli.py").read_text()).body:
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and node.target.id == "COMMANDS":
            assert node.value is not None
            return {name: module for name, (module, _help) in ast.literal_eval(node.value).items()}
    raise AssertionError("cropweed_ros/cli.py: no COMMANDS")


def test_the_commands_live_in_their_layer() -> None:
    wrong = []
    for name, module in registry().items():
        if not is_module(module):
            wrong.append(f"cropweed {name}: there is no module {module}")
        elif package_of(module) != "commands":
            wrong.append(f"cropweed {name}: {module} is not in {PACKAGE}/commands/")
    assert not wrong, "\n".join(wrong)
    strays = sorted(set(module_name(rel) for rel in sources() if rel.startswith(f"{PACKAGE}/commands/")
                        and not rel.endswith("__init__.py")) - set(registry().values()))
    assert not strays, f"modules in commands/ that no subcommand runs: {strays}"


@pytest.mark.parametrize("text, problem", [
    ("def f():\n    from ..train.stepbench import measure_train_step\n",
     r"cropweed_ros/actuator/bad.py:2: `from \.\.train\.stepbench import measure_train_step` imports train "
     r"\(layer 8: train\) into actuator \(layer 7\), a higher layer"),
    ("from ..bags import process\n", r"imports bags \(layer 7: bags, actuator\) into actuator \(layer 7\), its own layer"),
    ("import cropweed_ros.commands.demo as demo\n", r"imports commands .* a higher layer"),
    ("from ..sim.nosuch import x\n", r"there is no module cropweed_ros\.sim\.nosuch"),
])
def test_a_wrong_import_is_named(text: str, problem: str) -> None:
    """A bad import in a module of the actuator is found, with its file, line, text and layers."""
    wrong = layer_violations({f"{PACKAGE}/actuator/bad.py": text})
    assert len(wrong) == 1 and re.search(problem, wrong[0]), wrong


@pytest.mark.parametrize("text, problem", [
    ("from ..eval.weaktruth import plant_map, _lateral\n", "takes _lateral from eval"),
    ("from ..eval import weaktruth\nx = weaktruth._lateral\n", "`weaktruth._lateral` is private to eval"),
    ("from ..eval._private import x\n", "takes _private from eval"),
])
def test_a_private_import_is_named(text: str, problem: str) -> None:
    wrong = private_violations({f"{PACKAGE}/actuator/bad.py": text})
    assert len(wrong) == 1 and problem in wrong[0], wrong


def test_own_private_names_are_allowed() -> None:
    assert private_violations({f"{PACKAGE}/data/dataset.py": "from .bonirob import _read_png\n"}) == []
