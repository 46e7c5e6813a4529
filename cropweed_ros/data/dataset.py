"""Labelled datasets in the Sugar Beets 2016 annotated layout, read into Frames with labels.

Layout (the raw-chunk layout of :mod:`.bonirob` plus colour annotations)::

    camera/jai/rgb/rgb_%05d.png, camera/jai/nir/nir_%05d.png, camera/jai/annotations/ann_%05d.png
    camera/jai/timestamp/timestamps.txt, odometry/odom.txt, calibration/jai/jai_camera_rgb.yaml,
    calibration/extrinsics/extrinsics.yaml          (all but rgb/ optional)

Flat folders ``rgb/``, ``nir/``, ``annotations/`` (or ``annotation/``, ``labels/``) beside
``timestamps.txt``, ``odom.txt``, ``camera_info.yaml`` are accepted too. Files are matched by their
stem with an ``rgb_``/``nir_``/``ann_`` (etc.) prefix removed. Without a NIR folder frames are
3-channel RGB. Annotations are colour PNGs (black soil, (0,255,0) crop, (255,0,0) weed, RGB) or
1-channel PNGs of class ids. A bad file raises DatasetError naming it; nothing is skipped silently.
"""
from __future__ import annotations

import re
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

from ..errors import DatasetError, InputError
from ..types import CLASS_COLOURS, CameraModel, CameraMount, ClassId, Frame, Pose2D, colour_mask
from .bonirob import (
    CAMERA_YAML,
    DEFAULT_CAMERA_HEIGHT,
    EXTRINSICS_YAML,
    ODOM_TXT,
    TIMESTAMPS_TXT,
    _read_png,
    _write_png,
    extrinsic_from_mount,
    mount_from_extrinsic,
    parse_camera_info_yaml,
    poses_at,
    read_extrinsics_yaml,
    read_odom_txt,
    read_rgbn,
    read_timestamps_txt,
    write_camera_info_yaml,
    write_extrinsics_yaml,
    write_odom_txt,
    write_rgbn,
    write_timestamps_txt,
)

__all__ = [
    "ANN_DIR",
    "LabelledDataset",
    "colour_from_labels",
    "labels_from_colour",
    "read_annotation",
    "write_annotation",
    "write_labelled_dataset",
]

ANN_DIR = "camera/jai/annotations"
_RGB_DIRS = ("camera/jai/rgb", "rgb")
_NIR_DIRS = ("camera/jai/nir", "nir")
_ANN_DIRS = (ANN_DIR, "annotations", "annotation", "labels")
_STAMP_FILES = (TIMESTAMPS_TXT, "timestamps.txt")
_ODOM_FILES = (ODOM_TXT, "odom.txt")
_CAMERA_FILES = (CAMERA_YAML, "camera_info.yaml")
_EXT_FILES = (EXTRINSICS_YAML, "extrinsics.yaml")
_PREFIX = re.compile(r"^(rgb|nir|ann|annotation|label|labels|mask)_", re.IGNORECASE)
_IMAGE_EXT = (".png",)
_ASPECT_TOL = 0.01


def _colour_codes(colours: Mapping[tuple[int, int, int], int]) -> dict[int, int]:
    return {(r << 16) | (g << 8) | b: int(c) for (r, g, b), c in colours.items()}


_DEFAULT_COLOURS: dict[tuple[int, int, int], int] = {c: i for i, c in enumerate(CLASS_COLOURS)}


