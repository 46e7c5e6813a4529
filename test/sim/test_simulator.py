"""Simulator frames: determinism, ground truth consistency, odometry agreement, sequences."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cropweed_ros.errors import InputError
from cropweed_ros.sim.simulator import SIM_EXTRAS_KEY, SimFrameInfo, Simulator, footprints_overlap
from cropweed_ros.types import ClassId, Frame


def _info(frame: Frame) -> SimFrameInfo:
    info = frame.extras[SIM_EXTRAS_KEY]
    assert isinstance(info, SimFrameInfo)
    return info


@pytest.mark.parametrize("mode", ["realistic", "arrangement"])
def test_deterministic_by_seed(mode: str, tiny_cfg) -> None:
    a = list(Simulator(tiny_cfg(mode), seed=3).frames(2, start=1))
    b = list(Simulator(tiny_cfg(mode), seed=3).frames(2, start=1))
    c = next(Simulator(tiny_cfg(mode), seed=4).frames(1, start=1))
    for fa, fb in zip(a, b, strict=True):
        np.testing.assert_array_equal(fa.image, fb.image)
        np.testing.assert_array_equal(fa.labels, fb.labels)
        assert fa.stamp == fb.stamp and fa.pose == fb.pose
    assert not np.array_equal(a[0].image, c.image)


@pytest.mark.parametrize("mode", ["realistic", "arrangement"])
def test_ground_truth_is_consistent(mode: str, tiny_cfg) -> None:
    sim = Simulator(tiny_cfg(mode, **{"field.weed_pressure": 2.0}), seed=1)
    f = sim.frame(2)
    info = _info(f)
    assert f.image.shape == (96, 128, 4) and f.image.dtype == np.uint8
    assert f.camera == sim.camera and f.labels is not None
    assert set(np.unique(f.labels)) <= {0, 1, 2}
    np.testing.assert_array_equal(f.labels > 0, info.instances > 0)
    for p in info.plants:
        assert np.all(f.labels[info.instances == p.id] == int(p.cls))
    assert info.intra_row_ids == {p.id for p in info.plants if p.intra_row}
    assert np.all(f.labels[info.intra_row_mask] == ClassId.WEED)
    if mode == "arrangement":
        for c in range(1, 4):
            np.testing.assert_array_equal(f.image[..., c], f.image[..., 0])
        assert set(np.unique(f.image)) <= {0, 255}
        np.testing.assert_array_equal(f.image[..., 0] > 0, f.labels > 0)


def test_realistic_vegetation_bright_in_nir_and_green(tiny_cfg) -> None:
    f = Simulator(tiny_cfg("realistic", **{"render.sensor_noise": 0.0}), seed=2).frame(0)
    img = f.image.astype(float)
    veg, soil = f.labels > 0, f.labels == 0
    assert veg.sum() > 20
    assert img[veg, 3].mean() > 1.8 * img[soil, 3].mean()
    assert img[veg, 1].mean() > img[veg, 0].mean() and img[veg, 1].mean() > img[veg, 2].mean()


def test_plant_moves_with_odometry(tiny_cfg) -> None:
    """A plant's centroid maps to the same odom point in two overlapping frames (exact odometry)."""
    cfg = tiny_cfg("arrangement", **{"camera.fps": 10.0, "field.weed_pressure": 1.5,
                                 "robot.steering_amplitude": 0.05, "robot.steering_wavelength": 2.0})
    sim = Simulator(cfg, seed=7)
    f0, f1 = sim.frame(3), sim.frame(4)
    assert f0.pose is not None and f1.pose is not None
    moved = math.hypot(f1.pose.x - f0.pose.x, f1.pose.y - f0.pose.y)
    assert moved == pytest.approx(cfg.robot.speed / cfg.camera.fps, rel=0.1)
    res = cfg.camera.mount_height / sim.camera.fx
    checked = 0
    for f_a, f_b in ((f0, f1),):
        ia, ib = _info(f_a).instances, _info(f_b).instances
        for pid in set(np.unique(ia)) & set(np.unique(ib)) - {0}:
            pts = []
            for f, inst in ((f_a, ia), (f_b, ib)):
                v, u = np.nonzero(inst == pid)
                if u.min() == 0 or v.min() == 0 or u.max() == inst.shape[1] - 1 or v.max() == inst.shape[0] - 1:
                    break  # cut by the image border: centroids differ
                bx, by = sim.mount.pixel_to_base(f.camera, u.mean(), v.mean())
                pts.append(f.pose.base_to_odom(bx, by))
            if len(pts) == 2:
                assert np.hypot(pts[0][0] - pts[1][0], pts[0][1] - pts[1][1]) < 1.0 * res
                # in pixels: the plant moved down the image by the travelled distance
                checked += 1
    assert checked >= 1
    # the frame pose equals the true pose when odometry is exact
    assert f1.pose.x == pytest.approx(_info(f1).true_pose.x, abs=1e-5)
    assert f1.pose.yaw == pytest.approx(_info(f1).true_pose.yaw, abs=1e-3)


def test_ground_moves_down_the_image(tiny_cfg) -> None:
    sim = Simulator(tiny_cfg("arrangement", **{"camera.fps": 10.0, "robot.steering_amplitude": 0.0}), seed=7)
    f0, f1 = sim.frame(0), sim.frame(1)
    a, b = _info(f0).instances, _info(f1).instances
    common = (set(np.unique(a)) & set(np.unique(b))) - {0}
    assert common
    pid = max(common, key=lambda i: int((a == i).sum()))
    dv = np.nonzero(b == pid)[0].mean() - np.nonzero(a == pid)[0].mean()
    travelled_px = (f1.pose.x - f0.pose.x) / (sim.mount.height / sim.camera.fy)
    assert dv > 0 and dv == pytest.approx(travelled_px, abs=2.5)


def test_odometry_rate_noise_and_drift(tiny_cfg) -> None:
    cfg = tiny_cfg("arrangement", **{"robot.odom_rate": 20.0, "robot.odom_drift": 0.05, "robot.odom_noise": 0.1})
    sim = Simulator(cfg, seed=1)
    ticks = sim.odometry(cfg.robot.start_time + 10.0)
    assert len(ticks) == 201
    assert np.allclose(np.diff([t.stamp for t in ticks]), 0.05)
    true_end = sim.true_pose(ticks[-1].stamp)
    assert ticks[-1].x / true_end.x == pytest.approx(1.05, abs=0.01)
    vx = np.array([t.vx for t in ticks])
    assert np.std(vx / cfg.robot.speed) > 0.05  # noisy twist
    frame_stamps = [sim.stamp(i) for i in range(3)]
    assert all(abs((s - cfg.robot.start_time) * 20 - round((s - cfg.robot.start_time) * 20)) > 1e-3
               for s in frame_stamps)  # camera clock is not the odometry clock


def test_sequences_do_not_overlap(tiny_cfg) -> None:
    sim = Simulator(tiny_cfg("arrangement", **{"camera.fps": 5.0}), seed=2)
    seqs = list(sim.sequences(3, count=2))
    assert [len(s) for s in seqs] == [3, 3]
    frames = [f for s in seqs for f in s]
    idx = [_info(f).index for f in frames]
    assert idx == sorted(idx) and idx[0] == 0
    for a, b in zip(idx, idx[1:], strict=False):
        assert not footprints_overlap(sim.footprint(a), sim.footprint(b))
        assert footprints_overlap(sim.footprint(b - 1), sim.footprint(a)) or b - 1 == a
    with pytest.raises(InputError, match="sequence length"):
        next(sim.sequences(0))


