"""Readers and writers for the BoniRob / Sugar Beets 2016 raw-data chunk layout.

A chunk (Chebrolu et al., IJRR 2017) looks like::

    camera/jai/rgb/rgb_%05d.png            3-channel PNG (OpenCV reads BGR)
    camera/jai/nir/nir_%05d.png            1-channel PNG (near infra-red)
    camera/jai/timestamp/timestamps.txt    one UNIX time [s] per image, same order
    odometry/odom.txt                      '#' header; t vx vy wz x y heading
    calibration/jai/jai_camera_rgb.yaml    ROS camera_info YAML
    calibration/extrinsics/extrinsics.yaml name: x y z qx qy qz qw (base_link -> sensor)

The file formats (camera_info YAML, odom.txt, timestamps.txt, extrinsics) have readers and writers
here, so the simulator's dataset writer produces exactly what these readers accept.

Poses: each image gets the odometry pose linearly interpolated at its stamp. An image outside the
odometry time span gets ``pose=None`` unless it lies within ``max_extrapolation`` seconds of the
span, in which case the nearest end pose is extrapolated with its body velocities (constant
velocity). The default (0 s) never guesses: on the real chunks the first image precedes odometry.

The camera height is not recorded in the files; ``camera_height`` defaults to 0.85 m (the paper's
~1 mm/px at 512x384 from 1296x966 with fx = 2150 px; the sample's measured 0.39 mm/px gives
0.83-0.84 m).
"""
from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from ..errors import DatasetError, InputError
from ..types import CameraModel, CameraMount, Frame, Pose2D

__all__ = [
    "CAMERA_YAML",
    "DEFAULT_CAMERA_HEIGHT",
    "EXTRINSICS_YAML",
    "NIR_DIR",
    "ODOM_TXT",
    "RGB_DIR",
    "TIMESTAMPS_TXT",
    "BonirobChunk",
    "extrinsic_from_mount",
    "iter_bonirob_frames",
    "mount_from_extrinsic",
    "parse_camera_info_yaml",
    "poses_at",
    "read_bonirob_chunk",
    "read_extrinsics_yaml",
    "read_odom_txt",
    "read_rgbn",
    "read_timestamps_txt",
    "write_camera_info_yaml",
    "write_extrinsics_yaml",
    "write_odom_txt",
    "write_rgbn",
    "write_timestamps_txt",
]

DEFAULT_CAMERA_HEIGHT = 0.85
RGB_DIR = "camera/jai/rgb"
NIR_DIR = "camera/jai/nir"
TIMESTAMPS_TXT = "camera/jai/timestamp/timestamps.txt"
ODOM_TXT = "odometry/odom.txt"
CAMERA_YAML = "calibration/jai/jai_camera_rgb.yaml"
EXTRINSICS_YAML = "calibration/extrinsics/extrinsics.yaml"
_CAMERA_KEY = "jai_camera"
_ODOM_HEADER = ("# Time Stamp || Linear Velocity x [m/s] || Linear Velocity y [m/s] || "
                "Angular Velocity z [rad/s] || Position x [m] || Position y [m] || Heading [rad]")


# --------------------------------------------------------------------------- camera_info YAML
def parse_camera_info_yaml(path: str | Path) -> CameraModel:
    """ROS camera_info YAML (image_width/height, camera_matrix) -> CameraModel.

    Only undistorted cameras are accepted: non-zero distortion coefficients raise DatasetError.
    """
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
        width, height = int(doc["image_width"]), int(doc["image_height"])
        k = [float(v) for v in doc["camera_matrix"]["data"]]
        dist = [float(v) for v in (doc.get("distortion_coefficients") or {}).get("data", [])]
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as err:
        raise DatasetError(f"{path}: not a readable camera_info YAML ({err!r})") from err
    if len(k) != 9:
        raise DatasetError(f"{path}: camera_matrix needs 9 values, got {len(k)}")
    if any(abs(d) > 1e-12 for d in dist):
        raise DatasetError(f"{path}: distortion {dist} is not supported (images must be undistorted)")
    try:
        return CameraModel(width, height, k[0], k[4], k[2], k[5])
    except InputError as err:
        raise DatasetError(f"{path}: {err}") from err


