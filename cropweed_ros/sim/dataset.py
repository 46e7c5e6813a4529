"""Write frames to disk in the public Sugar Beets 2016 raw-chunk layout, plus ground truth.

    camera/jai/rgb/rgb_%05d.png            RGB (8-bit, 3 channels)
    camera/jai/nir/nir_%05d.png            NIR (8-bit, 1 channel)
    camera/jai/annotations/ann_%05d.png    colour labels: black soil, (0,255,0) crop, (255,0,0) weed
    camera/jai/instances/inst_%05d.png     16-bit plant ids (0 = soil), as in plants.yaml
    camera/jai/timestamp/timestamps.txt    one UNIX time per frame
    odometry/odom.txt                      '#' header, then t vx vy wz x y heading
    calibration/jai/jai_camera_{rgb,nir}.yaml   ROS camera_info YAML
    plants.yaml                            every plant: id, class, kind, x, y (odom m), area (m^2), intra_row
"""
from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from ..errors import DatasetError
from ..types import CLASS_NAMES, CameraModel, Frame, Pose2D, colour_mask
from .field import Plant
from .simulator import SIM_EXTRAS_KEY, SimFrameInfo

__all__ = ["DatasetSummary", "write_dataset", "camera_info_yaml", "ODOM_HEADER", "LAYOUT"]

ODOM_HEADER = ("# Time Stamp || Linear Velocity x [m/s] || Linear Velocity y [m/s] || Angular Velocity z "
               "[rad/s] || Position x [m] || Position y [m] || Heading [rad]")
#: relative paths (printf patterns) of the layout
LAYOUT = {
    "rgb": "camera/jai/rgb/rgb_%05d.png",
    "nir": "camera/jai/nir/nir_%05d.png",
    "annotations": "camera/jai/annotations/ann_%05d.png",
    "instances": "camera/jai/instances/inst_%05d.png",
    "timestamps": "camera/jai/timestamp/timestamps.txt",
    "odometry": "odometry/odom.txt",
    "calibration_rgb": "calibration/jai/jai_camera_rgb.yaml",
    "calibration_nir": "calibration/jai/jai_camera_nir.yaml",
    "plants": "plants.yaml",
}
_PNG = [cv2.IMWRITE_PNG_COMPRESSION, 1]


@dataclass(frozen=True)
class DatasetSummary:
    root: Path
    frames: int
    odometry: int
    plants: int


def _fmt(values: Iterable[float]) -> str:
    return ", ".join(f"{v:.6f}" for v in values)


def camera_info_yaml(camera: CameraModel, name: str) -> str:
    """ROS camera_info YAML text in the format of the dataset's calibration files."""
    k = (camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1)
    p = (camera.fx, 0, camera.cx, 0, 0, camera.fy, camera.cy, 0, 0, 0, 1, 0)
    return (f"image_width: {camera.width}\nimage_height: {camera.height}\ncamera_name: {name}\n"
            f"camera_matrix:\n  rows: 3\n  cols: 3\n  data: [{_fmt(k)}]\n"
            f"distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n"
            f"  data: [{_fmt((0, 0, 0, 0, 0))}]\n"
            f"rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [{_fmt((1, 0, 0, 0, 1, 0, 0, 0, 1))}]\n"
            f"projection_matrix:\n  rows: 3\n  cols: 4\n  data: [{_fmt(p)}]\n")


def _write_png(path: Path, img: np.ndarray) -> None:
    if not cv2.imwrite(str(path), img, _PNG):
        raise DatasetError(f"{path}: cannot write image")


def write_dataset(root: str | Path, frames: Iterable[Frame], odometry: Iterable[Pose2D], *,
                  plants: Iterable[Plant] = (), metadata: dict[str, Any] | None = None,
                  progress: Callable[[], None] | None = None) -> DatasetSummary:
    """Write ``frames`` (with labels and SimFrameInfo where present) and ``odometry`` under ``root``.

    ``metadata`` (e.g. the simulator config) goes into ``sim.yaml``; ``progress`` is called per frame.
    """
    root = Path(root)
    for key in ("rgb", "nir", "annotations", "instances", "timestamps", "odometry", "calibration_rgb"):
        (root / LAYOUT[key]).parent.mkdir(parents=True, exist_ok=True)
    stamps: list[float] = []
    camera: CameraModel | None = None
    for i, frame in enumerate(frames):
        img = frame.image
        if camera is None:
            camera = frame.camera
        _write_png(root / (LAYOUT["rgb"] % i), np.ascontiguousarray(img[..., 2::-1]))
        if img.shape[2] == 4:
            _write_png(root / (LAYOUT["nir"] % i), np.ascontiguousarray(img[..., 3]))
        if frame.labels is not None:
            _write_png(root / (LAYOUT["annotations"] % i), colour_mask(frame.labels)[..., ::-1])
        info = frame.extras.get(SIM_EXTRAS_KEY)
        if isinstance(info, SimFrameInfo):
            if info.instances.max(initial=0) > np.iinfo(np.uint16).max:
                raise DatasetError(f"{root / (LAYOUT['instances'] % i)}: plant id "
                                   f"{info.instances.max()} does not fit a 16-bit PNG")
            _write_png(root / (LAYOUT["instances"] % i), info.instances.astype(np.uint16))
        stamps.append(frame.stamp)
        if progress is not None:
            progress()
    (root / LAYOUT["timestamps"]).write_text("".join(f"{t:.9f}\n" for t in stamps))
    poses = list(odometry)
    lines = [ODOM_HEADER] + [f"{p.stamp:.9f} {p.vx:.10g} {p.vy:.10g} {p.wz:.10g} {p.x:.10g} {p.y:.10g} "
                             f"{p.yaw:.10g}" for p in poses]
    (root / LAYOUT["odometry"]).write_text("\n".join(lines) + "\n")
    if camera is not None:
        (root / LAYOUT["calibration_rgb"]).write_text(camera_info_yaml(camera, "driver_rgb"))
        (root / LAYOUT["calibration_nir"]).write_text(camera_info_yaml(camera, "driver_nir"))
    plant_list = [{"id": p.id, "class": CLASS_NAMES[int(p.cls)], "kind": p.kind, "x": round(p.x, 6),
                   "y": round(p.y, 6), "area": float(f"{p.area:.6g}"), "intra_row": p.intra_row}
                  for p in plants]
    doc = {"frame": "odom", "units": {"x": "m", "y": "m", "area": "m^2"}, "plants": plant_list}
    (root / LAYOUT["plants"]).write_text(yaml.safe_dump(doc, sort_keys=False))
    if metadata is not None:
        (root / "sim.yaml").write_text(yaml.safe_dump(metadata, sort_keys=False))
    return DatasetSummary(root, len(stamps), len(poses), len(plant_list))
