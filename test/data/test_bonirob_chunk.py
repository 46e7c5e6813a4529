"""BoniRob raw-chunk reader and the file formats it shares with the simulator's writer."""
from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from cropweed_ros.data import bonirob as br
from cropweed_ros.data.samples import bonirob_sample_dir
from cropweed_ros.errors import DatasetError, InputError
from cropweed_ros.types import CameraModel, CameraMount, Pose2D

SHARED = Path(os.environ.get("CROPWEED_BONIROB_SAMPLE",
                             Path(__file__).resolve().parents[3] / "shared" / "data" / "bonirob_sample"))


@pytest.fixture(scope="module")
def chunk() -> br.BonirobChunk:
    return br.read_bonirob_chunk(bonirob_sample_dir())


def _travel(a: Pose2D, b: Pose2D) -> float:
    return math.hypot(b.x - a.x, b.y - a.y)


def test_shipped_sample_facts(chunk: br.BonirobChunk) -> None:
    assert len(chunk.frames) == 6
    full = CameraModel(1296, 966, 2150.03686, 2150.03686, 649.2291, 480.680634)
    cam = chunk.camera
    assert (cam.width, cam.height) == (648, 483)
    assert cam.fx == pytest.approx(2150.03686 / 2) and cam.fy == pytest.approx(2150.03686 / 2)
    assert cam.cx == pytest.approx(full.scaled(648, 483).cx, abs=1e-4)
    assert cam.cy == pytest.approx(full.scaled(648, 483).cy, abs=1e-4)
    for f in chunk.frames:
        assert f.image.shape == (483, 648, 4) and f.image.dtype == np.uint8
        assert f.camera == cam
    # odometry ~20 Hz, starting ~0.84 s after the first image -> frame 0 has no pose
    dts = np.diff([p.stamp for p in chunk.odometry])
    assert np.median(dts) == pytest.approx(0.05, abs=0.005)
    assert chunk.odometry[0].stamp - chunk.frames[0].stamp == pytest.approx(0.84, abs=0.01)
    assert chunk.frames[0].pose is None
    poses = [f.pose for f in chunk.frames[1:]]
    assert all(p is not None and p.stamp == f.stamp for p, f in zip(poses, chunk.frames[1:], strict=True))
    for a, b in zip(poses[:-1], poses[1:], strict=True):
        assert a is not None and b is not None
        assert 0.245 <= _travel(a, b) <= 0.26
    m = chunk.mount
    assert (m.x, m.y, m.height) == pytest.approx((0.081, 0.138, 0.85))
    assert abs(m.yaw) < 0.05  # the robot drives toward the image top


def test_channel_order_is_rgb_then_nir(chunk: br.BonirobChunk) -> None:
    root = bonirob_sample_dir()
    bgr = cv2.imread(str(root / br.RGB_DIR / "rgb_00002.png"), cv2.IMREAD_COLOR)
    nir = cv2.imread(str(root / br.NIR_DIR / "nir_00002.png"), cv2.IMREAD_GRAYSCALE)
    img = chunk.frames[2].image
    np.testing.assert_array_equal(img[..., 0], bgr[..., 2])
    np.testing.assert_array_equal(img[..., 2], bgr[..., 0])
    np.testing.assert_array_equal(img[..., 3], nir)


def test_camera_height_override_and_indices() -> None:
    c = br.read_bonirob_chunk(bonirob_sample_dir(), camera_height=0.8, indices=[4, 1])
    assert c.mount.height == 0.8
    assert [f.extras["index"] for f in c.frames] == [4, 1]
    with pytest.raises(DatasetError, match="frame index 9 out of range"):
        br.read_bonirob_chunk(bonirob_sample_dir(), indices=[9])


def test_extrapolation_before_odometry(chunk: br.BonirobChunk) -> None:
    c = br.read_bonirob_chunk(bonirob_sample_dir(), max_extrapolation=1.0, indices=[0])
    p, first = c.frames[0].pose, chunk.odometry[0]
    assert p is not None and p.stamp == c.frames[0].stamp
    dt = p.stamp - first.stamp
    assert _travel(first, p) == pytest.approx(abs(dt) * math.hypot(first.vx, first.vy), rel=1e-6)
    assert br.poses_at(chunk.odometry, [chunk.odometry[-1].stamp + 0.5]) == [None]
    assert br.poses_at([], [1.0]) == [None]


