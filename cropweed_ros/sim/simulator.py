"""The streaming simulator: a robot driving along a generated field, yielding ``Frame`` objects.

Each frame carries its ground truth: ``Frame.labels`` (0 soil / 1 crop / 2 weed) and, under
``Frame.extras["sim"]``, a :class:`SimFrameInfo` with the instance mask, the visible plants and
the ids of intra-row weeds. ``Frame.pose`` is the (possibly noisy) odometry interpolated at the
image stamp; the true pose used for rendering is ``SimFrameInfo.true_pose``.
"""
from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import InputError
from ..keyframes import Footprint, KeyframeSelector, keep_for
from ..types import CameraModel, CameraMount, Frame, Pose2D
from .config import SimConfig
from .field import Field, Plant
from .render import GroundRenderer, camera_effects, view_matrix, vignette_map
from .robot import Odometry, Trajectory

__all__ = ["SimFrameInfo", "Simulator", "SIM_EXTRAS_KEY", "sim_info", "footprint_polygon", "footprints_overlap"]

#: key of the SimFrameInfo in ``Frame.extras``
SIM_EXTRAS_KEY = "sim"


def sim_info(frame: Frame) -> SimFrameInfo:
    """The simulator's ground truth attached to ``frame`` (InputError when it is not simulated)."""
    info = frame.extras.get(SIM_EXTRAS_KEY)
    if not isinstance(info, SimFrameInfo):
        raise InputError("frame carries no simulator ground truth (not from cropweed_ros.sim)")
    return info


@dataclass(frozen=True)
class SimFrameInfo:
    """Simulator ground truth of one frame, beyond the label mask."""

    index: int                     # camera frame number (stamp = t0 + index / fps)
    true_pose: Pose2D
    instances: np.ndarray          # (H, W) int32 plant id per pixel, 0 = soil
    plants: tuple[Plant, ...]      # plants with at least one pixel in the image
    intra_row_ids: frozenset[int]  # ids of visible intra-row weeds

    @property
    def intra_row_mask(self) -> np.ndarray:
        """(H, W) bool, True on pixels of intra-row weeds."""
        return np.isin(self.instances, np.fromiter(self.intra_row_ids, np.int32, len(self.intra_row_ids)))


def footprint_polygon(camera: CameraModel, mount: CameraMount, pose: Pose2D) -> np.ndarray:
    """Ground footprint (4, 2) of the image in the odom frame at ``pose``."""
    u = np.array([-0.5, camera.width - 0.5, camera.width - 0.5, -0.5])
    v = np.array([-0.5, -0.5, camera.height - 0.5, camera.height - 0.5])
    bx, by = mount.pixel_to_base(camera, u, v)
    x, y = pose.base_to_odom(bx, by)
    return np.stack([x, y], 1)


