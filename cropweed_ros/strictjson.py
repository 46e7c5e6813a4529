"""JSON that every parser reads: NaN and infinities written as ``null``, never as bare ``NaN``.

Python's :func:`json.dumps` writes ``NaN`` by default, which is not JSON (``jq``, browsers and
most JSON libraries refuse the file). Every JSON file the commands write goes through :func:`dumps`.
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

__all__ = ["dumps", "finite"]


def finite(obj: Any) -> Any:
    """``obj`` with every non-finite float (NaN, inf; numpy scalars too) replaced by None;
    tuples become lists, other values are returned as they are."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    item = getattr(obj, "item", None)  # numpy scalars
    if callable(item) and getattr(obj, "shape", None) == ():
        return finite(item())
    return obj


def dumps(obj: Any, **kwargs: Any) -> str:
    """:func:`json.dumps` of ``finite(obj)`` with ``allow_nan=False`` (a stray NaN fails loudly)."""
    return json.dumps(finite(obj), allow_nan=False, **kwargs)