def labels_from_colour(rgb: np.ndarray, *, source: str = "annotation",
                       colours: Mapping[tuple[int, int, int], int] | None = None) -> np.ndarray:
    """Colour annotation (H, W, 3) uint8 in RGB order -> labels (H, W) uint8.

    ``colours`` maps RGB triples to class ids (default: the Sugar Beets colours). Any other
    colour raises DatasetError naming ``source`` and the offending colours.
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise DatasetError(f"{source}: colour annotation must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    table = _colour_codes(colours if colours is not None else _DEFAULT_COLOURS)
    code = (rgb[..., 0].astype(np.int32) << 16) | (rgb[..., 1].astype(np.int32) << 8) | rgb[..., 2]
    values, inverse = np.unique(code, return_inverse=True)
    unknown = [int(v) for v in values if int(v) not in table]
    if unknown:
        shown = ", ".join(f"({v >> 16},{(v >> 8) & 255},{v & 255})" for v in unknown[:5])
        more = f" and {len(unknown) - 5} more" if len(unknown) > 5 else ""
        raise DatasetError(f"{source}: unknown annotation colours (RGB) {shown}{more}")
    lut = np.array([table[int(v)] for v in values], dtype=np.uint8)
    return lut[inverse.reshape(code.shape)]


def colour_from_labels(labels: np.ndarray) -> np.ndarray:
    """Labels (H, W) -> colour annotation (H, W, 3) uint8, RGB (the inverse of labels_from_colour)."""
    return colour_mask(labels)


def read_annotation(path: str | Path, *, colours: Mapping[tuple[int, int, int], int] | None = None
                    ) -> np.ndarray:
    """Annotation PNG (colour, RGB(A), or 1-channel class ids) -> labels (H, W) uint8."""
    img = _read_png(path, cv2.IMREAD_UNCHANGED)
    if img.ndim == 2:
        bad = np.setdiff1d(np.unique(img), [int(c) for c in ClassId])
        if bad.size:
            raise DatasetError(f"{path}: label ids {bad[:5].tolist()} are not soil/crop/weed (0/1/2)")
        return img
    if img.shape[2] == 4:
        img = img[..., :3]
    if img.shape[2] != 3:
        raise DatasetError(f"{path}: annotation has {img.shape[2]} channels")
    return labels_from_colour(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), source=str(path), colours=colours)


def write_annotation(labels: np.ndarray, path: str | Path) -> None:
    """Labels (H, W) -> colour annotation PNG (RGB colours, written as BGR for OpenCV)."""
    if labels.ndim != 2:
        raise InputError(f"{path}: labels must be (H, W), got {labels.shape}")
    _write_png(path, cv2.cvtColor(colour_from_labels(labels), cv2.COLOR_RGB2BGR))


def _natural_key(text: str) -> list[object]:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", text)]


def _stem_key(path: Path) -> str:
    return _PREFIX.sub("", path.stem)


def _first_existing(root: Path, names: Sequence[str], *, is_dir: bool) -> Path | None:
    for name in names:
        p = root / name
        if (p.is_dir() if is_dir else p.is_file()):
            return p
    return None


def _by_key(folder: Path) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for p in folder.iterdir():
        if p.suffix.lower() not in _IMAGE_EXT or not p.is_file():
            continue
        key = _stem_key(p)
        if key in out:
            raise DatasetError(f"{p}: same frame key {key!r} as {out[key]}")
        out[key] = p
    return out


class LabelledDataset:
    """Random access to the labelled frames of one dataset folder (images are read on access).

    ``camera`` overrides the calibration file (required when there is none); a calibration made
    for another resolution of the same aspect ratio is rescaled to the image size. ``mount``
    overrides the extrinsics (whose height is never in the files: ``camera_height``). Frames have
    ``pose`` interpolated from the odometry at their stamps (None outside its span, see
    :func:`.bonirob.poses_at`), or None without odometry or timestamps; without timestamps the
    stamp is the frame index in seconds. ``require_labels=False`` allows frames without an
    annotation (their ``labels`` are None).
    """

    def __init__(self, root: str | Path, *, camera: CameraModel | None = None,
                 mount: CameraMount | None = None, camera_height: float = DEFAULT_CAMERA_HEIGHT,
                 require_labels: bool = True, max_extrapolation: float = 0.0,
                 colours: Mapping[tuple[int, int, int], int] | None = None) -> None:
        self.root = root = Path(root)
        self._colours = colours
        rgb_dir = _first_existing(root, _RGB_DIRS, is_dir=True)
        if rgb_dir is None:
            raise DatasetError(f"{root}: no RGB folder (looked for {', '.join(_RGB_DIRS)})")
        rgb = _by_key(rgb_dir)
        if not rgb:
            raise DatasetError(f"{rgb_dir}: no PNG images")
        self.keys: tuple[str, ...] = tuple(sorted(rgb, key=_natural_key))
        self._rgb = tuple(rgb[k] for k in self.keys)
        self._nir = self._match(root, _NIR_DIRS, "NIR image", required=True)
        self._ann = self._match(root, _ANN_DIRS, "annotation", required=require_labels)
        if require_labels and all(p is None for p in self._ann):
            raise DatasetError(f"{root}: no annotation folder (looked for {', '.join(_ANN_DIRS)})")

        cam_path = _first_existing(root, _CAMERA_FILES, is_dir=False)
        if camera is None and cam_path is None:
            raise DatasetError(f"{root}: no calibration ({' or '.join(_CAMERA_FILES)}); pass camera=")
        self.camera: CameraModel = camera if camera is not None else parse_camera_info_yaml(cam_path)  # type: ignore[arg-type]
        self.mount = mount if mount is not None else self._read_mount(root, camera_height)

        stamp_path = _first_existing(root, _STAMP_FILES, is_dir=False)
        if stamp_path is not None:
            stamps = read_timestamps_txt(stamp_path)
            if len(stamps) != len(self.keys):
                raise DatasetError(f"{stamp_path}: {len(stamps)} stamps for {len(self.keys)} images")
        else:
            stamps = [float(i) for i in range(len(self.keys))]
        self.stamps: tuple[float, ...] = tuple(stamps)
        odom_path = _first_existing(root, _ODOM_FILES, is_dir=False)
        self.odometry: tuple[Pose2D, ...] = tuple(read_odom_txt(odom_path)) if odom_path else ()
        if stamp_path is None or not self.odometry:
            self.poses: tuple[Pose2D | None, ...] = (None,) * len(self.keys)
        else:
            self.poses = tuple(poses_at(self.odometry, self.stamps, max_extrapolation=max_extrapolation))

    def _match(self, root: Path, names: Sequence[str], what: str, *, required: bool
               ) -> tuple[Path | None, ...]:
        folder = _first_existing(root, names, is_dir=True)
        if folder is None:
            return (None,) * len(self.keys)
        found = _by_key(folder)
        out = tuple(found.get(k) for k in self.keys)
        if required:
            for key, path in zip(self.keys, out, strict=True):
                if path is None:
                    raise DatasetError(f"{folder}: no {what} for frame {key!r} ({self._rgb[self.keys.index(key)]})")
        extra = sorted(set(found) - set(self.keys))
        if extra:
            raise DatasetError(f"{found[extra[0]]}: {what} without an RGB image ({len(extra)} such files)")
        return out

    @staticmethod
    def _read_mount(root: Path, height: float) -> CameraMount:
        ext_path = _first_existing(root, _EXT_FILES, is_dir=False)
        if ext_path is None:
            return CameraMount(height=height)
        ext = read_extrinsics_yaml(ext_path)
        if "jai_camera" not in ext:
            raise DatasetError(f"{ext_path}: no 'jai_camera' entry")
        try:
            return mount_from_extrinsic(ext["jai_camera"], height=height)
        except InputError as err:
            raise DatasetError(f"{ext_path}: {err}") from err

    @property
    def has_nir(self) -> bool:
        """True when frames are 4-channel R, G, B, NIR (else 3-channel RGB)."""
        return self._nir[0] is not None

    def __len__(self) -> int:
        return len(self.keys)

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self[i]

    def __getitem__(self, index: int) -> Frame:
        n = len(self)
        if not -n <= index < n:
            raise IndexError(f"{self.root}: frame index {index} out of range ({n} frames)")
        i = index % n
        rgb_path, ann_path = self._rgb[i], self._ann[i]
        image = read_rgbn(rgb_path, self._nir[i])
        labels = None
        if ann_path is not None:
            labels = read_annotation(ann_path, colours=self._colours)
            if labels.shape != image.shape[:2]:
                raise DatasetError(f"{ann_path}: annotation is {labels.shape[1]}x{labels.shape[0]} "
                                   f"but {rgb_path} is {image.shape[1]}x{image.shape[0]}")
        camera = self._camera_for(image.shape[1], image.shape[0], rgb_path)
        return Frame(image=image, stamp=self.stamps[i], camera=camera, pose=self.poses[i], labels=labels,
                     extras={"index": i, "key": self.keys[i], "path": str(rgb_path)})

    def _camera_for(self, width: int, height: int, path: Path) -> CameraModel:
        cam = self.camera
        if (cam.width, cam.height) == (width, height):
            return cam
        if abs(cam.width / cam.height - width / height) > _ASPECT_TOL * width / height:
            raise DatasetError(f"{path}: image is {width}x{height} but the calibration is "
                               f"{cam.width}x{cam.height} (different aspect ratio)")
        return cam.scaled(width, height)


def write_labelled_dataset(root: str | Path, frames: Sequence[Frame], *,
                           odometry: Sequence[Pose2D] | None = None,
                           mount: CameraMount | None = None) -> Path:
    """Write frames (with labels) in the nested layout read by :class:`LabelledDataset`.

    The calibration is the first frame's camera; ``odometry`` defaults to the frames' own poses
    (when all have one). Returns ``root``.
    """
    root = Path(root)
    if not frames:
        raise InputError(f"{root}: no frames to write")
    for i, f in enumerate(frames):
        nir = root / "camera/jai/nir" / f"nir_{i:05d}.png" if f.image.shape[2] == 4 else None
        write_rgbn(f.image, root / "camera/jai/rgb" / f"rgb_{i:05d}.png", nir)
        if f.labels is not None:
            write_annotation(f.labels, root / ANN_DIR / f"ann_{i:05d}.png")
    write_timestamps_txt([f.stamp for f in frames], root / TIMESTAMPS_TXT)
    write_camera_info_yaml(frames[0].camera, root / CAMERA_YAML, camera_name="driver_rgb")
    if odometry is None and all(f.pose is not None for f in frames):
        odometry = [f.pose for f in frames if f.pose is not None]
    if odometry:
        write_odom_txt(odometry, root / ODOM_TXT)
    if mount is not None:
        write_extrinsics_yaml({"jai_camera": extrinsic_from_mount(mount)}, root / EXTRINSICS_YAML)
    return root
