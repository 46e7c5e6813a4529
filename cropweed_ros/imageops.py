"""Image operations shared by training, evaluation and the pipeline (OpenCV and numpy only)."""
from __future__ import annotations

import cv2
import numpy as np

__all__ = ["resize_area", "labels_from_probs"]


def resize_area(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """``image`` resized to ``width`` x ``height`` with area averaging: the one image resize of
    training, evaluation and the pipeline (labels go nearest-neighbour, elsewhere).

    OpenCV's INTER_AREA is exact but slow for large non-integer factors (7.6 ms for a real 1296x966
    4-channel BoniRob frame to 128x96 on one AVX2 core). While 4x or more is left in both axes and
    both sides are even, the image is first halved with exact 2x2 means (OpenCV's fast path), then
    area-resized the rest of the way: 1.9 ms on that frame,
    within 2-4 grey values of INTER_AREA (mean 0.2-0.3): the weights of a window's edge pixels
    differ (measured against ``cv2.resize(..., INTER_AREA)``)."""
    h, w = image.shape[:2]
    if (w, h) == (width, height):
        return image
    while w >= 4 * width and h >= 4 * height and w % 2 == 0 and h % 2 == 0:
        w, h = w // 2, h // 2
        image = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)


def labels_from_probs(probs: np.ndarray, width: int, height: int) -> np.ndarray:
    """Class labels (H, W) uint8 at ``width`` x ``height`` from class probabilities (C, h, w):
    bilinear upsampling of the probabilities (pixel centres aligned, as OpenCV and
    ``align_corners=False``), then argmax (ties to the lower class id). Class edges then follow
    the probabilities between the model's pixels instead of its pixel grid, which matters for
    thin leaves and small plants when the camera's resolution is above the model's.

    The probabilities are quantised to 1/255 first: OpenCV's uint8 bilinear path and a running
    comparison take ~7 ms for a 128x96 mask to 1296x966 on one core, against ~50 ms for float32
    and argmax; the labels differ only where two classes are within 1/255 of each other."""
    c, h, w = probs.shape
    if (w, h) == (width, height):
        return probs.argmax(0).astype(np.uint8)
    q = np.clip(probs * 255.0 + 0.5, 0, 255).astype(np.uint8)
    up = [cv2.resize(np.ascontiguousarray(q[k]), (width, height), interpolation=cv2.INTER_LINEAR)
          for k in range(c)]
    labels = np.zeros((height, width), np.uint8)
    best = up[0]
    for k in range(1, c):
        better = up[k] > best
        labels[better] = k
        best = np.maximum(best, up[k])
    return labels