def test_iter_frames_matches_read(chunk: br.BonirobChunk) -> None:
    frames = list(br.iter_bonirob_frames(bonirob_sample_dir()))
    assert [f.stamp for f in frames] == [f.stamp for f in chunk.frames]


@pytest.mark.skipif(not SHARED.is_dir(), reason="shared original sample not available")
def test_shared_original_sample() -> None:
    c = br.read_bonirob_chunk(SHARED, indices=[0, 1, 2])
    assert c.camera == CameraModel(1296, 966, 2150.03686, 2150.03686, 649.2291, 480.680634)
    assert c.frames[1].image.shape == (966, 1296, 4)
    assert c.frames[0].pose is None and c.frames[1].pose is not None


# --------------------------------------------------------------------------- formats
def test_camera_info_round_trip(tmp_path: Path) -> None:
    cam = CameraModel(64, 48, 101.5, 99.25, 31.75, 23.5)
    path = br.write_camera_info_yaml(cam, tmp_path / "c" / "cam.yaml")
    assert br.parse_camera_info_yaml(path) == cam


def test_odom_and_stamps_round_trip(tmp_path: Path) -> None:
    poses = [Pose2D(1462871945.920842737 + 0.05 * i, -302.27 - 0.01 * i, 439.8, -2.34, 0.26, -0.0027, 1e-4)
             for i in range(4)]
    back = br.read_odom_txt(br.write_odom_txt(poses, tmp_path / "odom.txt"))
    for a, b in zip(poses, back, strict=True):
        assert (b.stamp, b.x, b.y, b.yaw, b.vx, b.vy, b.wz) == pytest.approx(
            (a.stamp, a.x, a.y, a.yaw, a.vx, a.vy, a.wz), abs=1e-8)
    stamps = [1462871945.078065135, 1462871946.078049627]
    assert br.read_timestamps_txt(br.write_timestamps_txt(stamps, tmp_path / "t.txt")) == pytest.approx(
        stamps, abs=1e-7)


@pytest.mark.parametrize("yaw", [0.0, -0.0254, 1.2, -3.0])
def test_extrinsics_round_trip(tmp_path: Path, yaw: float) -> None:
    mount = CameraMount(height=0.7, x=0.081, y=-0.2, yaw=yaw)
    path = br.write_extrinsics_yaml({"jai_camera": br.extrinsic_from_mount(mount)}, tmp_path / "e.yaml")
    back = br.mount_from_extrinsic(br.read_extrinsics_yaml(path)["jai_camera"], height=0.7)
    assert (back.x, back.y, back.height) == pytest.approx((mount.x, mount.y, 0.7), abs=1e-6)
    assert math.cos(back.yaw - yaw) == pytest.approx(1.0, abs=1e-9)


def test_rgbn_round_trip(tmp_path: Path) -> None:
    img = np.random.default_rng(0).integers(0, 256, (5, 7, 4), dtype=np.uint8)
    br.write_rgbn(img, tmp_path / "rgb.png", tmp_path / "nir.png")
    np.testing.assert_array_equal(br.read_rgbn(tmp_path / "rgb.png", tmp_path / "nir.png"), img)
    np.testing.assert_array_equal(br.read_rgbn(tmp_path / "rgb.png", None), img[..., :3])


# --------------------------------------------------------------------------- error branches
@pytest.fixture()
def tiny(tmp_path: Path) -> Path:
    """A 3-frame 16x12 copy of the chunk layout."""
    root = tmp_path / "chunk"
    rng = np.random.default_rng(1)
    for i in range(3):
        br.write_rgbn(rng.integers(0, 256, (12, 16, 4), dtype=np.uint8),
                      root / br.RGB_DIR / f"rgb_{i:05d}.png", root / br.NIR_DIR / f"nir_{i:05d}.png")
    br.write_timestamps_txt([10.0, 11.0, 12.0], root / br.TIMESTAMPS_TXT)
    br.write_odom_txt([Pose2D(10.5, 0, 0, 0, 1.0), Pose2D(12.5, 2, 0, 0, 1.0)], root / br.ODOM_TXT)
    br.write_camera_info_yaml(CameraModel(16, 12, 20.0, 20.0, 7.5, 5.5), root / br.CAMERA_YAML)
    (root / br.EXTRINSICS_YAML).parent.mkdir(parents=True)
    shutil.copyfile(bonirob_sample_dir() / br.EXTRINSICS_YAML, root / br.EXTRINSICS_YAML)
    return root


