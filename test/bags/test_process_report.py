"""``cropweed process --report DIR``: one HTML page of the bags, their metric and their targets."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from cropweed_ros.bags.report import written_targets
from cropweed_ros.bags.rosbag_io import write_bag
from cropweed_ros.cli import main
from cropweed_ros.errors import BagError


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Eight simulated frames (160x120) with ground truth and odometry."""
    from cropweed_ros.sim.config import preset
    from cropweed_ros.sim.simulator import Simulator
    cfg = preset("bonn2016", "realistic").with_overrides(**{"camera.width": 160, "camera.height": 120})
    sim = Simulator(cfg, seed=5)
    path = tmp_path_factory.mktemp("bags") / "drive"
    write_bag(path, list(sim.frames(8)), sim.odometry(sim.stamp(7) + 0.5))
    return path


def test_process_report_page(bag: Path, model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, rep = tmp_path / "out", tmp_path / "rep"
    assert main(["process", str(bag), "--out", str(out), "--model", str(model), "--report", str(rep),
                 "--json", str(tmp_path / "p.json"), "--no-progress"]) == 0
    assert f"report: {rep / 'report.html'}" in capsys.readouterr().out
    doc = json.loads((tmp_path / "p.json").read_text())["reports"][0]
    targets = written_targets(out)
    assert len(targets) == doc["weeds_tracked"]
    assert sum(t.withheld for t in targets) <= doc["withheld"]
    page = (rep / "report.html").read_text()
    assert "Object-wise metric (ground truth in the bag)" in page and "drive: weed targets on the map" in page
    assert page.count("data:image/png;base64,") == 1


def test_written_targets_of_a_missing_bag(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="nothing: cannot read the targets on /segmenter/targets"):
        written_targets(tmp_path / "nothing")
