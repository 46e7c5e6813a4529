from __future__ import annotations

import math

import numpy as np
import pytest

from cropweed_ros.errors import InputError
from cropweed_ros.pipeline.targets import TargetConfig, extract_targets
from cropweed_ros.types import CameraModel, CameraMount, ClassId, Frame, Pose2D

#: 1 mm/px from 0.5 m; principal point at the image centre
CAM = CameraModel(200, 100, 500.0, 500.0, 99.5, 49.5)
#: camera 0.3 m ahead and 0.1 m left of base_link, image "up" pointing to the robot's left
MOUNT = CameraMount(height=0.5, x=0.3, y=0.1, yaw=math.pi / 2)
#: robot at (2, -1) facing +y of odom
POSE = Pose2D(5.0, 2.0, -1.0, math.pi / 2)


def _frame(labels: np.ndarray, pose: Pose2D | None = POSE) -> Frame:
    return Frame(np.zeros((CAM.height, CAM.width, 4), np.uint8), 5.0, CAM, pose, labels)


def _probs(labels: np.ndarray, weed_p: float = 0.8) -> np.ndarray:
    p = np.zeros((3,) + labels.shape, np.float32)
    p[2] = np.where(labels == ClassId.WEED, weed_p, 0.1)
    p[0] = 1.0 - p[2]
    return p


def test_centroid_lands_at_known_odom_position() -> None:
    labels = np.zeros((CAM.height, CAM.width), np.uint8)
    labels[10:30, 140:160] = ClassId.WEED  # centroid (149.5, 19.5): 50 px right, 30 px up
    (d,) = extract_targets(labels, _probs(labels), _frame(labels), MOUNT)
    assert (d.u, d.v) == pytest.approx((149.5, 19.5))
    # image right = robot forward, image up = robot left (mount yaw 90 deg)
    assert (d.x_base, d.y_base) == pytest.approx((0.3 + 0.05, 0.1 + 0.03))
    # robot yaw 90 deg: base x -> odom +y, base y -> odom -x
    assert (d.x, d.y) == pytest.approx((2.0 - 0.13, -1.0 + 0.35))
    assert d.area_m2 == pytest.approx(400e-6)
    assert d.pixels == 400 and d.stamp == 5.0
    assert d.confidence == pytest.approx(0.8)
    assert d.crop_distance_m == math.inf and not d.near_crop


def test_small_components_are_dropped_and_8_connectivity() -> None:
    labels = np.zeros((CAM.height, CAM.width), np.uint8)
    labels[0:3, 0:3] = ClassId.WEED  # 9 mm^2 < 50 mm^2
    labels[50:58, 50:58] = ClassId.WEED  # two squares touching at a corner: one component
    labels[58:66, 58:66] = ClassId.WEED
    dets = extract_targets(labels, _probs(labels), _frame(labels), MOUNT, TargetConfig(min_area_m2=5e-5))
    assert len(dets) == 1 and dets[0].pixels == 128
    assert extract_targets(labels, _probs(labels), _frame(labels), MOUNT, TargetConfig(min_area_m2=0.0))


def test_confidence_from_low_resolution_probs() -> None:
    labels = np.zeros((CAM.height, CAM.width), np.uint8)
    labels[20:40, 20:60] = ClassId.WEED
    low = _probs(labels, 0.9)[:, ::2, ::2].copy()
    (d,) = extract_targets(labels, low, _frame(labels), MOUNT)
    assert d.confidence == pytest.approx(0.9, abs=0.05)


@pytest.mark.parametrize("gap_px, near", [(10, True), (50, False)])
def test_distance_to_crop(gap_px: int, near: bool) -> None:
    labels = np.zeros((CAM.height, CAM.width), np.uint8)
    labels[40:60, 40:60] = ClassId.WEED
    labels[40:60, 60 + gap_px - 1:100 + gap_px] = ClassId.CROP
    (d,) = extract_targets(labels, _probs(labels), _frame(labels), MOUNT, TargetConfig(safety_distance_m=0.02))
    assert d.crop_distance_m == pytest.approx(gap_px * 1e-3, abs=1e-4)
    assert d.near_crop is near


def test_no_weed_no_targets() -> None:
    labels = np.full((CAM.height, CAM.width), ClassId.CROP, np.uint8)
    assert extract_targets(labels, _probs(labels), _frame(labels), MOUNT) == []


def test_pose_override_and_errors() -> None:
    labels = np.zeros((CAM.height, CAM.width), np.uint8)
    labels[10:30, 140:160] = ClassId.WEED
    frame = _frame(labels, pose=None)
    with pytest.raises(InputError, match="has no pose"):
        extract_targets(labels, _probs(labels), frame, MOUNT)
    (d,) = extract_targets(labels, _probs(labels), frame, MOUNT, pose=POSE)
    assert (d.x, d.y) == pytest.approx((1.87, -0.65))
    with pytest.raises(InputError, match="labels shape"):
        extract_targets(labels[:50], _probs(labels), _frame(labels), MOUNT)
    with pytest.raises(InputError, match="probs must be"):
        extract_targets(labels, _probs(labels)[:2], _frame(labels), MOUNT)
    with pytest.raises(InputError, match="min_area_m2"):
        TargetConfig(min_area_m2=-1.0)


def test_crop_beyond_search_radius_is_inf() -> None:
    labels = np.zeros((CAM.height, CAM.width), np.uint8)
    labels[40:60, 10:20] = ClassId.WEED
    labels[40:60, 150:160] = ClassId.CROP  # 131 mm away
    cfg = TargetConfig(crop_search_m=0.1)
    (d,) = extract_targets(labels, _probs(labels), _frame(labels), MOUNT, cfg)
    assert d.crop_distance_m == math.inf and not d.near_crop
    (d,) = extract_targets(labels, _probs(labels), _frame(labels), MOUNT, TargetConfig(crop_search_m=0.2))
    assert d.crop_distance_m == pytest.approx(0.131, abs=1e-4)
    with pytest.raises(InputError, match="crop_search_m"):
        TargetConfig(safety_distance_m=0.2, crop_search_m=0.1)


@pytest.mark.parametrize("many", [False, True])
def test_crop_distance_local_and_full_transform_agree(many: bool) -> None:
    """Few small weeds: small distance transforms around each; many: one over the image."""
    cam = CameraModel(800, 600, 500.0, 500.0, 399.5, 299.5)
    labels = np.zeros((600, 800), np.uint8)
    gaps = (10, 30, 80)
    for k, gap in enumerate(gaps):
        y = 100 + 150 * k
        labels[y:y + 10, 100:110] = ClassId.WEED
        labels[y:y + 10, 109 + gap:130 + gap] = ClassId.CROP
    if many:  # enough weeds far from everything to make per-weed transforms pointless
        for k in range(40):
            labels[20 + 14 * k:28 + 14 * k, 600:608] = ClassId.WEED
    frame = Frame(np.zeros((600, 800, 4), np.uint8), 5.0, cam, POSE, labels)
    dets = extract_targets(labels, _probs(labels), frame, MOUNT, TargetConfig(crop_search_m=0.05))
    near = sorted((d for d in dets if d.u < 200), key=lambda d: d.v)
    assert [d.crop_distance_m for d in near] == pytest.approx([0.010, 0.030, math.inf], abs=1e-4)
    assert [d.near_crop for d in near] == [True, False, False]
    assert len(dets) == (43 if many else 3)