def write_camera_info_yaml(camera: CameraModel, path: str | Path, *, camera_name: str = "camera") -> Path:
    """Write ``camera`` as a ROS camera_info YAML (plumb_bob, zero distortion); returns the path."""
    path = Path(path)
    k = [camera.fx, 0.0, camera.cx, 0.0, camera.fy, camera.cy, 0.0, 0.0, 1.0]
    p = [camera.fx, 0.0, camera.cx, 0.0, 0.0, camera.fy, camera.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    doc = {
        "image_width": camera.width,
        "image_height": camera.height,
        "camera_name": camera_name,
        "camera_matrix": {"rows": 3, "cols": 3, "data": k},
        "distortion_model": "plumb_bob",
        "distortion_coefficients": {"rows": 1, "cols": 5, "data": [0.0] * 5},
        "rectification_matrix": {"rows": 3, "cols": 3, "data": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]},
        "projection_matrix": {"rows": 3, "cols": 4, "data": p},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    return path


# --------------------------------------------------------------------------- odometry / stamps
def read_odom_txt(path: str | Path) -> list[Pose2D]:
    """odom.txt ('#' comments; t vx vy wz x y heading per line) -> poses sorted by time."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as err:
        raise DatasetError(f"{path}: cannot read odometry ({err})") from err
    poses: list[Pose2D] = []
    for num, line in enumerate(lines, 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            t, vx, vy, wz, x, y, yaw = (float(v) for v in line.split())
            poses.append(Pose2D(t, x, y, yaw, vx, vy, wz))
        except (ValueError, InputError) as err:
            raise DatasetError(f"{path}:{num}: bad odometry line {line!r} ({err})") from err
    stamps = [p.stamp for p in poses]
    if any(b < a for a, b in itertools.pairwise(stamps)):
        raise DatasetError(f"{path}: odometry stamps are not sorted by time")
    return poses


def write_odom_txt(poses: Sequence[Pose2D], path: str | Path) -> Path:
    """Write poses in the odom.txt format read by :func:`read_odom_txt`; returns the path."""
    path = Path(path)
    rows = [_ODOM_HEADER]
    rows += [f"{p.stamp:.9f} {p.vx:.10g} {p.vy:.10g} {p.wz:.10g} {p.x:.10f} {p.y:.10f} {p.yaw:.10g}"
             for p in poses]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(rows) + "\n")
    return path


def read_timestamps_txt(path: str | Path) -> list[float]:
    """timestamps.txt (one time [s] per line) -> list of stamps."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as err:
        raise DatasetError(f"{path}: cannot read timestamps ({err})") from err
    stamps: list[float] = []
    for num, line in enumerate(lines, 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            value = float(line.split()[0])
        except ValueError as err:
            raise DatasetError(f"{path}:{num}: bad timestamp {line!r}") from err
        if not math.isfinite(value):
            raise DatasetError(f"{path}:{num}: timestamp is not finite: {line!r}")
        stamps.append(value)
    return stamps


def write_timestamps_txt(stamps: Sequence[float], path: str | Path) -> Path:
    """Write one stamp per line (nanosecond digits); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(f"{s:.9f}\n" for s in stamps))
    return path


def poses_at(odometry: Sequence[Pose2D], stamps: Sequence[float], *, max_extrapolation: float = 0.0
             ) -> list[Pose2D | None]:
    """Odometry interpolated at each stamp; None outside the span (+ ``max_extrapolation`` s)."""
    out: list[Pose2D | None] = []
    times = [p.stamp for p in odometry]
    for t in stamps:
        if not odometry:
            out.append(None)
            continue
        i = bisect.bisect_left(times, t)
        if i < len(times) and times[i] == t:
            out.append(odometry[i])
        elif 0 < i < len(times):
            out.append(Pose2D.interpolate(odometry[i - 1], odometry[i], t))
        else:
            end = odometry[0] if i == 0 else odometry[-1]
            dt = t - end.stamp
            out.append(_extrapolate(end, dt) if abs(dt) <= max_extrapolation else None)
    return out


def _extrapolate(p: Pose2D, dt: float) -> Pose2D:
    """Constant body-velocity motion of ``p`` over ``dt`` seconds (first order)."""
    c, s = math.cos(p.yaw), math.sin(p.yaw)
    return Pose2D(p.stamp + dt, p.x + (c * p.vx - s * p.vy) * dt, p.y + (s * p.vx + c * p.vy) * dt,
                  p.yaw + p.wz * dt, p.vx, p.vy, p.wz)


# --------------------------------------------------------------------------- extrinsics
def read_extrinsics_yaml(path: str | Path) -> dict[str, tuple[float, ...]]:
    """extrinsics.yaml ('name: x y z qx qy qz qw' per line) -> {name: 7 floats}."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as err:
        raise DatasetError(f"{path}: cannot read extrinsics ({err})") from err
    if not isinstance(doc, dict):
        raise DatasetError(f"{path}: extrinsics must map sensor names to 'x y z qx qy qz qw'")
    out: dict[str, tuple[float, ...]] = {}
    for name, value in doc.items():
        try:
            vals = tuple(float(v) for v in (value.split() if isinstance(value, str) else value))
        except (TypeError, ValueError) as err:
            raise DatasetError(f"{path}: bad extrinsic for {name!r}: {value!r}") from err
        if len(vals) != 7 or not all(math.isfinite(v) for v in vals):
            raise DatasetError(f"{path}: extrinsic {name!r} needs 7 finite values, got {value!r}")
        out[str(name)] = vals
    return out


def write_extrinsics_yaml(extrinsics: dict[str, Sequence[float]], path: str | Path) -> Path:
    """Write {name: (x, y, z, qx, qy, qz, qw)} in the extrinsics.yaml format; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(f"{name}: {' '.join(f'{v:.10g}' for v in vals)}\n\n"
                            for name, vals in extrinsics.items()))
    return path


def mount_from_extrinsic(values: Sequence[float], *, height: float = DEFAULT_CAMERA_HEIGHT,
                         max_tilt_deg: float = 10.0) -> CameraMount:
    """base_link -> camera (x y z qx qy qz qw) -> CameraMount(height, x, y, yaw).

    The yaw is the heading of the image's "up" direction (-y of the optical frame) in base_link.
    The camera must look down (optical z within ``max_tilt_deg`` of -z) and must not be mirrored.
    ``z`` is ignored: base_link's height above the ground is unknown, so ``height`` is given.
    """
    x, y, _z, qx, qy, qz, qw = (float(v) for v in values)
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if n < 1e-9:
        raise InputError(f"extrinsic quaternion is zero: {tuple(values)}")
    qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
    # columns of the rotation matrix = optical axes expressed in base_link
    y_axis = (2 * (qx * qy - qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz + qx * qw))
    z_axis = (2 * (qx * qz + qy * qw), 2 * (qy * qz - qx * qw), 1 - 2 * (qx * qx + qy * qy))
    if -z_axis[2] < math.cos(math.radians(max_tilt_deg)):
        raise InputError(f"camera does not look straight down: optical z in base_link is {z_axis}")
    return CameraMount(height=height, x=x, y=y, yaw=math.atan2(-y_axis[1], -y_axis[0]))


# --------------------------------------------------------------------------- images
def read_rgbn(rgb_path: str | Path, nir_path: str | Path | None) -> np.ndarray:
    """RGB PNG (+ NIR PNG) -> (H, W, 4) R, G, B, NIR uint8, or (H, W, 3) RGB without NIR."""
    rgb = _read_png(rgb_path, cv2.IMREAD_COLOR)
    rgb = cv2.cvtColor(rgb, cv2.COLOR_BGR2RGB)
    if nir_path is None:
        return rgb
    nir = _read_png(nir_path, cv2.IMREAD_GRAYSCALE)
    if nir.shape != rgb.shape[:2]:
        raise DatasetError(f"{nir_path}: NIR is {nir.shape[1]}x{nir.shape[0]} but "
                           f"{rgb_path} is {rgb.shape[1]}x{rgb.shape[0]}")
    return np.ascontiguousarray(np.dstack([rgb, nir]))


def write_rgbn(image: np.ndarray, rgb_path: str | Path, nir_path: str | Path | None) -> None:
    """(H, W, 4) R, G, B, NIR uint8 -> RGB PNG + NIR PNG (the inverse of :func:`read_rgbn`)."""
    if image.ndim != 3 or image.shape[2] not in (3, 4) or image.dtype != np.uint8:
        raise InputError(f"image must be (H, W, 3|4) uint8, got {image.shape} {image.dtype}")
    _write_png(rgb_path, cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2BGR))
    if nir_path is not None:
        if image.shape[2] != 4:
            raise InputError(f"{nir_path}: no NIR channel in a {image.shape} image")
        _write_png(nir_path, np.ascontiguousarray(image[..., 3]))


def _read_png(path: str | Path, flags: int) -> np.ndarray:
    img = cv2.imread(str(path), flags)
    if img is None:
        raise DatasetError(f"{path}: unreadable image")
    if img.dtype != np.uint8:
        raise DatasetError(f"{path}: expected 8-bit image, got {img.dtype}")
    return img


def _write_png(path: str | Path, img: np.ndarray) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), img, [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise DatasetError(f"{path}: cannot write image")


# --------------------------------------------------------------------------- the chunk
@dataclass(frozen=True)
class BonirobChunk:
    """One raw-data chunk: frames (with interpolated poses), the raw odometry, camera and mount."""

    root: Path
    frames: tuple[Frame, ...]
    odometry: tuple[Pose2D, ...]
    camera: CameraModel
    mount: CameraMount


@dataclass(frozen=True)
class _ChunkIndex:
    rgb: tuple[Path, ...]
    nir: tuple[Path | None, ...]
    stamps: tuple[float, ...]
    poses: tuple[Pose2D | None, ...]
    odometry: tuple[Pose2D, ...]
    camera: CameraModel
    mount: CameraMount


def _index_chunk(root: Path, camera_height: float, max_extrapolation: float) -> _ChunkIndex:
    rgb_dir, nir_dir = root / RGB_DIR, root / NIR_DIR
    if not rgb_dir.is_dir():
        raise DatasetError(f"{rgb_dir}: no RGB image folder (is {root} an unpacked BoniRob chunk?)")
    rgb = tuple(sorted(rgb_dir.glob("rgb_*.png")))
    if not rgb:
        raise DatasetError(f"{rgb_dir}: no rgb_*.png images")
    nir: tuple[Path | None, ...] = (None,) * len(rgb)
    if nir_dir.is_dir():
        nir = tuple(nir_dir / p.name.replace("rgb_", "nir_", 1) for p in rgb)
        for p in nir:
            if p is not None and not p.is_file():
                raise DatasetError(f"{p}: missing NIR image")
    stamps = tuple(read_timestamps_txt(root / TIMESTAMPS_TXT))
    if len(stamps) != len(rgb):
        raise DatasetError(f"{root / TIMESTAMPS_TXT}: {len(stamps)} stamps for {len(rgb)} images")
    odom_path = root / ODOM_TXT
    odometry = tuple(read_odom_txt(odom_path)) if odom_path.is_file() else ()
    camera = parse_camera_info_yaml(root / CAMERA_YAML)
    ext_path = root / EXTRINSICS_YAML
    mount = CameraMount(height=camera_height)
    if ext_path.is_file():
        ext = read_extrinsics_yaml(ext_path)
        if _CAMERA_KEY not in ext:
            raise DatasetError(f"{ext_path}: no {_CAMERA_KEY!r} entry")
        try:
            mount = mount_from_extrinsic(ext[_CAMERA_KEY], height=camera_height)
        except InputError as err:
            raise DatasetError(f"{ext_path}: {err}") from err
    poses = tuple(poses_at(odometry, stamps, max_extrapolation=max_extrapolation))
    return _ChunkIndex(rgb, nir, stamps, poses, odometry, camera, mount)


def _load_frame(idx: _ChunkIndex, i: int) -> Frame:
    image = read_rgbn(idx.rgb[i], idx.nir[i])
    if image.shape[:2] != (idx.camera.height, idx.camera.width):
        raise DatasetError(f"{idx.rgb[i]}: image is {image.shape[1]}x{image.shape[0]} but the "
                           f"calibration is {idx.camera.width}x{idx.camera.height}")
    return Frame(image=image, stamp=idx.stamps[i], camera=idx.camera, pose=idx.poses[i],
                 extras={"index": i, "path": str(idx.rgb[i])})


def iter_bonirob_frames(root: str | Path, *, camera_height: float = DEFAULT_CAMERA_HEIGHT,
                        max_extrapolation: float = 0.0) -> Iterator[Frame]:
    """Yield the chunk's frames one at a time (full chunks are too large to hold in memory)."""
    idx = _index_chunk(Path(root), camera_height, max_extrapolation)
    for i in range(len(idx.rgb)):
        yield _load_frame(idx, i)


def read_bonirob_chunk(root: str | Path, *, camera_height: float = DEFAULT_CAMERA_HEIGHT,
                       max_extrapolation: float = 0.0, indices: Sequence[int] | None = None
                       ) -> BonirobChunk:
    """Read an unpacked raw-data chunk (or the frames ``indices`` of it) into a BonirobChunk.

    The mount's x/y/yaw come from ``calibration/extrinsics/extrinsics.yaml`` (``jai_camera``) when
    present, its height from ``camera_height``. See the module docstring for the pose rule.
    """
    root = Path(root)
    idx = _index_chunk(root, camera_height, max_extrapolation)
    chosen = range(len(idx.rgb)) if indices is None else indices
    frames = []
    for i in chosen:
        if not 0 <= i < len(idx.rgb):
            raise DatasetError(f"{root}: frame index {i} out of range (0..{len(idx.rgb) - 1})")
        frames.append(_load_frame(idx, i))
    return BonirobChunk(root, tuple(frames), idx.odometry, idx.camera, idx.mount)


def extrinsic_from_mount(mount: CameraMount, *, z: float = 0.0) -> tuple[float, ...]:
    """CameraMount -> base_link -> camera (x y z qx qy qz qw), the inverse of mount_from_extrinsic."""
    c, s = math.cos(mount.yaw), math.sin(mount.yaw)
    # optical axes in base_link: x = image right, y = image down, z = down
    m = ((s, -c, 0.0), (-c, -s, 0.0), (0.0, 0.0, -1.0))
    r = [[m[col][row] for col in range(3)] for row in range(3)]  # columns are the axes
    tr = r[0][0] + r[1][1] + r[2][2]
    if tr > 0:
        k = 2.0 * math.sqrt(tr + 1.0)
        q = ((r[2][1] - r[1][2]) / k, (r[0][2] - r[2][0]) / k, (r[1][0] - r[0][1]) / k, 0.25 * k)
    else:
        i = max(range(3), key=lambda j: r[j][j])
        j, n = (i + 1) % 3, (i + 2) % 3
        k = 2.0 * math.sqrt(1.0 + r[i][i] - r[j][j] - r[n][n])
        qv = [0.0, 0.0, 0.0]
        qv[i] = 0.25 * k
        qv[j] = (r[j][i] + r[i][j]) / k
        qv[n] = (r[n][i] + r[i][n]) / k
        q = (qv[0], qv[1], qv[2], (r[n][j] - r[j][n]) / k)
    return (mount.x, mount.y, z, *q)
