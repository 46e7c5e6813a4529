"""Find the ``segmenter`` executable the way ``ros2 run cropweed_ros segmenter`` does.

``ros2 run`` looks the package up in the ament index (``AMENT_PREFIX_PATH``) and runs
``<prefix>/lib/<package>/<executable>``. Editable (pip) installs are not in the index; then the
console script on ``PATH`` is used, and as the last resort ``python -m cropweed_ros.ros.node``.
:class:`Executable` says which of these was used.
"""
from __future__ import annotations

import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Executable", "resolve_executable", "AMENT", "PATH", "MODULE"]

PACKAGE = "cropweed_ros"
AMENT, PATH, MODULE = "ament index", "console script on PATH", "python -m"
_MODULES = {"segmenter": "cropweed_ros.ros.node"}


@dataclass(frozen=True)
class Executable:
    """A command line that starts the node, and how it was found (AMENT, PATH or MODULE)."""

    argv: tuple[str, ...]
    how: str

    def describe(self) -> str:
        return f"{' '.join(self.argv)} (found via {self.how})"


def _ament_lookup(package: str, executable: str) -> Path | None:
    if not os.environ.get("AMENT_PREFIX_PATH"):
        return None
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    except ImportError:
        return None
    try:
        prefix = Path(get_package_prefix(package))
    except (PackageNotFoundError, ValueError, LookupError):
        return None
    path = prefix / "lib" / package / executable
    return path if path.is_file() and os.access(path, os.X_OK) else None


def resolve_executable(executable: str = "segmenter", package: str = PACKAGE) -> Executable:
    """The ``executable`` of ``package``: ament index first, then PATH, then ``python -m``."""
    found = _ament_lookup(package, executable)
    if found is not None:
        return Executable((str(found),), AMENT)
    on_path = shutil.which(executable, path=os.pathsep.join(
        [str(Path(sys.executable).parent), os.environ.get("PATH", "")]))
    if on_path is not None:
        return Executable((on_path,), PATH)
    module = _MODULES.get(executable)
    if module is None:
        raise FileNotFoundError(f"{package}/{executable}: not in the ament index (AMENT_PREFIX_PATH), "
                                f"not on PATH, and no module known for it")
    return Executable((sys.executable, "-m", module), MODULE)
