#!/usr/bin/env python3
"""Make the shipped half-resolution BoniRob sample (cropweed_ros/samples/bonirob/).

Usage: python scripts/make_bonirob_sample.py SOURCE_CHUNK [--out DIR] [--scale 0.5]

SOURCE_CHUNK is an unpacked raw-data chunk (e.g. the six-frame PRBonn/pybonirob fixture). Images
are resized with INTER_AREA, the camera_info YAMLs rescaled with CameraModel.scaled, and odometry,
timestamps, GPS and extrinsics copied unchanged.
"""
from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import cv2

from cropweed_ros.data.bonirob import (
    CAMERA_YAML,
    EXTRINSICS_YAML,
    NIR_DIR,
    ODOM_TXT,
    RGB_DIR,
    TIMESTAMPS_TXT,
    parse_camera_info_yaml,
    write_camera_info_yaml,
)

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "cropweed_ros" / "samples" / "bonirob"
COPIED = (TIMESTAMPS_TXT, ODOM_TXT, EXTRINSICS_YAML, "gps/leica/gps.txt", "gps/ublox/gps.txt")
NIR_YAML = "calibration/jai/jai_camera_nir.yaml"

README = """# BoniRob sample (half resolution): six real field frames, Sugar Beets 2016

Real RGB+NIR images recorded by a BOSCH BoniRob on a sugar-beet field near Bonn (10 May 2016),
in the on-disk layout of one unpacked raw-data chunk of the public "Sugar Beets 2016" dataset:
N. Chebrolu, P. Lottes, A. Schaefer, W. Winterhalter, W. Burgard, C. Stachniss, "Agricultural
robot dataset for plant classification, localization and mapping on sugar beet fields",
IJRR 36(10), 2017. The dataset is published under CC BY-SA 4.0, and so is this derived sample.
The six frames come from the test fixtures of the public PRBonn/pybonirob repository.

Processing (scripts/make_bonirob_sample.py): RGB and NIR PNGs resized from {sw}x{sh} to {dw}x{dh}
with OpenCV INTER_AREA; calibration/jai/*.yaml intrinsics rescaled consistently
(f' = f * s, c' = (c + 0.5) * s - 0.5); odometry/odom.txt, camera/jai/timestamp/timestamps.txt,
gps/ and calibration/extrinsics/extrinsics.yaml copied unchanged. Kinect and Velodyne
calibration files were left out. There are no label masks.

    camera/jai/rgb/rgb_%05d.png          {dw}x{dh}, 3 channels (OpenCV reads BGR)
    camera/jai/nir/nir_%05d.png          {dw}x{dh}, 1 channel (near infra-red)
    camera/jai/timestamp/timestamps.txt  one UNIX time [s] per frame
    odometry/odom.txt                    t vx vy wz x y heading, ~20 Hz (starts ~0.84 s after frame 0)
    calibration/jai/jai_camera_rgb.yaml  ROS camera_info YAML (fx=fy={fx:.3f}, cx={cx:.3f}, cy={cy:.3f})
    calibration/extrinsics/extrinsics.yaml  base -> sensor: x y z qx qy qz qw

The camera height is not in the files; cropweed_ros assumes 0.85 m (about {res:.2f} mm/px here).
Read it with ``cropweed_ros.data.read_bonirob_chunk(cropweed_ros.data.bonirob_sample_dir())``.
"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, help="unpacked raw-data chunk")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--scale", type=float, default=0.5)
    args = parser.parse_args(argv)
    src, out = args.source, args.out
    if out.exists():
        shutil.rmtree(out)
    cam = parse_camera_info_yaml(src / CAMERA_YAML)
    dw, dh = round(cam.width * args.scale), round(cam.height * args.scale)
    for folder, flags in ((RGB_DIR, cv2.IMREAD_COLOR), (NIR_DIR, cv2.IMREAD_GRAYSCALE)):
        for path in sorted((src / folder).glob("*.png")):
            img = cv2.imread(str(path), flags)
            if img is None:
                raise SystemExit(f"{path}: unreadable image")
            small = cv2.resize(img, (dw, dh), interpolation=cv2.INTER_AREA)
            (out / folder).mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(out / folder / path.name), small, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    small_cam = cam.scaled(dw, dh)
    write_camera_info_yaml(small_cam, out / CAMERA_YAML, camera_name="driver_rgb")
    if (src / NIR_YAML).is_file():
        nir_cam = parse_camera_info_yaml(src / NIR_YAML)
        write_camera_info_yaml(nir_cam.scaled(dw, dh), out / NIR_YAML, camera_name="driver_nir")
    for rel in COPIED:
        if (src / rel).is_file():
            (out / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src / rel, out / rel)
    (out / "README.md").write_text(README.format(
        sw=cam.width, sh=cam.height, dw=dw, dh=dh, fx=small_cam.fx, cx=small_cam.cx, cy=small_cam.cy,
        res=small_cam.ground_resolution(0.85) * 1e3))
    total = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    print(f"wrote {out} ({total / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
