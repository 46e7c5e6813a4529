"""`cropweed demo --offline` and `cropweed process` count the targets of a drive the same way:
distinct target ids published to stamp, and separately the distinct ids withheld near a crop."""
from __future__ import annotations

import argparse
from pathlib import Path

from cropweed_ros.bags.process import ProcessOptions, TargetTally, count_line, process_bag
from cropweed_ros.commands.demo import _simulate, _via_offline
from cropweed_ros.model import default_model_path


def test_demo_offline_and_process_agree_on_a_drive(tmp_path: Path) -> None:
    bag = tmp_path / "drive"
    args = argparse.Namespace(preset="bonn2016", seed=2024, frames=12)
    _simulate(args, bag)
    model = default_model_path()
    demo = _via_offline(bag, model, tmp_path)
    report = process_bag(bag, tmp_path / "out", ProcessOptions(model=model, progress=False))
    assert demo.tally.published, "the shipped model found no weed on the demo drive"
    assert (len(demo.tally.published), len(demo.tally.withheld)) == (report.targets_published, report.withheld)
    assert set(demo.targets) == demo.tally.published
    assert demo.tally.line() in report.summary()
    assert "ms/frame" in report.summary() and "frames/s" in report.summary()


def test_tally_counts_ids_once_and_withheld_apart() -> None:
    class T:
        def __init__(self, i: int, held: bool) -> None:
            self.id, self.withheld = i, held
    tally = TargetTally()
    tally.add([T(1, False), T(2, True)])
    tally.add([T(1, False), T(2, True), T(3, False)])  # the same weeds in the next frame
    assert (tally.published, tally.withheld) == ({1, 3}, {2})
    assert tally.line() == count_line(2, 1) == ("2 weed targets (distinct ids) published to stamp, "
                                                "1 withheld near a crop (distinct ids)")
