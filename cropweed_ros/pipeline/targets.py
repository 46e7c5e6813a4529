"""Weed targets from a label mask: connected components -> ground plane -> odometry frame.

Each 8-connected weed component larger than ``min_area_m2`` becomes a :class:`WeedDetection`
at its pixel centroid, projected onto the ground plane (``CameraMount.pixel_to_base``) and into
the odometry frame with the frame's pose. Its confidence is the mean weed probability over the
component; its distance to the nearest crop pixel decides ``near_crop`` (a treatment there could
hit the crop). :class:`WeedTarget` is what the tracker makes of detections: one per weed, with a
stable id.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import InputError
from ..types import CameraMount, ClassId, Frame, Pose2D

__all__ = ["TargetConfig", "WeedDetection", "WeedTarget", "extract_targets"]


@dataclass(frozen=True)
class TargetConfig:
    """Thresholds of target extraction (metres, square metres)."""

    min_area_m2: float = 5e-5
    safety_distance_m: float = 0.02

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_area_m2) and self.min_area_m2 >= 0):
            raise InputError(f"min_area_m2 must be finite and >= 0, got {self.min_area_m2}")
        if not (math.isfinite(self.safety_distance_m) and self.safety_distance_m >= 0):
            raise InputError(f"safety_distance_m must be finite and >= 0, got {self.safety_distance_m}")


@dataclass(frozen=True)
class WeedDetection:
    """One weed component in one frame. ``x``/``y`` odometry frame, ``x_base``/``y_base`` base_link."""

    u: float
    v: float
    x: float
    y: float
    x_base: float
    y_base: float
    area_m2: float
    confidence: float
    crop_distance_m: float  # inf when the frame shows no crop
    near_crop: bool
    pixels: int
    stamp: float


@dataclass(frozen=True)
class WeedTarget:
    """A tracked weed: stable ``id``, averaged odometry position, ``hits`` = frames it was seen in.

    ``u``/``v`` are its centroid in the current image; ``near_crop`` is sticky (once near a crop,
    always withheld) because a treatment must never hit the crop.
    """

    id: int
    x: float
    y: float
    area_m2: float
    confidence: float
    near_crop: bool
    stamp: float
    hits: int
    u: float
    v: float


def extract_targets(labels: np.ndarray, probs: np.ndarray, frame: Frame, mount: CameraMount,
                    cfg: TargetConfig | None = None, *, pose: Pose2D | None = None) -> list[WeedDetection]:
    """Weed detections in ``labels`` (camera resolution) with ``probs`` (C, h, w) at any resolution.

    ``pose`` overrides ``frame.pose`` (e.g. when it was looked up in an odometry buffer).
    """
    cfg = cfg or TargetConfig()
    pose = pose or frame.pose
    cam = frame.camera
    if pose is None:
        raise InputError(f"frame at {frame.stamp:.6f} s has no pose; targets need the odometry frame")
    if labels.shape != (cam.height, cam.width):
        raise InputError(f"labels shape {labels.shape} != camera {cam.height}x{cam.width}")
    if probs.ndim != 3 or probs.shape[0] <= int(ClassId.WEED):
        raise InputError(f"probs must be (C >= 3, h, w), got {probs.shape}")
    weed = (labels == ClassId.WEED).astype(np.uint8)
    n, comp, stats, centroids = cv2.connectedComponentsWithStats(weed, connectivity=8)
    if n <= 1:
        return []
    mx, my = mount.height / cam.fx, mount.height / cam.fy  # metres per pixel along u, v
    px_area = mx * my
    keep = [i for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] * px_area >= cfg.min_area_m2]
    if not keep:
        return []
    weed_prob = probs[int(ClassId.WEED)]
    if weed_prob.shape != labels.shape:
        weed_prob = cv2.resize(weed_prob.astype(np.float32), (cam.width, cam.height),
                               interpolation=cv2.INTER_LINEAR)
    sums = np.bincount(comp.ravel(), weights=weed_prob.ravel().astype(np.float64), minlength=n)
    crop = labels == ClassId.CROP
    dist: np.ndarray | None = None
    if crop.any():
        # distance (pixels) of every pixel to the nearest crop pixel
        dist = cv2.distanceTransform((~crop).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    res = 0.5 * (mx + my)
    us = centroids[keep, 0]
    vs = centroids[keep, 1]
    bx, by = mount.pixel_to_base(cam, us, vs)
    ox, oy = pose.base_to_odom(bx, by)
    out: list[WeedDetection] = []
    for j, i in enumerate(keep):
        count = int(stats[i, cv2.CC_STAT_AREA])
        crop_dist = math.inf
        if dist is not None:
            x0, y0 = stats[i, cv2.CC_STAT_LEFT], stats[i, cv2.CC_STAT_TOP]
            w, h = stats[i, cv2.CC_STAT_WIDTH], stats[i, cv2.CC_STAT_HEIGHT]
            sub = comp[y0:y0 + h, x0:x0 + w] == i
            crop_dist = float(dist[y0:y0 + h, x0:x0 + w][sub].min()) * res
        out.append(WeedDetection(
            u=float(us[j]), v=float(vs[j]), x=float(ox[j]), y=float(oy[j]),
            x_base=float(bx[j]), y_base=float(by[j]), area_m2=count * px_area,
            confidence=float(sums[i] / count), crop_distance_m=crop_dist,
            near_crop=crop_dist < cfg.safety_distance_m, pixels=count, stamp=frame.stamp))
    return out
