"""Labelled datasets: Sugar Beets 2016 annotated folders, or a flat folder of single images.

Layouts (all but the images optional)::

    camera/jai/rgb/rgb_%05d.png, camera/jai/nir/nir_%05d.png, camera/jai/annotations/ann_%05d.png
    camera/jai/timestamp/timestamps.txt, odometry/odom.txt, calibration/jai/jai_camera_rgb.yaml,
    calibration/extrinsics/extrinsics.yaml          (the raw-chunk layout of :mod:`.bonirob`)

Flat folders ``rgb/`` (or ``images/``, or ``images/rgb/`` beside ``images/nir/``), ``nir/``, ``annotations/`` (or ``annotation/``, ``labels/``,
``masks/``) beside ``timestamps.txt``, ``odom.txt``, ``camera_info.yaml`` are accepted too, and so is
one folder with images and annotations side by side (``007_image.png`` + ``007_annotation.png``,
optionally ``007_nir.png``). Files are matched by their stem with a known prefix and/or suffix
removed, case-insensitively (``rgb_``, ``image_``, ``img_``, ``nir_``, ``ann_``, ``annotation_``,
``label(s)_``, ``mask_`` and the same words as ``_suffix``). In the folder that holds the images, a
file tagged NIR or annotation is one (when there is no NIR / annotation folder) and every other PNG
is an image; in the other folders the tags are only removed. Images are PNG or JPEG (``.jpg``,
``.jpeg``); without NIR images frames are 3-channel RGB. Annotations are colour PNGs (black soil,
(0,255,0) crop, (255,0,0) weed, RGB) or 1-channel PNGs of class ids (0 soil, 1 crop, 2 weed); other
ids or colours are read through a class map (``classes=``, :mod:`.classmap`).

Without a timestamps file the folder holds single images (:attr:`LabelledDataset.single_images`):
each image is a sample of its own, never part of a sequence. The camera comes from the calibration
file or, without one, from the images' ground resolution (``ground_resolution_m``, m/px, see
:func:`camera_from_ground_resolution`), or else an assumed one (``default_mm_per_px``; then
:attr:`LabelledDataset.scale_assumed` is True and object sizes are in that assumed scale). A bad file raises DatasetError naming it; nothing is
skipped silently.
"""
from __future__ import annotations

import math
import re
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

from ..errors import DatasetError, InputError
from ..types import CHANNELS, CLASS_COLOURS, CameraModel, CameraMount, ClassId, Frame, Pose2D, colour_mask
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
from .classmap import ClassMap

__all__ = [
    "ANN_DIR",
    "ANNOTATION_DIRS",
    "LabelledDataset",
    "assumed_mm_per_px",
    "calibration_file",
    "camera_from_ground_resolution",
    "colour_from_labels",
    "holdout_split",
    "fold_split",
    "labels_from_colour",
    "read_annotation",
    "write_annotation",
    "write_labelled_dataset",
]

ANN_DIR = "camera/jai/annotations"
_RGB_DIRS = ("camera/jai/rgb", "images/rgb", "rgb", "images")
_NIR_DIRS = ("camera/jai/nir", "images/nir", "nir")
ANNOTATION_DIRS = (ANN_DIR, "annotations", "annotation", "labels", "masks")
_STAMP_FILES = (TIMESTAMPS_TXT, "timestamps.txt")
_ODOM_FILES = (ODOM_TXT, "odom.txt")
_CAMERA_FILES = (CAMERA_YAML, "camera_info.yaml")
_EXT_FILES = (EXTRINSICS_YAML, "extrinsics.yaml")
#: file-name tags -> the role of the file ('rgb' image, 'nir' image, 'ann' annotation)
_TAGS = {"rgb": "rgb", "image": "rgb", "img": "rgb", "nir": "nir", "ann": "ann", "annotation": "ann",
         "label": "ann", "labels": "ann", "mask": "ann"}
_TAG = "|".join(sorted(_TAGS, key=len, reverse=True))
_PREFIX = re.compile(rf"^({_TAG})[_-](?=.)", re.IGNORECASE)
_SUFFIX = re.compile(rf"(?<=.)[_-]({_TAG})$", re.IGNORECASE)
_IMAGE_EXT = (".png", ".jpg", ".jpeg")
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


def read_annotation(path: str | Path, *, colours: Mapping[tuple[int, int, int], int] | None = None,
                    classes: ClassMap | None = None) -> np.ndarray:
    """Annotation PNG (colour, RGB(A), or 1-channel class ids) -> labels (H, W) uint8.

    ``classes`` says what the ids (or colours) of the files mean (default: ours); ``colours``, when
    given, replaces its colours."""
    img = _read_png(path, cv2.IMREAD_UNCHANGED)
    if img.ndim == 2:
        if classes is None:
            bad = np.setdiff1d(np.unique(img), [int(c) for c in ClassId])
            if bad.size:
                raise DatasetError(f"{path}: label ids {bad[:5].tolist()} are not soil/crop/weed (0/1/2); "
                                   "give the mask's classes, e.g. --classes 0:soil,1:weed,2:crop "
                                   "(data.classes in a training config)")
            return img
        return classes.labels_from_index(img, path)
    if colours is None and classes is not None:
        colours = classes.colours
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


