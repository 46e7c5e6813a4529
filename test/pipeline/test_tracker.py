from __future__ import annotations

import math

import numpy as np
import pytest

from cropweed_ros.errors import InputError
from cropweed_ros.pipeline.targets import WeedDetection, extract_targets
from cropweed_ros.pipeline.tracker import TargetTracker
from cropweed_ros.types import CameraModel, CameraMount, ClassId, Frame, Pose2D

CAM = CameraModel(200, 160, 500.0, 500.0, 99.5, 79.5)
MOUNT = CameraMount(height=0.5, x=0.4, y=-0.05, yaw=0.1)


def _det(x: float, y: float, stamp: float = 0.0, near: bool = False) -> WeedDetection:
    return WeedDetection(0.0, 0.0, x, y, 0.0, 0.0, 1e-4, 0.9, math.inf, near, 100, stamp)


def _frame_with_weeds(pose: Pose2D, weeds: list[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray, Frame]:
    """Render weeds at known odom positions into a label mask seen from ``pose``."""
    labels = np.zeros((CAM.height, CAM.width), np.uint8)
    for wx, wy in weeds:
        bx, by = pose.odom_to_base(wx, wy)
        u, v = MOUNT.base_to_pixel(CAM, bx, by)
        ui, vi = int(round(float(u))), int(round(float(v)))
        labels[max(vi - 6, 0):vi + 7, max(ui - 6, 0):ui + 7] = ClassId.WEED
    probs = np.stack([labels != ClassId.WEED, np.zeros_like(labels), labels == ClassId.WEED]).astype(np.float32)
    return labels, probs, Frame(np.zeros((CAM.height, CAM.width, 4), np.uint8), pose.stamp, CAM, pose)


def test_same_weed_in_three_overlapping_frames_is_one_target() -> None:
    weeds = [(0.96, 0.31), (0.98, 0.27)]
    tracker = TargetTracker(assoc_radius_m=0.02, max_age_s=5.0)
    seen: list[list] = []
    for i, x in enumerate((0.54, 0.56, 0.58)):  # robot drives 2 cm per frame, slightly turned
        pose = Pose2D(i * 0.1, x, 0.3, 0.05)
        labels, probs, frame = _frame_with_weeds(pose, weeds)
        dets = extract_targets(labels, probs, frame, MOUNT)
        assert len(dets) == 2
        seen.append(tracker.update(dets, frame.stamp))
    ids = {t.id for frame_targets in seen for t in frame_targets}
    assert len(ids) == 2 and tracker.total_tracks == 2
    last = sorted(seen[-1], key=lambda t: t.x)
    assert [t.hits for t in last] == [3, 3]
    for t, (wx, wy) in zip(last, weeds, strict=True):
        assert math.hypot(t.x - wx, t.y - wy) < 3e-3


def test_greedy_association_takes_the_closest() -> None:
    tracker = TargetTracker(assoc_radius_m=0.05)
    (a,) = tracker.update([_det(0.0, 0.0)], 0.0)
    far, close = tracker.update([_det(0.03, 0.0, 0.1), _det(0.01, 0.0, 0.1)], 0.1)
    assert close.id == a.id and close.hits == 2 and close.x == pytest.approx(0.005)
    assert far.id != a.id and far.hits == 1


def test_stale_tracks_are_dropped_and_ids_never_reused() -> None:
    tracker = TargetTracker(assoc_radius_m=0.05, max_age_s=1.0)
    (a,) = tracker.update([_det(0.0, 0.0, 0.0)], 0.0)
    assert tracker.update([], 2.0) == [] and len(tracker) == 0
    (b,) = tracker.update([_det(0.0, 0.0, 2.1)], 2.1)
    assert b.id != a.id and b.hits == 1
    tracker.reset()
    (c,) = tracker.update([_det(0.0, 0.0, 2.2)], 2.2)
    assert c.id not in (a.id, b.id)


def test_tracks_are_bounded() -> None:
    tracker = TargetTracker(assoc_radius_m=0.01, max_tracks=5)
    for i in range(20):
        tracker.update([_det(i * 1.0, 0.0, i * 0.01)], i * 0.01)
    assert len(tracker) == 5


def test_near_crop_is_sticky() -> None:
    tracker = TargetTracker(assoc_radius_m=0.05)
    tracker.update([_det(0.0, 0.0, 0.0, near=True)], 0.0)
    (t,) = tracker.update([_det(0.0, 0.0, 0.1, near=False)], 0.1)
    assert t.near_crop


def test_invalid_settings() -> None:
    with pytest.raises(InputError, match="assoc_radius_m"):
        TargetTracker(assoc_radius_m=-1.0)
    with pytest.raises(InputError, match="max_tracks"):
        TargetTracker(max_tracks=0)
