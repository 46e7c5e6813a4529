"""Field statistics against the configuration, determinism, and config validation."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cropweed_ros.errors import ConfigError
from cropweed_ros.sim.config import FieldConfig, SimConfig, load_sim_config, preset
from cropweed_ros.sim.field import Field
from cropweed_ros.types import ClassId


def _plants(cfg: FieldConfig, seed: int = 0, tiles: int = 30, arrangement: bool = False):
    field = Field(cfg, seed, (-0.4, 0.6), tile_length=1.0, arrangement=arrangement)
    return field, [p for t in range(-1, tiles - 1) for p in field.tile(t)]


def test_intra_row_spacing_and_noise() -> None:
    cfg = FieldConfig(intra_row_spacing=0.2, position_noise=0.1, missing_rate=0.0, row_offset=0.1)
    field, plants = _plants(cfg)
    row = sorted((p for p in plants if p.cls == ClassId.CROP and p.row == 0), key=lambda p: p.x)
    phase, d = field.row_phase[0], cfg.intra_row_spacing
    x = np.array([p.x for p in row])
    k = np.round((x - phase) / d)
    along = x - (phase + k * d)
    across = np.array([p.y for p in row]) - field.rows[0]
    assert len(row) == pytest.approx(30 / d, abs=2)
    assert np.mean(np.diff(x)) == pytest.approx(d, rel=0.02)
    assert np.std(along) == pytest.approx(0.1 * d, rel=0.2)
    assert np.std(across) == pytest.approx(0.1 * d, rel=0.2)


def test_missing_plants() -> None:
    cfg = FieldConfig(missing_rate=0.3)
    field, plants = _plants(cfg)
    crops = [p for p in plants if p.cls == ClassId.CROP and p.row == 0]
    assert len(crops) / (30 / cfg.intra_row_spacing) == pytest.approx(0.7, abs=0.08)


@pytest.mark.parametrize("pressure", [0.0, 0.5, 2.0])
def test_weed_pressure(pressure: float) -> None:
    """Pressure is weeds per crop *in the lateral range* (crops of rows outside it do not count:
    counting them put ~70 % weeds among the visible plants)."""
    field, plants = _plants(FieldConfig(weed_pressure=pressure))
    lo, hi = field.y_range
    in_range = {j for j, y in field.rows.items() if lo <= y <= hi}
    assert len(in_range) < len(field.rows)  # some generated rows lie outside the range
    crops = sum(p.cls == ClassId.CROP and p.row in in_range for p in plants)
    weeds = sum(p.cls == ClassId.WEED for p in plants)
    band = FieldConfig().intra_row_band
    assert all(lo - band <= p.y <= hi + band for p in plants if p.cls == ClassId.WEED)
    assert weeds / crops == pytest.approx(pressure, abs=0.05 * max(pressure, 0.2))


def test_sizes_within_configured_range() -> None:
    cfg = FieldConfig(crop_area_cm2=(3.0, 25.0), weed_area_cm2=(2.0, 60.0))
    _, plants = _plants(cfg)
    for cls, (lo, hi) in ((ClassId.CROP, cfg.crop_area_cm2), (ClassId.WEED, cfg.weed_area_cm2)):
        area = np.array([p.area for p in plants if p.cls == cls]) * 1e4
        assert area.min() >= lo and area.max() <= hi
        assert np.median(area) == pytest.approx(math.sqrt(lo * hi), rel=0.2)  # log-uniform


def test_arrangement_blobs_have_one_size() -> None:
    field, plants = _plants(FieldConfig(), arrangement=True, tiles=3)
    assert {p.area for p in plants} == {field.blob_area}
    assert 0.5e-4 <= field.blob_area <= 8e-4
    assert {p.kind for p in plants} == {"blob"}


def test_intra_row_weeds_flagged() -> None:
    cfg = FieldConfig(weed_pressure=2.0, intra_row_weed_fraction=0.3, intra_row_band=0.03, row_spacing=0.5)
    field, plants = _plants(cfg)
    weeds = [p for p in plants if p.cls == ClassId.WEED]
    _, dist = field.nearest_row(np.array([p.y for p in weeds]))
    flags = np.array([p.intra_row for p in weeds])
    np.testing.assert_array_equal(flags, np.abs(dist) < cfg.intra_row_band)
    expected = 0.3 + 0.7 * 2 * cfg.intra_row_band / cfg.row_spacing
    assert flags.mean() == pytest.approx(expected, abs=0.05)
    assert not any(p.intra_row for p in plants if p.cls == ClassId.CROP)


def test_deterministic_by_seed() -> None:
    _, a = _plants(FieldConfig(), seed=5, tiles=3)
    _, b = _plants(FieldConfig(), seed=5, tiles=3)
    _, c = _plants(FieldConfig(), seed=6, tiles=3)
    assert a == b
    assert a != c
    assert [p.id for p in a] == list(range(1, len(a) + 1))


def test_config_validation(tmp_path) -> None:
    with pytest.raises(ConfigError, match="row_spacing"):
        FieldConfig(row_spacing=5.0)
    with pytest.raises(ConfigError, match="crop_area_cm2"):
        FieldConfig(crop_area_cm2=(5.0, 1.0))
    with pytest.raises(ConfigError, match="unknown simulator preset 'nope'"):
        preset("nope")
    with pytest.raises(ConfigError, match="unknown override"):
        SimConfig().with_overrides(**{"robot.wheels": 3})
    bad = tmp_path / "bad.yaml"
    bad.write_text("field:\n  row_spacing: 0.4\n  rowspacing: 0.4\n")
    with pytest.raises(ConfigError, match="rowspacing"):
        load_sim_config(bad)


def test_yaml_round_trip(tmp_path) -> None:
    import yaml

    from cropweed_ros.config import to_dict
    cfg = preset("stuttgart", "arrangement")
    path = tmp_path / "sim.yaml"
    path.write_text(yaml.safe_dump(to_dict(cfg)))
    assert load_sim_config(path) == cfg
    assert dataclasses.replace(cfg, mode="realistic") == preset("stuttgart")