def camera_from_ground_resolution(width: int, height: int, m_per_px: float,
                                  camera_height: float = DEFAULT_CAMERA_HEIGHT) -> CameraModel:
    """The pinhole camera of ``width`` x ``height`` images whose ground resolution at
    ``camera_height`` (default the nominal :data:`~.bonirob.DEFAULT_CAMERA_HEIGHT`, 0.85 m) is
    ``m_per_px``: for images of a known scale without a calibration. Everything downstream
    (input size, object areas, distances) depends on the scale only, not on the nominal height."""
    if not (math.isfinite(m_per_px) and m_per_px > 0):
        raise InputError(f"ground resolution must be a finite m/px > 0, got {m_per_px}")
    if not (math.isfinite(camera_height) and camera_height > 0):
        raise InputError(f"camera height must be finite and > 0, got {camera_height}")
    f = camera_height / m_per_px
    return CameraModel(width, height, f, f, (width - 1) / 2, (height - 1) / 2)


def calibration_file(root: str | Path) -> Path | None:
    """The calibration file :class:`LabelledDataset` reads in ``root`` (None: the folder has none,
    so its images' scale must be given as a ground resolution)."""
    return _first_existing(Path(root), _CAMERA_FILES, is_dir=False)


def assumed_mm_per_px(root: str | Path, model_m_per_px: float, model_width: int) -> float | None:
    """The scale to assume for a folder without a calibration when scoring a model on it: its
    images are taken to span what the model's input spans (the image width over the model's input
    width at the model's ground resolution), the scale a model trained on such a folder without a
    scale assumed. None when the folder has a calibration file."""
    if calibration_file(root) is not None:
        return None
    width = LabelledDataset(root, default_mm_per_px=1.0, read_labels=False).camera.width
    return 1000.0 * model_m_per_px * model_width / width


def holdout_split(sequences: Sequence[tuple[int, ...]], n_val: int, seed: int, *, source: str = "dataset"
                  ) -> tuple[list[tuple[int, ...]], list[tuple[int, ...]]]:
    """Seeded random hold-out: (training, validation) sequences, each list in the input order.

    ``n_val`` sequences (capped to leave one for training) are drawn at random with ``seed``, not
    the last ones by name. No validation target frame is part of a training sequence, not even as
    history (such training sequences are dropped); a validation sequence's history frames may be
    training targets (they are inputs there, their labels are never scored).
    """
    n = len(sequences)
    n_val = max(0, min(int(n_val), n - 1))
    if n_val == 0:
        return list(sequences), []
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0x5EED])
    picked = {int(i) for i in rng.choice(n, size=n_val, replace=False)}
    return _split(sequences, picked, source)


def fold_split(sequences: Sequence[tuple[int, ...]], folds: int, fold: int, seed: int, *, source: str = "dataset"
               ) -> tuple[list[tuple[int, ...]], list[tuple[int, ...]]]:
    """Fold ``fold`` (0-based) of ``folds`` for validation, the rest for training: the sequences in a
    seeded random order cut into ``folds`` parts of near-equal size, so that the folds of one seed
    hold every sequence for validation exactly once (k-fold cross-validation). The same leak rule as
    :func:`holdout_split`."""
    n = len(sequences)
    if not 2 <= folds <= n:
        raise DatasetError(f"{source}: {folds} folds need at least {folds} sequences and 2 folds, the dataset has {n}")
    if not 0 <= fold < folds:
        raise DatasetError(f"{source}: fold {fold} is not one of 0..{folds - 1}")
    order = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0xF01D]).permutation(n)
    picked = {int(i) for i in np.array_split(order, folds)[fold]}
    return _split(sequences, picked, source)


def _split(sequences: Sequence[tuple[int, ...]], picked: set[int], source: str
           ) -> tuple[list[tuple[int, ...]], list[tuple[int, ...]]]:
    n_val = len(picked)
    val = [s for i, s in enumerate(sequences) if i in picked]
    held = {s[-1] for s in val}
    train = [s for i, s in enumerate(sequences) if i not in picked and held.isdisjoint(s)]
    if not train:
        raise DatasetError(f"{source}: no training sequences left after holding out {n_val} of {len(sequences)} for "
                           "validation (each training sequence contains a validation frame); hold out fewer")
    return train, val


