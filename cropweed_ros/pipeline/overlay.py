"""A picture for people: the image with the class colours blended in and the weed targets marked."""
from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from ..errors import InputError
from ..types import ClassId, colour_mask
from .targets import WeedTarget

__all__ = ["make_overlay", "legend_strip", "drawn_legend", "overlay_with_legend"]

_TARGET_COLOUR = (255, 255, 0)  # yellow: a target to treat
_WITHHELD_COLOUR = (255, 0, 255)  # magenta: near a crop, not treated
#: the longest legend entry: it sets the legend's text size on narrow pictures
_LONGEST_ENTRY = "weed target to stamp (tracker id)"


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


def legend_strip(width: int, *, targets: bool = False, withheld: bool = False, masks: bool = False
                 ) -> np.ndarray:
    """An RGB strip (h, ``width``, 3) uint8 that explains the pictures' colours: the class tints
    (and, with ``masks``, the plain colour masks) and the target circles the pictures draw:
    ``targets`` (to stamp) and ``withheld`` (too close to a crop). Name only what is drawn."""
    from ..types import CLASS_COLOURS
    entries: list[tuple[str, tuple[int, int, int], str]] = [
        ("soil" + (" (black in masks)" if masks else " (no tint)"), CLASS_COLOURS[0], "box"),
        ("crop", CLASS_COLOURS[1], "box"), ("weed", CLASS_COLOURS[2], "box")]
    if targets:
        entries.append(("weed target to stamp (tracker id)", _TARGET_COLOUR, "circle"))
    if withheld:
        entries.append(("withheld: too close to a crop", _WITHHELD_COLOUR, "circle"))
    return _strip(entries, width)


def drawn_legend(width: int, labels: np.ndarray, targets: Sequence[WeedTarget] = ()) -> np.ndarray:
    """The legend of one :func:`make_overlay` picture, with only what it shows: the classes present
    in ``labels`` (crop, weed) and the kinds of circles drawn (target to stamp, withheld)."""
    from ..types import CLASS_COLOURS
    present = set(np.unique(labels).tolist())
    entries: list[tuple[str, tuple[int, int, int], str]] = [
        (name, CLASS_COLOURS[int(c)], "box") for name, c in (("crop", ClassId.CROP), ("weed", ClassId.WEED))
        if int(c) in present]
    if any(not t.near_crop for t in targets):
        entries.append(("weed target to stamp (tracker id)", _TARGET_COLOUR, "circle"))
    if any(t.near_crop for t in targets):
        entries.append(("withheld: too close to a crop", _WITHHELD_COLOUR, "circle"))
    if not entries:
        entries.append(("no crop or weed found (soil only)", CLASS_COLOURS[0], "box"))
    return _strip(entries, width)


def overlay_with_legend(image: np.ndarray, labels: np.ndarray, targets: Sequence[WeedTarget] = ()
                        ) -> np.ndarray:
    """:func:`make_overlay` with its :func:`drawn_legend` below it, RGB (H + h, W, 3) uint8."""
    picture = make_overlay(image, labels, targets)
    return np.concatenate([picture, drawn_legend(picture.shape[1], labels, targets)], axis=0)


def _strip(entries: Sequence[tuple[str, tuple[int, int, int], str]], width: int) -> np.ndarray:
    """Legend entries (text, RGB colour, 'box' | 'circle') in lines that fit ``width``; on narrow
    pictures the text shrinks (down to 0.3) by the width alone, so pictures of one size get one
    text size whatever their entries."""
    font, thick = cv2.FONT_HERSHEY_SIMPLEX, 1
    scale = 0.5
    widest = cv2.getTextSize(_LONGEST_ENTRY, font, scale, thick)[0][0] + 48
    if widest > width:
        scale = max(0.3, scale * width / widest)
    k = scale / 0.5
    pad, sw, gap = max(4, round(10 * k)), max(8, round(16 * k)), round(6 * k)
    items = []
    for text, colour, kind in entries:
        (tw, _), _ = cv2.getTextSize(text, font, scale, thick)
        items.append((text, colour, kind, sw + gap + tw + round(18 * k)))
    lines: list[list[tuple[str, tuple[int, int, int], str, int]]] = [[]]
    used = pad
    for it in items:
        if used + it[3] > width and lines[-1]:
            lines.append([])
            used = pad
        lines[-1].append(it)
        used += it[3]
    line_h = max(14, round(26 * k))
    out = np.full((pad + line_h * len(lines), width, 3), 40, np.uint8)
    for row, line in enumerate(lines):
        x, y = pad, pad + row * line_h + line_h // 2
        for text, colour, kind, w in line:
            if kind == "box":
                cv2.rectangle(out, (x, y - sw // 2), (x + sw, y + sw // 2), colour, -1)
                cv2.rectangle(out, (x, y - sw // 2), (x + sw, y + sw // 2), (160, 160, 160), 1)
            else:
                cv2.circle(out, (x + sw // 2, y), sw // 2 - 1, colour, 2, cv2.LINE_AA)
            cv2.putText(out, text, (x + sw + gap, y + round(5 * k)), font, scale, (235, 235, 235), thick,
                        cv2.LINE_AA)
            x += w
    return out
