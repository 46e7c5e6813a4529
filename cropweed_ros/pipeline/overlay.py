"""A picture for people: the image with the class colours blended in and the weed targets marked."""
from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from ..errors import InputError
from ..types import ClassId, colour_mask
from .targets import WeedTarget

__all__ = ["make_overlay", "legend_strip"]

_TARGET_COLOUR = (255, 255, 0)  # yellow: a target to treat
_WITHHELD_COLOUR = (255, 0, 255)  # magenta: near a crop, not treated


def make_overlay(image: np.ndarray, labels: np.ndarray, targets: Sequence[WeedTarget] = (),
                 alpha: float = 0.45) -> np.ndarray:
    """RGB(N) image (H, W, C) uint8 + labels (H, W) -> RGB (H, W, 3) uint8 with targets drawn."""
    if image.ndim == 2:
        image = image[:, :, None]
    if image.ndim != 3 or image.dtype != np.uint8:
        raise InputError(f"overlay needs an (H, W, C) uint8 image, got {image.shape} {image.dtype}")
    if labels.shape != image.shape[:2]:
        raise InputError(f"overlay: labels shape {labels.shape} != image {image.shape[:2]}")
    rgb = np.repeat(image, 3, axis=2) if image.shape[2] == 1 else image[:, :, :3]
    out = rgb.copy()
    colours = colour_mask(labels)
    fg = labels != ClassId.SOIL
    out[fg] = (out[fg] * (1.0 - alpha) + colours[fg] * alpha).astype(np.uint8)
    h = image.shape[0]
    radius = max(3, h // 60)
    scale = max(0.35, h / 1200.0)
    thick = max(1, h // 400)
    for t in targets:
        colour = _WITHHELD_COLOUR if t.near_crop else _TARGET_COLOUR
        centre = (int(round(t.u)), int(round(t.v)))
        cv2.circle(out, centre, radius, colour, thick, cv2.LINE_AA)
        cv2.putText(out, str(t.id), (centre[0] + radius + 2, centre[1] - radius), cv2.FONT_HERSHEY_SIMPLEX,
                    scale, colour, thick, cv2.LINE_AA)
    return np.ascontiguousarray(out)


def legend_strip(width: int, *, targets: bool = True, masks: bool = False) -> np.ndarray:
    """An RGB strip (h, ``width``, 3) uint8 that explains the pictures' colours: the class tints
    (and, with ``masks``, the plain colour masks) and, with ``targets``, the target circles."""
    from ..types import CLASS_COLOURS
    entries: list[tuple[str, tuple[int, int, int], str]] = [
        ("soil" + (" (black in masks)" if masks else " (no tint)"), CLASS_COLOURS[0], "box"),
        ("crop", CLASS_COLOURS[1], "box"), ("weed", CLASS_COLOURS[2], "box")]
    if targets:
        entries += [("weed target to stamp (tracker id)", _TARGET_COLOUR, "circle"),
                    ("withheld: too close to a crop", _WITHHELD_COLOUR, "circle")]
    scale, thick = 0.5, 1
    pad, sw = 10, 16
    items = []
    for text, colour, kind in entries:
        (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)
        items.append((text, colour, kind, sw + 6 + tw + 18))
    lines: list[list[tuple[str, tuple[int, int, int], str, int]]] = [[]]
    used = pad
    for it in items:
        if used + it[3] > width and lines[-1]:
            lines.append([])
            used = pad
        lines[-1].append(it)
        used += it[3]
    line_h = 26
    out = np.full((pad + line_h * len(lines), width, 3), 40, np.uint8)
    for row, line in enumerate(lines):
        x, y = pad, pad + row * line_h + line_h // 2
        for text, colour, kind, w in line:
            if kind == "box":
                cv2.rectangle(out, (x, y - sw // 2), (x + sw, y + sw // 2), colour, -1)
                cv2.rectangle(out, (x, y - sw // 2), (x + sw, y + sw // 2), (160, 160, 160), 1)
            else:
                cv2.circle(out, (x + sw // 2, y), sw // 2 - 1, colour, 2, cv2.LINE_AA)
            cv2.putText(out, text, (x + sw + 6, y + 5), cv2.FONT_HERSHEY_SIMPLEX, scale, (235, 235, 235), thick,
                        cv2.LINE_AA)
            x += w
    return out
