"""Weed targets from a label mask: connected components -> ground plane -> odometry frame.

Each 8-connected weed component larger than ``min_area_m2`` becomes a :class:`WeedDetection`
at its pixel centroid, projected onto the ground plane (``CameraMount.pixel_to_base``) and into
the odometry frame with the frame's pose. Its confidence is the mean weed probability over the
component; its distance to the nearest crop pixel decides ``near_crop`` (a treatment there could
hit the crop). :class:`~cropweed_ros.types.WeedTarget` is what the tracker makes of detections:
one per weed, with a stable id.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import InputError
from ..types import CameraModel, CameraMount, ClassId, Frame, Pose2D, WeedTarget

__all__ = ["TargetConfig", "WeedDetection", "WeedTarget", "extract_targets"]


@dataclass(frozen=True)
class TargetConfig:
    """Thresholds of target extraction (metres, square metres)."""

    min_area_m2: float = 5e-5
    safety_distance_m: float = 0.02
    #: how far around a weed crops are searched; a crop farther away is reported at distance inf
    crop_search_m: float = 0.05

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_area_m2) and self.min_area_m2 >= 0):
            raise InputError(f"min_area_m2 must be finite and >= 0, got {self.min_area_m2}")
        if not (math.isfinite(self.safety_distance_m) and self.safety_distance_m >= 0):
            raise InputError(f"safety_distance_m must be finite and >= 0, got {self.safety_distance_m}")
        if not (math.isfinite(self.crop_search_m) and self.crop_search_m >= self.safety_distance_m):
            raise InputError(f"crop_search_m must be finite and >= safety_distance_m, got {self.crop_search_m}")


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
    crop_distance_m: float  # inf when no crop lies within TargetConfig.crop_search_m
    near_crop: bool
    pixels: int
    stamp: float


def extract_targets(labels: np.ndarray, probs: np.ndarray, frame: Frame, mount: CameraMount,
                    cfg: TargetConfig | None = None, *, pose: Pose2D | None = None,
                    camera: CameraModel | None = None) -> list[WeedDetection]:
    """Weed detections in ``labels`` (camera resolution) with ``probs`` (C, h, w) at any resolution.

    ``pose`` overrides ``frame.pose`` (e.g. when it was looked up in an odometry buffer);
    ``camera`` the frame's camera (``frame.camera.scaled(w, h)`` for a mask at the model's size:
    centroids are then in that image's pixels).
    """
    cfg = cfg or TargetConfig()
    pose = pose or frame.pose
    cam = camera or frame.camera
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
    crop = labels == ClassId.CROP
    res = 0.5 * (mx + my)
    pad = int(math.ceil(cfg.crop_search_m / res)) + 1
    us = centroids[keep, 0]
    vs = centroids[keep, 1]
    bx, by = mount.pixel_to_base(cam, us, vs)
    ox, oy = pose.base_to_odom(bx, by)
    # one distance transform of the whole image, or small ones around few, small weeds
    boxes = stats[keep][:, [cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT]] + 2 * pad
    full: np.ndarray | None = None
    if not crop.any():
        pad = -1  # no crop anywhere: every distance is inf
    elif int(np.prod(boxes, axis=1).sum()) > crop.size // 4:
        full = cv2.distanceTransform((~crop).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    out: list[WeedDetection] = []
    for j, i in enumerate(keep):
        x0, y0 = int(stats[i, cv2.CC_STAT_LEFT]), int(stats[i, cv2.CC_STAT_TOP])
        x1, y1 = x0 + int(stats[i, cv2.CC_STAT_WIDTH]), y0 + int(stats[i, cv2.CC_STAT_HEIGHT])
        sub = comp[y0:y1, x0:x1] == i
        count = int(stats[i, cv2.CC_STAT_AREA])
        conf = float(weed_prob[y0:y1, x0:x1][sub].mean())
        out.append(WeedDetection(
            u=float(us[j]), v=float(vs[j]), x=float(ox[j]), y=float(oy[j]),
            x_base=float(bx[j]), y_base=float(by[j]), area_m2=count * px_area, confidence=conf,
            crop_distance_m=_crop_distance(crop, full, sub, x0, y0, pad) * res,
            near_crop=False, pixels=count, stamp=frame.stamp))
    return [dataclasses.replace(d, near_crop=d.crop_distance_m < cfg.safety_distance_m) for d in out]


def _crop_distance(crop: np.ndarray, full: np.ndarray | None, sub: np.ndarray, x0: int, y0: int,
                   pad: int) -> float:
    """Pixel distance from the component ``sub`` (its bbox at x0, y0) to the nearest crop pixel,
    searched within ``pad`` pixels around the bbox (inf beyond), from the image's distance
    transform ``full`` or a small one around the bbox."""
    if pad < 0:
        return math.inf
    if full is not None:
        d = float(full[y0:y0 + sub.shape[0], x0:x0 + sub.shape[1]][sub].min())
        return d if d <= pad else math.inf
    h, w = crop.shape
    ax, ay = max(x0 - pad, 0), max(y0 - pad, 0)
    bx, by = min(x0 + sub.shape[1] + pad, w), min(y0 + sub.shape[0] + pad, h)
    roi = crop[ay:by, ax:bx]
    if not roi.any():
        return math.inf
    dist = cv2.distanceTransform((~roi).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    d = float(dist[y0 - ay:y0 - ay + sub.shape[0], x0 - ax:x0 - ax + sub.shape[1]][sub].min())
    return d if d <= pad else math.inf