def footprints_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two convex ground footprints (4, 2) overlap with a positive area."""
    scale = 1e4  # work in 0.1 mm so that the float32 geometry stays exact enough
    pa = (a * scale).astype(np.float32)
    pb = (b * scale).astype(np.float32)
    if cv2.contourArea(pa, oriented=True) < 0:
        pa = pa[::-1].copy()
    if cv2.contourArea(pb, oriented=True) < 0:
        pb = pb[::-1].copy()
    area, _ = cv2.intersectConvexConvex(pa, pb)
    return bool(area > 1.0)


class Simulator:
    """A seeded drive over one field. Iterating ``frames()`` twice gives the same frames."""

    def __init__(self, config: SimConfig, seed: int = 0) -> None:
        self.config = config
        self.seed = int(seed)
        cam = config.camera
        self.camera: CameraModel = cam.model
        self.mount = CameraMount(cam.mount_height, cam.mount_x, cam.mount_y, cam.mount_yaw)
        self.trajectory = Trajectory(config.robot, self.seed)
        self.odom = Odometry(self.trajectory, self.seed)
        corners = footprint_polygon(self.camera, self.mount, Pose2D(0.0, 0.0, 0.0, 0.0))
        along = float(np.ptp(corners[:, 0]))
        rb = config.robot
        max_yaw = math.atan(rb.steering_amplitude * 2 * math.pi / rb.steering_wavelength * 1.5)
        spread = rb.steering_amplitude + 0.6 * along * math.sin(max_yaw) + 0.02
        y_range = (float(corners[:, 1].min()) - spread, float(corners[:, 1].max()) + spread)
        tile_length = max(1.0, 1.2 * (along + 0.6 * float(np.ptp(corners[:, 1])) * math.sin(max_yaw)))
        self.realistic = config.mode == "realistic"
        self.field = Field(config.field, self.seed, y_range, tile_length, arrangement=not self.realistic)
        res = min(self.camera.ground_resolution(self.mount.height),
                  self.mount.height / max(self.camera.fx, self.camera.fy))
        self.ground = GroundRenderer(self.field, res, self.realistic, config.render, self.seed)
        self._vignette = vignette_map(self.camera, config.render.vignetting)

    # ----------------------------------------------------------------- time and poses
    def stamp(self, index: int) -> float:
        """UNIX time of camera frame ``index``."""
        c = self.config
        return c.robot.start_time + c.camera.time_offset + index / c.camera.fps

    def true_pose(self, stamp: float) -> Pose2D:
        return self.trajectory.pose(stamp)

    def odometry(self, until: float) -> list[Pose2D]:
        """Odometry samples (at ``robot.odom_rate``) with stamps up to ``until``."""
        return self.odom.until(until)

    def footprint(self, index: int) -> np.ndarray:
        """True ground footprint (4, 2) of camera frame ``index`` in the odom frame."""
        return footprint_polygon(self.camera, self.mount, self.true_pose(self.stamp(index)))

    # ------------------------------------------------------------------------ frames
    def frame(self, index: int) -> Frame:
        """Render camera frame ``index`` (>= 0)."""
        stamp = self.stamp(index)
        pose = self.true_pose(stamp)
        cam = self.camera
        fp = footprint_polygon(cam, self.mount, pose)
        strip = self.ground.strip(float(fp[:, 0].min()) - 2 * self.ground.res)
        m = view_matrix(cam, self.mount, pose, strip)
        size = (cam.width, cam.height)
        near = cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP
        labels = cv2.warpAffine(strip.labels, m, size, flags=near)
        instances = cv2.warpAffine(strip.instances, m, size, flags=near)
        if strip.image is None:
            image = np.repeat(np.where(labels > 0, np.uint8(255), np.uint8(0))[..., None], 4, axis=2)
        else:
            view = cv2.warpAffine(strip.image, m, size, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
            rng = np.random.default_rng([self.seed, 41, index])
            image = camera_effects(view, self.config.render, self._vignette, rng)
        counts = np.bincount(instances.ravel())
        present = np.flatnonzero(counts)
        plants = tuple(self.field.plant(int(i)) for i in present if i > 0)
        info = SimFrameInfo(index, pose, instances, plants,
                            frozenset(p.id for p in plants if p.intra_row))
        return Frame(image=image, stamp=stamp, camera=cam, pose=self.odom.at(stamp), labels=labels,
                     extras={SIM_EXTRAS_KEY: info})

    def frames(self, count: int | None = None, start: int = 0) -> Iterator[Frame]:
        """Consecutive camera frames from ``start`` (endless when ``count`` is None)."""
        i = start
        while count is None or i < start + count:
            yield self.frame(i)
            i += 1

    def keyframe_indices(self, start: int = 0, seq_len: int = 2) -> Iterator[int]:
        """Frame indices from ``start`` that the node would take as keyframes (the package's one
        rule, :mod:`cropweed_ros.keyframes`, on the odometry poses a model of S = ``seq_len`` sees)."""
        selector = KeyframeSelector(keep_for(seq_len))
        i = start
        while True:
            if selector.offer(Footprint.of(self.odom.at(self.stamp(i)), self.camera, self.mount)):
                yield i
            i += 1

    def sequences(self, length: int, count: int | None = None, start: int = 0
                  ) -> Iterator[tuple[Frame, ...]]:
        """Sequences of ``length`` consecutive keyframes (as the node keeps them), oldest first.

        Only the selected frames are rendered. Consecutive sequences follow each other along
        the drive (and do not overlap either).
        """
        if length < 1:
            raise InputError(f"sequence length must be >= 1, got {length}")
        indices = self.keyframe_indices(start, length)
        n = 0
        while count is None or n < count:
            yield tuple(self.frame(next(indices)) for _ in range(length))
            n += 1

    def plants_until(self, x: float) -> list[Plant]:
        """Every plant of the field from the start up to tile(x) inclusive, in id order."""
        return self.field.plants_between(-self.field.tile_length, x)
