"""What the values of a label mask mean: class indices in any order, or colours, mapped to ours.

A class map is written as ``VALUE:CLASS`` pairs separated by commas, where ``CLASS`` is ``soil``,
``crop`` or ``weed`` (our ids 0, 1, 2) and ``VALUE`` is a class index of a 1-channel mask
(``0:soil,1:weed,2:crop``) or a colour of a colour mask, ``#rrggbb`` or ``R/G/B``
(``#000000:soil,#ffff00:crop,#ff00ff:weed``). One map may hold both kinds. Without a map, 1-channel
masks hold our ids (0 soil, 1 crop, 2 weed) and colour masks the Sugar Beets colours (black soil,
(0,255,0) crop, (255,0,0) weed). A mask value the map does not name is an error that names the
file and the values, never a silent soil.
"""
from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import DatasetError, InputError
from ..types import CLASS_COLOURS, CLASS_NAMES

__all__ = ["ClassMap", "parse_class_map"]

_HEX = re.compile(r"^#([0-9a-fA-F]{6})$")
_TRIPLE = re.compile(r"^(\d{1,3})/(\d{1,3})/(\d{1,3})$")


@dataclass(frozen=True)
class ClassMap:
    """Mask value -> our class id, for index masks (``index``) and colour masks (``colours``, RGB)."""

    index: Mapping[int, int] = field(default_factory=lambda: {i: i for i in range(len(CLASS_NAMES))})
    colours: Mapping[tuple[int, int, int], int] = field(
        default_factory=lambda: {c: i for i, c in enumerate(CLASS_COLOURS)})
    text: str = ""

    def labels_from_index(self, mask: np.ndarray, source: str | Path) -> np.ndarray:
        """A 1-channel class-index mask -> our labels (H, W) uint8; unknown values raise DatasetError."""
        values = np.unique(mask)
        unknown = [int(v) for v in values if int(v) not in self.index]
        if unknown:
            raise DatasetError(f"{source}: mask values {unknown[:8]} are not in the class map "
                               f"({self.describe_index()}); give the mask's classes, e.g. "
                               "--classes 0:soil,1:weed,2:crop (data.classes in a training config)")
        lut = np.zeros(256, dtype=np.uint8)
        for v, c in self.index.items():
            lut[v] = c
        return lut[mask]

    def describe_index(self) -> str:
        return ",".join(f"{v}:{CLASS_NAMES[c]}" for v, c in sorted(self.index.items()))


def _class_id(name: str, text: str) -> int:
    key = name.strip().lower()
    if key not in CLASS_NAMES:
        raise InputError(f"class map {text!r}: unknown class {name!r}; known: {', '.join(CLASS_NAMES)}")
    return CLASS_NAMES.index(key)


def parse_class_map(text: str | None) -> ClassMap:
    """``0:soil,1:weed,2:crop`` / ``#000000:soil,#ff0000:crop,...`` -> ClassMap (None: the defaults).

    Only the kind the text gives is replaced: a map of indices keeps the default colours and vice
    versa."""
    if text is None or not text.strip():
        return ClassMap()
    index: dict[int, int] = {}
    colours: dict[tuple[int, int, int], int] = {}
    for part in text.split(","):
        if ":" not in part:
            raise InputError(f"class map {text!r}: expected VALUE:CLASS pairs, got {part!r}")
        value, name = (s.strip() for s in part.rsplit(":", 1))
        cid = _class_id(name, text)
        m, t = _HEX.match(value), _TRIPLE.match(value)
        if m:
            h = m.group(1)
            key: int | tuple[int, int, int] = (int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16))
        elif t:
            key = (int(t.group(1)), int(t.group(2)), int(t.group(3)))
            if max(key) > 255:
                raise InputError(f"class map {text!r}: colour {value!r} out of 0..255")
        elif value.isdigit() and int(value) <= 255:
            key = int(value)
        else:
            raise InputError(f"class map {text!r}: {value!r} is neither a class index 0..255 nor a colour "
                             "(#rrggbb or R/G/B)")
        table: dict = index if isinstance(key, int) else colours  # type: ignore[type-arg]
        if key in table:
            raise InputError(f"class map {text!r}: value {value!r} given twice")
        table[key] = cid
    default = ClassMap()
    return ClassMap(index or dict(default.index), colours or dict(default.colours), text)
