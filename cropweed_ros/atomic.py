"""Atomic outputs: write into a hidden staging folder beside OUT, rename it to OUT at the end.

``with staged_output(out) as tmp: write(tmp)`` leaves OUT complete or absent: an exception or
Ctrl-C removes the staging folder; a SIGKILL (or power loss) leaves ``.OUT.tmp-PID`` behind, which
the next run for the same OUT removes once PID no longer runs (:func:`clean_stale`). A partial
output never carries OUT's name, so it never looks complete.
"""
from __future__ import annotations

import os
import re
import shutil
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import CropweedError

__all__ = ["staging_dir", "clean_stale", "staged_output"]


def staging_dir(out: Path, pid: int | None = None) -> Path:
    """The hidden staging folder of ``out`` for process ``pid`` (default: this one)."""
    return out.parent / f".{out.name}.tmp-{os.getpid() if pid is None else pid}"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def clean_stale(out: Path, *, quiet: bool = False) -> list[Path]:
    """Remove staging folders of ``out`` left by processes that no longer run; returns them."""
    removed: list[Path] = []
    if not out.parent.is_dir():
        return removed
    pattern = re.compile(rf"^\.{re.escape(out.name)}\.tmp-(\d+)$")
    for p in out.parent.iterdir():
        m = pattern.match(p.name)
        if m and int(m.group(1)) != os.getpid() and not _alive(int(m.group(1))):
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
            if not quiet:
                print(f"removed {p}: the partial output of an interrupted run (process {m.group(1)})",
                      file=sys.stderr)
    return removed


@contextmanager
def staged_output(out: Path, *, error: type[CropweedError] = CropweedError) -> Iterator[Path]:
    """Yield the path to write (``<staging>/<out.name>``); rename it to ``out`` on success."""
    out = Path(out)
    if out.exists():
        raise error(f"{out}: output exists already, not overwriting")
    out.parent.mkdir(parents=True, exist_ok=True)
    clean_stale(out)
    tmp_dir = staging_dir(out)
    shutil.rmtree(tmp_dir, ignore_errors=True)
    tmp_dir.mkdir()
    try:
        tmp = tmp_dir / out.name
        yield tmp
        if not tmp.exists():
            raise error(f"{out}: nothing was written")
        tmp.rename(out)
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)