def _natural_key(text: str) -> list[object]:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", text)]


def _split_stem(path: Path) -> tuple[str, str | None]:
    """A file's frame key (its stem without prefix/suffix tags) and the role the tags name."""
    key, roles = path.stem, set()
    m = _PREFIX.match(key)
    if m:
        roles.add(_TAGS[m.group(1).lower()])
        key = key[m.end():]
    m = _SUFFIX.search(key)
    if m:
        roles.add(_TAGS[m.group(1).lower()])
        key = key[:m.start()]
    if len(roles) > 1:
        raise DatasetError(f"{path}: the name is tagged as more than one of image/NIR/annotation")
    return key, roles.pop() if roles else None


def _stem_key(path: Path) -> str:
    return _split_stem(path)[0]


def _first_existing(root: Path, names: Sequence[str], *, is_dir: bool) -> Path | None:
    for name in names:
        p = root / name
        if (p.is_dir() if is_dir else p.is_file()):
            return p
    return None


def _pngs(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in _IMAGE_EXT and p.is_file())


def _add(out: dict[str, Path], key: str, p: Path) -> None:
    if key in out:
        raise DatasetError(f"{p}: same frame key {key!r} as {out[key]}")
    out[key] = p


def _by_key(folder: Path) -> dict[str, Path]:
    """PNGs of a one-role folder by frame key (tags removed, not checked)."""
    out: dict[str, Path] = {}
    for p in _pngs(folder):
        _add(out, _stem_key(p), p)
    return out


def _by_role(folder: Path) -> dict[str, dict[str, Path]]:
    """PNGs of the image folder by role ('rgb' also for untagged files), then by frame key."""
    out: dict[str, dict[str, Path]] = {"rgb": {}, "nir": {}, "ann": {}}
    for p in _pngs(folder):
        key, role = _split_stem(p)
        _add(out[role or "rgb"], key, p)
    return out


