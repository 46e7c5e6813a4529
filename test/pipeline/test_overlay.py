from __future__ import annotations

import numpy as np
import pytest

from cropweed_ros.errors import InputError
from cropweed_ros.pipeline.overlay import make_overlay
from cropweed_ros.pipeline.targets import WeedTarget
from cropweed_ros.types import ClassId


def test_overlay_blends_classes_and_draws_targets() -> None:
    img = np.full((60, 80, 4), 100, np.uint8)
    labels = np.zeros((60, 80), np.uint8)
    labels[:, :20] = ClassId.CROP
    labels[:, 60:] = ClassId.WEED
    plain = make_overlay(img, labels)
    assert plain.shape == (60, 80, 3) and plain.dtype == np.uint8
    assert plain[30, 40].tolist() == [100, 100, 100]  # soil untouched, NIR dropped
    assert plain[30, 5, 1] > 100 and plain[30, 5, 0] < 100  # crop greener
    assert plain[30, 70, 0] > 100 and plain[30, 70, 1] < 100  # weed redder
    target = WeedTarget(7, 0.0, 0.0, 1e-4, 0.9, False, 0.0, 1, 40.0, 30.0)
    drawn = make_overlay(img, labels, [target])
    assert (drawn != plain).any()


def test_overlay_errors_and_mono() -> None:
    labels = np.zeros((10, 10), np.uint8)
    assert make_overlay(np.zeros((10, 10), np.uint8), labels).shape == (10, 10, 3)
    with pytest.raises(InputError, match="labels shape"):
        make_overlay(np.zeros((10, 12, 4), np.uint8), labels)
    with pytest.raises(InputError, match="uint8"):
        make_overlay(np.zeros((10, 10, 4), np.float32), labels)
