"""Field score: oracle targets destroy every targeted weed and hit no crop; landing uses the true pose."""
from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from cropweed_ros.actuator.fieldscore import (
    SIZE_BINS_CM2,
    drive_for,
    format_table,
    land_stamps,
    oracle_batches,
    plot_drive,
    run_schedule,
    score_drive,
)
from cropweed_ros.actuator.scheduler import Scheduler, SchedulerConfig, Trigger
from cropweed_ros.commands import fieldtest as commands
from cropweed_ros.errors import ConfigError, ModelLoadError
from cropweed_ros.sim.config import preset
from cropweed_ros.sim.simulator import Simulator
from cropweed_ros.types import ClassId

CFG = SchedulerConfig(tool_reach=0.3)
N_FRAMES = 10


@pytest.fixture(scope="module", params=["stuttgart", "bonn2017"])
def drive(request: pytest.FixtureRequest):
    sim = Simulator(preset(request.param, "arrangement").with_overrides(
        **{"camera.width": 128, "camera.height": 96}), seed=2)
    return request.param, drive_for(sim, N_FRAMES, CFG)


def _oracle(drive, cfg: SchedulerConfig = CFG):
    batches = oracle_batches(drive, latency=0.1, tool_radius=cfg.tool_radius)
    sched = Scheduler(cfg)
    return batches, run_schedule(batches, drive.odometry, sched), sched


def test_oracle_targets_destroy_every_targeted_weed_and_no_crop(drive) -> None:
    name, d = drive
    batches, triggers, sched = _oracle(d)
    targeted = {t.id for b in batches for t in b.targets}
    score, stamps = score_drive(name, triggers, d, CFG, sched.counters.as_dict())
    assert score.weeds >= 5 and len(targeted) >= score.weeds - 3  # weeds per crop in view since the pressure fix
    destroyed = {w for s in stamps for w in s.weeds}
    assert targeted <= destroyed
    assert score.crops_hit == 0 and score.on_soil == 0 and score.stamped_twice == 0
    assert score.stamps == sched.counters.fired == len({t.id for t in triggers})
    assert score.weeds_in_reach == score.weeds  # the reach covers the image width
    assert sum(b.weeds for b in score.bins) == score.weeds
    assert len(score.bins) == len(SIZE_BINS_CM2) + 1
    assert score.destroyed == len(destroyed)
    for s in stamps:  # the stamp lands where it was aimed, within a few mm
        assert np.hypot(s.x - s.trigger.x, s.y - s.trigger.y) < 0.006


def test_a_miscalibrated_tool_misses(drive) -> None:
    """The scheduler believes the tool is 4 cm farther back than it is: the stamps land off target."""
    name, d = drive
    _, triggers, _ = _oracle(d, dataclasses.replace(CFG, tool_offset_x=CFG.tool_offset_x + 0.04))
    score, stamps = score_drive(name, triggers, d, CFG)
    assert score.stamps > 0 and score.destroyed < score.stamps / 2
    assert score.on_soil > score.stamps / 2


def test_a_stamp_on_a_crop_is_a_crop_hit(drive) -> None:
    name, d = drive
    crop = next(p for p in d.plants if p.cls == ClassId.CROP and p.x > 0.1)
    # aim at the crop: at time t the tool (0.4 m behind base_link) is over x where the true pose says
    ts = np.array([o.stamp for o in d.odometry])
    tool_x = np.array([d.true_pose(t).base_to_odom(CFG.tool_x, 0.0)[0] for t in ts])
    t = float(np.interp(crop.x, tool_x, ts))
    pose = d.true_pose(t)
    _, lateral = pose.odom_to_base(crop.x, crop.y)
    trig = Trigger(99, t - CFG.actuation_delay, t, crop.x, crop.y, float(lateral), t - 0.2)
    (stamp,) = land_stamps([trig], d, CFG)
    assert crop.id in stamp.crops and not stamp.on_soil
    score, _ = score_drive(name, [trig], d, CFG)
    assert score.crops_hit == 1


def test_table_and_picture(drive, tmp_path: Path) -> None:
    name, d = drive
    _, triggers, sched = _oracle(d)
    score, stamps = score_drive(name, triggers, d, CFG, sched.counters.as_dict())
    table = format_table([score])
    assert name in table and "crop hits" in table and ">= 15 cm2" in table
    png = plot_drive(score, stamps, d, CFG, tmp_path / "drive.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads(json.dumps(score.to_dict()))["destroyed"] == score.destroyed


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    commands.add_arguments(parser)
    return parser.parse_args(list(argv))


def test_fieldtest_cli_with_a_model(tiny_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "out"
    rc = commands.run(_args("--preset", "stuttgart", "--model", str(tiny_model), "--frames", "3", "--width",
                            "128", "--height", "96", "--out", str(out), "--no-progress"))
    assert rc == 0
    text = capsys.readouterr().out
    assert "stuttgart" in text and "destroyed" in text
    report = json.loads((out / "fieldtest.json").read_text())
    assert report["model"] == str(tiny_model) and report["scores"][0]["name"] == "stuttgart"
    assert (out / "fieldtest_stuttgart.png").is_file()


def test_fieldtest_cli_oracle(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    rc = commands.run(_args("--oracle", "--preset", "bonn2016", "--mode", "arrangement", "--frames", "6",
                            "--width", "128", "--height", "96", "--tool-reach", "0.3", "--out",
                            str(tmp_path), "--no-progress"))
    assert rc == 0
    s = json.loads((tmp_path / "fieldtest.json").read_text())["scores"][0]
    assert s["crops_hit"] == 0 and s["destroyed"] > 0 and s["on_soil"] == 0


@pytest.mark.parametrize("argv,err,match", [
    (("--oracle", "--frames", "0"), ConfigError, "--frames must be >= 1"),
    (("--oracle", "--latency", "-1"), ConfigError, "--latency must be >= 0"),
    (("--model", "nope.pt"), ModelLoadError, "nope.pt: no such model file"),
    (("--oracle", "--tool-radius", "0"), ConfigError, "tool_radius"),
])
def test_fieldtest_cli_errors(argv, err, match, tmp_path: Path) -> None:
    with pytest.raises(err, match=match):
        commands.run(_args(*argv, "--out", str(tmp_path), "--no-progress"))
