"""Training data pipeline: shapes, determinism per (seed, rank, epoch), row-preserving augmentation."""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator

import numpy as np
import pytest
import torch

from cropweed_ros.errors import ConfigError
from cropweed_ros.train.config import AugmentConfig, TrainConfig
from cropweed_ros.train.data import SeqSample, TrainStream, augment, prefetch, sim_config_for


def test_batches_have_the_training_shapes(tiny_config: Callable[..., TrainConfig]) -> None:
    cfg = tiny_config(batch_size=2)
    stream = TrainStream(cfg)
    batches = list(stream.epoch(0))
    assert len(batches) == 2
    x, y = batches[0]
    assert x.shape == (2, 5, 4, 48, 64) and x.dtype == torch.float32
    assert y.shape == (2, 48, 64) and y.dtype == torch.int64
    assert 0 <= float(x.min()) and float(x.max()) <= 255 and set(y.unique().tolist()) <= {0, 1, 2}
    assert stream.m_per_px == pytest.approx(0.008, rel=0.01)  # 64x48 -> 8 mm/px


def test_data_is_deterministic_per_rank_and_epoch(tiny_config: Callable[..., TrainConfig]) -> None:
    cfg = tiny_config(steps_per_epoch=1)
    a = next(iter(TrainStream(cfg).epoch(1)))[0]
    b = next(iter(TrainStream(cfg).epoch(1)))[0]
    c = next(iter(TrainStream(cfg, rank=1, world=2).epoch(1)))[0]
    d = next(iter(TrainStream(cfg).epoch(2)))[0]
    torch.testing.assert_close(a, b)
    assert not torch.equal(a, c) and not torch.equal(a, d)


def test_validation_differs_from_training_and_is_fixed(tiny_config: Callable[..., TrainConfig]) -> None:
    cfg = tiny_config()
    v1, v2 = TrainStream(cfg).validation(), TrainStream(cfg, rank=1, world=2).validation()
    assert len(v1) == 2 and np.array_equal(v1[0].images, v2[0].images)
    train_first = next(iter(TrainStream(cfg).epoch(0)))[0][0].permute(0, 2, 3, 1).numpy()
    assert not np.array_equal(v1[0].images.astype(np.float32), train_first)


def test_fixed_pool_is_reused_every_epoch(tiny_config: Callable[..., TrainConfig]) -> None:
    cfg = tiny_config(data=dataclasses.replace(tiny_config().data, train_sequences=2), batch_size=2,
                      augment=AugmentConfig(False, False, 0.0, 0.0), steps_per_epoch=1)
    s = TrainStream(cfg)
    a = next(iter(s.epoch(0)))[0].sum(dim=(1, 2, 3, 4)).sort().values
    b = next(iter(s.epoch(5)))[0].sum(dim=(1, 2, 3, 4)).sort().values
    torch.testing.assert_close(a, b)


def test_flips_act_identically_on_every_frame_and_the_labels() -> None:
    rng = np.random.default_rng(0)
    images = rng.integers(0, 255, (3, 6, 8, 4), dtype=np.uint8)
    labels = rng.integers(0, 3, (6, 8), dtype=np.uint8)
    sample = SeqSample(images, labels, labels == 2)
    cfg = AugmentConfig(hflip=True, vflip=True, brightness=0.0, contrast=0.0)
    seen = set()
    for seed in range(16):
        out = augment(sample, cfg, np.random.default_rng(seed))
        for flip in ((), (1,), (0,), (0, 1)):
            lab = np.flip(labels, flip) if flip else labels
            if np.array_equal(out.labels, lab):
                imgs = np.flip(images, tuple(a + 1 for a in flip)) if flip else images
                assert np.array_equal(out.images, imgs)
                assert out.intra_row is not None and np.array_equal(out.intra_row, lab == 2)
                seen.add(flip)
                break
        else:
            pytest.fail("augmented labels are not a flip of the input")
    assert len(seen) == 4