class LabelledDataset:
    """Random access to the labelled frames of one dataset folder (images are read on access).

    The camera is, in order: ``camera``; a pinhole camera of ground resolution
    ``ground_resolution_m`` (m/px of the images as stored, at the mount's height, see
    :func:`camera_from_ground_resolution`; then every image must have the first one's size); the
    calibration file. A calibration made for another resolution of the same aspect ratio is
    rescaled to the image size. ``mount`` overrides the extrinsics (whose height is never in the
    files: ``camera_height``). Frames have ``pose`` interpolated from the odometry at their stamps
    (None outside its span, see :func:`.bonirob.poses_at`), or None without odometry; without
    timestamps the folder holds single images (:attr:`single_images`), the stamp is the frame index
    in seconds and there must be no odometry. ``require_labels=False`` allows frames without an
    annotation (their ``labels`` are None); ``read_labels=False`` ignores annotations altogether.
    """

    def __init__(self, root: str | Path, *, camera: CameraModel | None = None,
                 ground_resolution_m: float | None = None,
                 mount: CameraMount | None = None, camera_height: float = DEFAULT_CAMERA_HEIGHT,
                 require_labels: bool = True, max_extrapolation: float = 0.0,
                 colours: Mapping[tuple[int, int, int], int] | None = None, read_labels: bool = True,
                 classes: ClassMap | None = None, default_mm_per_px: float | None = None) -> None:
        self.root = root = Path(root)
        self._colours = colours
        self._classes = classes
        #: True when the scale is ``default_mm_per_px`` (no calibration, none given): sizes are assumed
        self.scale_assumed = False
        if camera is not None and ground_resolution_m is not None:
            raise InputError(f"{root}: give camera= or ground_resolution_m=, not both")
        img_dir = _first_existing(root, _RGB_DIRS, is_dir=True)
        side = _by_role(img_dir if img_dir is not None else root)
        rgb = side["rgb"]
        if not rgb:
            if img_dir is not None:
                raise DatasetError(f"{img_dir}: no PNG images")
            raise DatasetError(f"{root}: no RGB folder (looked for {', '.join(_RGB_DIRS)}) and no PNG images "
                               "in it (e.g. 007_image.png beside 007_annotation.png)")
        self._img_dir = img_dir if img_dir is not None else root
        self.keys: tuple[str, ...] = tuple(sorted(rgb, key=_natural_key))
        self._rgb = tuple(rgb[k] for k in self.keys)
        self._nir = self._match(root, _NIR_DIRS, side["nir"], "NIR image", required=True)
        if read_labels:
            self._ann = self._match(root, ANNOTATION_DIRS, side["ann"], "annotation", required=require_labels)
        else:  # the images only (to segment them): annotations are neither matched nor read
            self._ann = (None,) * len(self.keys)
        if read_labels and require_labels and all(p is None for p in self._ann):
            raise DatasetError(f"{root}: no annotation folder (looked for {', '.join(ANNOTATION_DIRS)}) and no "
                               f"annotations beside the images in {self._img_dir} (e.g. 007_annotation.png)")

        self.mount = mount if mount is not None else self._read_mount(root, camera_height)
        self._fixed_size = ground_resolution_m is not None
        if camera is not None:
            self.camera: CameraModel = camera
        elif ground_resolution_m is not None:
            h, w = _read_png(self._rgb[0], cv2.IMREAD_UNCHANGED).shape[:2]
            try:
                self.camera = camera_from_ground_resolution(w, h, ground_resolution_m, self.mount.height)
            except InputError as err:
                raise DatasetError(f"{root}: {err}") from err
        else:
            cam_path = _first_existing(root, _CAMERA_FILES, is_dir=False)
            if cam_path is None and default_mm_per_px is not None:
                h, w = _read_png(self._rgb[0], cv2.IMREAD_UNCHANGED).shape[:2]
                self.camera = camera_from_ground_resolution(w, h, default_mm_per_px / 1000.0, self.mount.height)
                self._fixed_size = self.scale_assumed = True
            elif cam_path is None:
                raise DatasetError(
                    f"{root}: no calibration ({' or '.join(_CAMERA_FILES)}) and no ground resolution: give "
                    "the images' scale in mm/px (--mm-per-px; data.mm_per_px in a training config; "
                    "ground_resolution_m in Python) or add a calibration file")
            else:
                self.camera = parse_camera_info_yaml(cam_path)

        stamp_path = _first_existing(root, _STAMP_FILES, is_dir=False)
        odom_path = _first_existing(root, _ODOM_FILES, is_dir=False)
        #: True without a timestamps file: every image is a sample of its own (no sequences).
        self.single_images = stamp_path is None
        if stamp_path is not None:
            stamps = read_timestamps_txt(stamp_path)
            if len(stamps) != len(self.keys):
                raise DatasetError(f"{stamp_path}: {len(stamps)} stamps for {len(self.keys)} images")
        else:
            if odom_path is not None:
                raise DatasetError(f"{odom_path}: odometry but no timestamps ({' or '.join(_STAMP_FILES)}) "
                                   "to place the images on it")
            stamps = [float(i) for i in range(len(self.keys))]
        self.stamps: tuple[float, ...] = tuple(stamps)
        self.odometry: tuple[Pose2D, ...] = tuple(read_odom_txt(odom_path)) if odom_path else ()
        if stamp_path is None or not self.odometry:
            self.poses: tuple[Pose2D | None, ...] = (None,) * len(self.keys)
        else:
            self.poses = tuple(poses_at(self.odometry, self.stamps, max_extrapolation=max_extrapolation))

    def _match(self, root: Path, names: Sequence[str], beside: dict[str, Path], what: str, *, required: bool
               ) -> tuple[Path | None, ...]:
        folder = _first_existing(root, names, is_dir=True)
        if folder is not None and beside:
            first = next(iter(beside.values()))
            raise DatasetError(f"{first}: {what}s both in {folder} and beside the images ({len(beside)} files)")
        if folder is None and not beside:
            return (None,) * len(self.keys)
        found = _by_key(folder) if folder is not None else beside
        where = folder if folder is not None else self._img_dir
        out = tuple(found.get(k) for k in self.keys)
        if required:
            for i, (key, path) in enumerate(zip(self.keys, out, strict=True)):
                if path is None:
                    raise DatasetError(f"{where}: no {what} for frame {key!r} ({self._rgb[i]})")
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

    @property
    def channels(self) -> tuple[str, ...]:
        """Channel names of the frames: R, G, B, NIR or R, G, B."""
        return CHANNELS if self.has_nir else CHANNELS[:3]

    def check_channels(self, channels: int, what: str = "the model") -> None:
        """DatasetError unless the frames have ``channels`` channels (``what`` names the consumer)."""
        have = len(self.channels)
        if channels == have:
            return
        if channels == len(CHANNELS) and not self.has_nir:
            raise DatasetError(
                f"{self.root}: no NIR folder (looked for {', '.join(_NIR_DIRS)}, or *_nir.png beside the "
                f"images in {self._img_dir}) but {what} takes {channels} channels ({', '.join(CHANNELS)}); "
                "for RGB-only data use a 3-channel model (network.in_channels: 3)")
        raise DatasetError(f"{self.root}: frames have {have} channels ({', '.join(self.channels)}) but {what} "
                           f"takes {channels}")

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
            labels = read_annotation(ann_path, colours=self._colours, classes=self._classes)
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
        if self._fixed_size:
            raise DatasetError(f"{path}: image is {width}x{height} but {self._rgb[0]} is {cam.width}x"
                               f"{cam.height}; one ground resolution (mm/px) needs images of one size")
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
