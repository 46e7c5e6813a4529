"""Real textures: soil mosaics and plant cut-outs from the shipped BoniRob frames."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cropweed_ros.errors import ConfigError
from cropweed_ros.eval.weaktruth import ndvi, vegetation_mask
from cropweed_ros.sim.config import RenderConfig, preset
from cropweed_ros.sim.realtex import real_textures
from cropweed_ros.sim.simulator import Simulator
from cropweed_ros.train.config import FieldVariation
from cropweed_ros.train.data import sim_config_for


def test_bank_holds_plant_free_soil_and_cutouts() -> None:
    bank = real_textures()
    assert len(bank.soil) == 6 and len(bank.holes) == 6
    assert all(s.shape[2] == 4 and h.shape == s.shape[:2] for s, h in zip(bank.soil, bank.holes, strict=True))
    assert len(bank.cutouts) >= 3
    for c in bank.cutouts:
        assert c.mask.any() and c.area >= 1e-4
        assert ndvi(c.image)[c.mask].mean() > 0.25       # plants, by NDVI
    # inpainted soil has no vegetation left
    assert all(not vegetation_mask(s, bank.res).any() for s in bank.soil)


def test_soil_tile_has_the_requested_mean_and_is_seeded() -> None:
    bank = real_textures()
    mean = np.array([80.0, 60.0, 40.0, 70.0], np.float32)
    a = bank.soil_tile(150, 300, 0.004, np.random.default_rng(1), mean)
    b = bank.soil_tile(150, 300, 0.004, np.random.default_rng(1), mean)
    assert a.shape == (150, 300, 4)
    np.testing.assert_array_equal(a, b)
    assert a.reshape(-1, 4).mean(0) == pytest.approx(mean, rel=0.08)


@pytest.mark.parametrize("real_plants", [0.0, 1.0])
def test_simulated_frames_with_real_textures_keep_labels_on_the_plants(real_plants: float) -> None:
    cfg = preset("bonn2016").with_overrides(**{"camera.width": 256, "camera.height": 192,
                                               "render.real_soil": 1.0, "render.real_plants": real_plants})
    f = Simulator(cfg, 5).frame(6)
    again = Simulator(cfg, 5).frame(6)
    np.testing.assert_array_equal(f.image, again.image)
    assert f.labels is not None
    plants = f.labels > 0
    veg = ndvi(f.image) > 0.25
    assert plants.any()
    # labelled plant pixels are vegetation by NDVI, and little vegetation is left unlabelled
    assert veg[plants].mean() > 0.7
    assert plants[veg].mean() > 0.7


def test_config_ranges_and_per_field_draws() -> None:
    with pytest.raises(ConfigError):
        RenderConfig(real_soil=1.5)
    with pytest.raises(ConfigError):
        FieldVariation(real_plants=-0.1)
    vary = FieldVariation(real_soil=0.5, real_plants=0.3)
    assert not vary.empty
    drawn = [sim_config_for("realistic", "bonn2016", 128, 96, vary, seed).render for seed in range(40)]
    soils = {r.real_soil for r in drawn}
    assert soils == {0.0, 1.0} and all(r.real_plants == 0.3 for r in drawn)
    assert 8 <= sum(r.real_soil for r in drawn) <= 32
    # fields without real textures are drawn exactly as before
    plain = dataclasses.replace(vary, real_soil=0.0, real_plants=0.0)
    assert plain.empty


def test_camera_effects_shadow_offset_defocus() -> None:
    from cropweed_ros.sim.render import camera_effects
    img = np.full((60, 80, 4), 100, np.uint8)
    img[20:40, 30:50] = 200
    vig = np.ones((60, 80, 1), np.float32)
    base = RenderConfig(sensor_noise=0.0, light_variation=0.0, motion_blur=0.0)
    plain = camera_effects(img, base, vig, np.random.default_rng(0))
    np.testing.assert_array_equal(plain, img)
    off = camera_effects(img, dataclasses.replace(base, channel_offset=(5.0, 0.0, 0.0, -10.0)), vig,
                         np.random.default_rng(0))
    assert off[0, 0].tolist() == [105, 100, 100, 90]
    shadow = camera_effects(img, dataclasses.replace(base, shadow_probability=1.0, shadow_strength=0.5), vig,
                            np.random.default_rng(0)).astype(float)
    assert shadow.min() <= 55 and shadow.max() >= 95   # part of the view at half the light
    blur = camera_effects(img, dataclasses.replace(base, defocus=2.0), vig, np.random.default_rng(0))
    assert 100 < int(blur[20, 30, 0]) < 200            # the edge is soft
    with pytest.raises(ConfigError):
        RenderConfig(shadow_strength=1.0)


def test_generalisation_recipe_draws_the_camera_per_field() -> None:
    from cropweed_ros.train.data import GENERALISATION_VARIATION
    renders = [sim_config_for("realistic", "bonn2016", 128, 96, GENERALISATION_VARIATION, s).render for s in range(6)]
    assert len({r.channel_offset for r in renders}) == 6 and len({r.defocus for r in renders}) == 6
    assert all(0 < r.shadow_probability <= 1 for r in renders)