def test_crop_cuts_the_same_window_from_every_frame_and_the_labels() -> None:
    h, w = 12, 16
    yy, xx = np.mgrid[0:h, 0:w]
    images = np.stack([np.dstack([yy, xx, yy * 0 + t, xx * 0]) for t in range(3)]).astype(np.uint8)
    labels = ((yy * w + xx) % 3).astype(np.uint8)
    cfg = AugmentConfig(hflip=False, vflip=False, brightness=0.0, contrast=0.0, crop=(8, 4))
    corners = set()
    for seed in range(12):
        out = augment(SeqSample(images, labels, labels == 2), cfg, np.random.default_rng(seed))
        assert out.images.shape == (3, 4, 8, 4) and out.labels.shape == (4, 8)
        y0, x0 = int(out.images[0, 0, 0, 0]), int(out.images[0, 0, 0, 1])
        assert np.array_equal(out.images[:, :, :, :2], images[:, y0:y0 + 4, x0:x0 + 8, :2])
        assert np.array_equal(out.labels, labels[y0:y0 + 4, x0:x0 + 8])
        assert out.intra_row is not None and np.array_equal(out.intra_row, out.labels == 2)
        corners.add((y0, x0))
    assert len(corners) > 3
    with pytest.raises(Exception, match="larger than the training images"):
        augment(SeqSample(images, labels), dataclasses.replace(cfg, crop=(32, 4)), np.random.default_rng(0))


def test_crop_config_trains_on_windows_and_is_checked(tiny_config: Callable[..., TrainConfig]) -> None:
    cfg = tiny_config(steps_per_epoch=2, augment=AugmentConfig(crop=(32, 16), crops_per_sequence=2))
    x, y = next(iter(TrainStream(cfg).epoch(0)))
    assert x.shape == (2, 5, 4, 16, 32) and y.shape == (2, 16, 32)
    with pytest.raises(ConfigError, match="multiple of the network stride"):
        tiny_config(augment=AugmentConfig(crop=(30, 16)))
    with pytest.raises(ConfigError, match="fit in the input"):
        tiny_config(augment=AugmentConfig(crop=(128, 16)))
    with pytest.raises(ConfigError, match="crops_per_sequence"):
        AugmentConfig(crops_per_sequence=0)


def test_colour_jitter_keeps_uint8_and_labels() -> None:
    sample = SeqSample(np.full((2, 4, 4, 4), 100, np.uint8), np.zeros((4, 4), np.uint8))
    out = augment(sample, AugmentConfig(False, False, 20.0, 0.2), np.random.default_rng(1))
    assert out.images.dtype == np.uint8 and not np.array_equal(out.images, sample.images)
    assert np.all(out.images == out.images[0, 0, 0, 0])  # one jitter for the whole sequence


def test_arrangement_layout_is_drawn_per_field() -> None:
    from cropweed_ros.train.data import ARRANGEMENT_VARIATION
    a = sim_config_for("arrangement", "bonn2016", 64, 48, ARRANGEMENT_VARIATION, 1)
    b = sim_config_for("arrangement", "bonn2016", 64, 48, ARRANGEMENT_VARIATION, 2)
    assert a.field.row_spacing != b.field.row_spacing
    assert 0.15 <= a.field.intra_row_spacing <= 0.25 and 0.3 <= a.field.row_spacing <= 0.6
    # the row's lateral position moves too: no image column means "crop"
    offsets = {sim_config_for("arrangement", "bonn2016", 64, 48, ARRANGEMENT_VARIATION, k).field.row_offset
               for k in range(20)}
    assert len(offsets) == 20 and min(offsets) < -0.1 and max(offsets) > 0.1