def test_tiny_chunk_reads(tiny: Path) -> None:
    c = br.read_bonirob_chunk(tiny)
    assert [f.pose is None for f in c.frames] == [True, False, False]
    assert c.frames[1].pose.x == pytest.approx(0.5)  # type: ignore[union-attr]


def _yaml_without(path: Path, key: str) -> None:
    path.write_text("\n".join(ln for ln in path.read_text().splitlines() if not ln.startswith(key)))


@pytest.mark.parametrize("edit, match", [
    (lambda r: shutil.rmtree(r / br.RGB_DIR), "no RGB image folder"),
    (lambda r: (r / br.NIR_DIR / "nir_00001.png").unlink(), "nir_00001.png: missing NIR image"),
    (lambda r: (r / br.RGB_DIR / "rgb_00001.png").write_bytes(b"not a png"), "rgb_00001.png: unreadable"),
    (lambda r: br.write_timestamps_txt([1.0, 2.0], r / br.TIMESTAMPS_TXT), "2 stamps for 3 images"),
    (lambda r: (r / br.TIMESTAMPS_TXT).write_text("1.0\nabc\n2.0\n"), r"timestamps.txt:2: bad timestamp"),
    (lambda r: (r / br.ODOM_TXT).write_text("1 2 3\n"), r"odom.txt:1: bad odometry line"),
    (lambda r: (r / br.ODOM_TXT).write_text("2 0 0 0 0 0 0\n1 0 0 0 0 0 0\n"), "not sorted"),
    (lambda r: _yaml_without(r / br.CAMERA_YAML, "image_width"), "jai_camera_rgb.yaml: not a readable"),
    (lambda r: br.write_camera_info_yaml(CameraModel(8, 6, 20.0, 20.0, 3.5, 2.5), r / br.CAMERA_YAML),
     "rgb_00000.png: image is 16x12 but the calibration is 8x6"),
    (lambda r: (r / br.EXTRINSICS_YAML).write_text("kinect: 0 0 0 0 0 0 1\n"), "no 'jai_camera' entry"),
    (lambda r: (r / br.EXTRINSICS_YAML).write_text("jai_camera: 0 0 0 0 0 0 1\n"), "does not look straight down"),
    (lambda r: (r / br.EXTRINSICS_YAML).write_text("jai_camera: 0 0 0\n"), "needs 7 finite values"),
])
def test_chunk_errors(tiny: Path, edit, match: str) -> None:  # type: ignore[no-untyped-def]
    edit(tiny)
    with pytest.raises(DatasetError, match=match):
        br.read_bonirob_chunk(tiny)


def test_camera_yaml_errors(tmp_path: Path) -> None:
    path = br.write_camera_info_yaml(CameraModel(16, 12, 20.0, 20.0, 7.5, 5.5), tmp_path / "c.yaml")
    path.write_text(path.read_text().replace("data: [0.0, 0.0, 0.0, 0.0, 0.0]", "data: [0.1, 0.0, 0.0, 0.0, 0.0]"))
    with pytest.raises(DatasetError, match="distortion"):
        br.parse_camera_info_yaml(path)
    path.write_text("image_width: 4\nimage_height: 3\ncamera_matrix: {data: [1, 0, 0]}\n")
    with pytest.raises(DatasetError, match="camera_matrix needs 9 values"):
        br.parse_camera_info_yaml(path)
    path.write_text("image_width: 4\nimage_height: 3\ncamera_matrix: {data: [-1, 0, 0, 0, 1, 0, 0, 0, 1]}\n")
    with pytest.raises(DatasetError, match="fx, fy > 0"):
        br.parse_camera_info_yaml(path)
    with pytest.raises(DatasetError, match="missing.yaml"):
        br.parse_camera_info_yaml(tmp_path / "missing.yaml")


def test_write_rgbn_rejects_bad_images(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="must be"):
        br.write_rgbn(np.zeros((4, 4), np.uint8), tmp_path / "a.png", None)
    with pytest.raises(InputError, match="no NIR channel"):
        br.write_rgbn(np.zeros((4, 4, 3), np.uint8), tmp_path / "a.png", tmp_path / "n.png")
    with pytest.raises(InputError, match="quaternion is zero"):
        br.mount_from_extrinsic((0, 0, 0, 0, 0, 0, 0))
