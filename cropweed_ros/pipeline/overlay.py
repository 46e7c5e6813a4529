"""A picture for people: the image with the class colours blended in and the weed targets marked."""
from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from ..errors import InputError
from ..types import ClassId, colour_mask
from .targets import WeedTarget

__all__ = ["make_overlay"]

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