def test_position_noise_is_drawn_per_field_without_moving_the_other_draws() -> None:
    from cropweed_ros.commands.evaluate import parse_data_spec
    from cropweed_ros.train.data import ARRANGEMENT_TEST_SETS, ARRANGEMENT_VARIATION
    tight = ARRANGEMENT_TEST_SETS["arrangement-tight"]
    for k in range(5):
        a = sim_config_for("arrangement", "bonn2016", 64, 48, ARRANGEMENT_VARIATION, k)
        b = sim_config_for("arrangement", "bonn2016", 64, 48, tight, k)
        assert a.field.position_noise == 0.10 and 0.020 <= b.field.position_noise <= 0.026
        # same field otherwise: the noise comes from its own random stream
        assert dataclasses.replace(b.field, position_noise=0.10) == a.field
    assert parse_data_spec("sim:arrangement-tight:7:3").name == "arrangement-tight"
    with pytest.raises(ConfigError, match="data.vary.position_noise: expected min <= max"):
        dataclasses.replace(ARRANGEMENT_VARIATION, position_noise=(0.05, 0.01))


def test_same_sizes_gives_weeds_the_crops_sizes_on_some_fields_only() -> None:
    from cropweed_ros.train.data import GENERALISATION_VARIATION as mixed
    assert mixed.same_sizes == 0.5
    V = dataclasses.replace(mixed, same_sizes=0.0)
    same = 0
    for k in range(20):
        a = sim_config_for("realistic", "bonn2016", 64, 48, V, k)
        b = sim_config_for("realistic", "bonn2016", 64, 48, mixed, k)
        if b.field.weed_area_cm2 == b.field.crop_area_cm2 != a.field.weed_area_cm2:
            same += 1
        # everything else is the same field: the draw comes from its own random stream
        assert dataclasses.replace(b.field, weed_area_cm2=a.field.weed_area_cm2) == a.field
        assert b.render == a.render
    assert 4 <= same <= 16
    from cropweed_ros.train.config import FieldVariation
    assert FieldVariation().empty and not FieldVariation(same_sizes=0.5).empty
    with pytest.raises(ConfigError, match="data.vary.same_sizes"):
        dataclasses.replace(V, same_sizes=1.5)

def test_generalisation_draws_sizes_and_look_per_field() -> None:
    from cropweed_ros.train.config import FieldVariation
    from cropweed_ros.train.data import GENERALISATION_VARIATION as V
    base = sim_config_for("realistic", "bonn2016", 64, 48, None, 3)
    a = sim_config_for("realistic", "bonn2016", 64, 48, V, 3)
    assert a == sim_config_for("realistic", "bonn2016", 64, 48, V, 3)  # deterministic in the seed
    b = sim_config_for("realistic", "bonn2016", 64, 48, V, 4)
    assert a.render.soil_rgb != b.render.soil_rgb and a.render != base.render
    k = a.field.crop_area_cm2[1] / base.field.crop_area_cm2[1]
    assert 0.1 <= k <= 1.5 and a.field.crop_area_cm2[0] == pytest.approx(base.field.crop_area_cm2[0] * k)
    for c in (a, b):  # plants stay brighter than soil in NIR, light gains stay near 1
        assert c.render.plant_nir >= c.render.soil_nir + 40 - 1e-9
        assert all(0.9 < g < 1.1 for g in c.render.light_rgb)
    with pytest.raises(ConfigError, match="data.vary.crop_size_scale: expected min <= max"):
        FieldVariation(crop_size_scale=(0.0, 1.0))
    with pytest.raises(ConfigError, match="data.vary.appearance"):
        FieldVariation(appearance=3.0)
    assert FieldVariation().empty and not FieldVariation(appearance=0.5).empty


def test_prefetch_passes_items_and_errors() -> None:
    def gen() -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        yield torch.zeros(1), torch.ones(1)
        raise ValueError("broken source")
    it = prefetch(gen(), 2)
    assert float(next(it)[1]) == 1.0
    with pytest.raises(ValueError, match="broken source"):
        next(it)


