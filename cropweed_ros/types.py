"""Value objects shared by every layer: classes, camera model and mounting, poses, frames.

Conventions (see DESIGN.md): classes 0 soil / 1 crop / 2 weed; image channels R, G, B, NIR;
metres, seconds, radians. The camera looks straight down; its optical frame has x to the
image right, y to the image bottom and z toward the ground. The robot (``base_link``: x forward,
y left, z up) drives toward the image top when the mounting yaw is 0.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError

__all__ = [
    "ClassId",
    "CLASS_NAMES",
    "CLASS_COLOURS",
    "CHANNELS",
    "CameraModel",
    "CameraMount",
    "Pose2D",
    "Frame",
    "WeedTarget",
    "colour_mask",
]


class ClassId(enum.IntEnum):
    """Per-pixel class labels, as stored in label masks."""

    SOIL = 0
    CROP = 1
    WEED = 2


CLASS_NAMES: tuple[str, ...] = ("soil", "crop", "weed")
#: RGB colours of the public Sugar Beets 2016 annotations.
CLASS_COLOURS: tuple[tuple[int, int, int], ...] = ((0, 0, 0), (0, 255, 0), (255, 0, 0))
#: Channel order of every 4-channel image in this package.
CHANNELS: tuple[str, ...] = ("R", "G", "B", "NIR")


def colour_mask(labels: np.ndarray) -> np.ndarray:
    """Label mask (H, W) of ClassId values -> RGB colour image (H, W, 3) uint8."""
    lut = np.array(CLASS_COLOURS, dtype=np.uint8)
    return lut[np.clip(labels, 0, len(CLASS_COLOURS) - 1)]


@dataclass(frozen=True)
class CameraModel:
    """Pinhole intrinsics of an undistorted image of ``width`` x ``height`` pixels."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        vals = (self.fx, self.fy, self.cx, self.cy)
        if self.width <= 0 or self.height <= 0:
            raise InputError(f"camera size must be positive, got {self.width}x{self.height}")
        if not all(math.isfinite(v) for v in vals) or self.fx <= 0 or self.fy <= 0:
            raise InputError(f"camera intrinsics must be finite with fx, fy > 0, got {vals}")

    def scaled(self, width: int, height: int) -> CameraModel:
        """The same camera seen through an image resized to ``width`` x ``height``."""
        sx, sy = width / self.width, height / self.height
        return CameraModel(width, height, self.fx * sx, self.fy * sy,
                           (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5)

    def ground_resolution(self, height_m: float) -> float:
        """Metres per pixel on the ground plane at camera height ``height_m`` (mean of x, y)."""
        return height_m * 0.5 * (1.0 / self.fx + 1.0 / self.fy)

    def footprint(self, height_m: float) -> tuple[float, float]:
        """Ground extent (across, along) in metres of the whole image at ``height_m``."""
        return self.width * height_m / self.fx, self.height * height_m / self.fy


@dataclass(frozen=True)
class CameraMount:
    """Where the downward camera sits on the robot (``base_link``).

    ``x``/``y`` are the optical centre's offset from base_link (forward/left, metres),
    ``height`` its height above the ground, ``yaw`` the rotation (radians, counter-clockwise
    seen from above) of the image's "up" direction away from the robot's forward axis.
    """

    height: float = 0.85
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        vals = (self.height, self.x, self.y, self.yaw)
        if not all(math.isfinite(v) for v in vals) or self.height <= 0:
            raise InputError(f"camera mount must be finite with height > 0, got {vals}")

    def pixel_to_base(self, camera: CameraModel, u: np.ndarray, v: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates -> ground-plane points in base_link (x forward, y left)."""
        right = (np.asarray(u, dtype=np.float64) - camera.cx) / camera.fx * self.height
        down = (np.asarray(v, dtype=np.float64) - camera.cy) / camera.fy * self.height
        # image up (-down) is forward, image right is the robot's right (-y), then the yaw.
        fwd, left = -down, -right
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return self.x + c * fwd - s * left, self.y + s * fwd + c * left

    def base_to_pixel(self, camera: CameraModel, x: np.ndarray, y: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of :meth:`pixel_to_base`."""
        dx, dy = np.asarray(x, dtype=np.float64) - self.x, np.asarray(y, dtype=np.float64) - self.y
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        fwd, left = c * dx + s * dy, -s * dx + c * dy
        u = -left / self.height * camera.fx + camera.cx
        v = -fwd / self.height * camera.fy + camera.cy
        return u, v


@dataclass(frozen=True)
class Pose2D:
    """Planar robot pose in the odometry frame at time ``stamp`` (seconds)."""

    stamp: float
    x: float
    y: float
    yaw: float
    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0

    def __post_init__(self) -> None:
        vals = (self.stamp, self.x, self.y, self.yaw, self.vx, self.vy, self.wz)
        if not all(math.isfinite(v) for v in vals):
            raise InputError(f"pose has a non-finite value: {vals}")

    def base_to_odom(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points in base_link at this pose -> odometry frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        return self.x + c * x - s * y, self.y + s * x + c * y

    def odom_to_base(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points in the odometry frame -> base_link at this pose."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = np.asarray(x, dtype=np.float64) - self.x, np.asarray(y, dtype=np.float64) - self.y
        return c * dx + s * dy, -s * dx + c * dy

    @staticmethod
    def interpolate(a: Pose2D, b: Pose2D, stamp: float) -> Pose2D:
        """Linear interpolation (shortest-angle for yaw) between two poses at ``stamp``."""
        span = b.stamp - a.stamp
        t = 0.0 if span <= 0 else (stamp - a.stamp) / span
        dyaw = math.atan2(math.sin(b.yaw - a.yaw), math.cos(b.yaw - a.yaw))

        def lerp(p: float, q: float) -> float:
            return p + t * (q - p)

        return Pose2D(stamp, lerp(a.x, b.x), lerp(a.y, b.y), a.yaw + t * dyaw,
                      lerp(a.vx, b.vx), lerp(a.vy, b.vy), lerp(a.wz, b.wz))


@dataclass(frozen=True)
class Frame:
    """One camera image (H, W, 4) uint8 in R, G, B, NIR order, with its time and calibration.

    ``pose`` is the robot's odometry pose at ``stamp`` when known. ``labels`` (H, W) uint8 is the
    ground truth where a simulator or dataset provides it.
    """

    image: np.ndarray
    stamp: float
    camera: CameraModel
    pose: Pose2D | None = None
    labels: np.ndarray | None = None
    frame_id: str = "camera_optical_frame"
    extras: dict[str, object] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        img = self.image
        if not isinstance(img, np.ndarray) or img.ndim != 3 or img.shape[2] not in (3, 4):
            shape = getattr(img, "shape", None)
            raise InputError(f"frame image must be (H, W, 3|4), got shape {shape}")
        if img.dtype != np.uint8:
            raise InputError(f"frame image must be uint8, got {img.dtype}")
        if img.shape[:2] != (self.camera.height, self.camera.width):
            raise InputError(
                f"image is {img.shape[1]}x{img.shape[0]} but the camera model is "
                f"{self.camera.width}x{self.camera.height}")
        if self.labels is not None and self.labels.shape != img.shape[:2]:
            raise InputError(f"labels shape {self.labels.shape} != image {img.shape[:2]}")
        if not math.isfinite(self.stamp):
            raise InputError(f"frame stamp is not finite: {self.stamp}")


@dataclass(frozen=True)
class WeedTarget:
    """A tracked weed, from the tracker to ``~/targets`` and back (the one target type).

    ``id`` is stable across frames, ``x``/``y`` its averaged position in the odometry frame (m),
    ``hits`` the frames it was seen in, ``stamp`` the image's (s). ``near_crop`` is sticky (once
    near a crop, always) because a treatment must never hit the crop; ``withheld`` marks a target
    reported but not to be treated (near a crop, with ``withhold_near_crop``). ``u``/``v`` are its
    centroid in the current image, for drawing only: ``~/targets`` does not carry them (NaN when
    parsed) and equality ignores them.
    """

    id: int
    x: float
    y: float
    area_m2: float
    confidence: float
    near_crop: bool
    stamp: float
    hits: int
    u: float = field(default=math.nan, compare=False)
    v: float = field(default=math.nan, compare=False)
    withheld: bool = False
