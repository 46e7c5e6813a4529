"""Image operations shared by training, evaluation and the pipeline (OpenCV and numpy only)."""
from __future__ import annotations

import cv2
import numpy as np

__all__ = ["resize_area"]


def resize_area(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """``image`` resized to ``width`` x ``height`` with area averaging: the one image resize of
    training, evaluation and the pipeline (labels go nearest-neighbour, elsewhere).

    OpenCV's INTER_AREA is exact but slow for large non-integer factors (7.6 ms for a real 1296x966
    4-channel BoniRob frame to 128x96 on one AVX2 core). While 4x or more is left in both axes and
    both sides are even, the image is first halved with exact 2x2 means (OpenCV's fast path), then
    area-resized the rest of the way: 1.9 ms on that frame (``python scripts/bench_resize.py``),
    within 2-4 grey values of INTER_AREA (mean 0.2-0.3): the weights of a window's edge pixels
    differ."""
    h, w = image.shape[:2]
    if (w, h) == (width, height):
        return image
    while w >= 4 * width and h >= 4 * height and w % 2 == 0 and h % 2 == 0:
        w, h = w // 2, h // 2
        image = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
