"""The pictures' colour legend."""
from __future__ import annotations

import numpy as np

from cropweed_ros.pipeline.overlay import legend_strip
from cropweed_ros.types import CLASS_COLOURS


def test_legend_shows_every_class_colour_and_only_the_circles_drawn() -> None:
    def colours(strip: np.ndarray) -> set[tuple[int, ...]]:
        return {tuple(int(v) for v in px) for px in strip.reshape(-1, 3)}
    wide = legend_strip(1200, targets=True, withheld=True)
    assert wide.shape[1] == 1200 and wide.dtype == np.uint8
    flat = colours(wide)
    assert all(tuple(c) in flat for c in CLASS_COLOURS)
    assert (255, 255, 0) in flat and (255, 0, 255) in flat      # target and withheld circles
    narrow = legend_strip(300, targets=True, withheld=True)
    assert narrow.shape[0] > wide.shape[0]                        # wraps onto more lines
    plain = colours(legend_strip(1200))                           # no circle drawn: none named
    assert (255, 255, 0) not in plain and (255, 0, 255) not in plain
    held_only = colours(legend_strip(1200, withheld=True))
    assert (255, 0, 255) in held_only and (255, 255, 0) not in held_only


def test_drawn_legend_shows_only_what_the_overlay_draws() -> None:
    from cropweed_ros.pipeline.overlay import drawn_legend, overlay_with_legend
    from cropweed_ros.pipeline.targets import WeedTarget

    def colours(strip: np.ndarray) -> set[tuple[int, ...]]:
        return {tuple(int(v) for v in px) for px in strip.reshape(-1, 3)}
    labels = np.zeros((40, 60), np.uint8)
    labels[5:10, 5:10] = 1                                         # a crop, no weed
    only_crop = colours(drawn_legend(400, labels))
    assert tuple(CLASS_COLOURS[1]) in only_crop and tuple(CLASS_COLOURS[2]) not in only_crop
    assert (255, 255, 0) not in only_crop and (255, 0, 255) not in only_crop
    labels[20:25, 20:25] = 2
    held = WeedTarget(3, 0.0, 0.0, 1e-4, 0.9, True, 0.0, 1, 22.0, 22.0)
    both = colours(drawn_legend(400, labels, [held]))
    assert tuple(CLASS_COLOURS[2]) in both and (255, 0, 255) in both and (255, 255, 0) not in both
    picture = overlay_with_legend(np.zeros((40, 60, 4), np.uint8), labels, [held])
    assert picture.shape[1] == 60 and picture.shape[0] > 40      # the legend fits the picture's width
