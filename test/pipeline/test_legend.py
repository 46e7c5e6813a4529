"""The pictures' colour legend."""
from __future__ import annotations

import numpy as np

from cropweed_ros.pipeline.overlay import legend_strip
from cropweed_ros.types import CLASS_COLOURS


def test_legend_shows_every_class_colour_and_the_target_circles() -> None:
    wide = legend_strip(1200)
    assert wide.shape[1] == 1200 and wide.dtype == np.uint8
    flat = {tuple(int(v) for v in px) for px in wide.reshape(-1, 3)}
    assert all(tuple(c) in flat for c in CLASS_COLOURS)
    assert (255, 255, 0) in flat and (255, 0, 255) in flat      # target and withheld circles
    narrow = legend_strip(300)
    assert narrow.shape[0] > wide.shape[0]                        # wraps onto more lines
    no_targets = legend_strip(1200, targets=False)
    assert (255, 255, 0) not in {tuple(int(v) for v in px) for px in no_targets.reshape(-1, 3)}
