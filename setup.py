"""Packaging for pip and colcon (ament_python)."""
from __future__ import annotations

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "cropweed_ros"

ROS_WHEELS = [
    "ros-jazzy-rclpy[fastrtps]",
    "ros-jazzy-std-msgs",
    "ros-jazzy-sensor-msgs",
    "ros-jazzy-nav-msgs",
    "ros-jazzy-geometry-msgs",
    "ros-jazzy-visualization-msgs",
    "ros-jazzy-diagnostic-msgs",
    "ros-jazzy-ament-index-python",
    "ros-jazzy-rosgraph-msgs",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    description="Crop/weed segmentation with a sequential FCN for RGB+NIR field robots (ROS 2 Jazzy)",
    license="BSD-3-Clause",
    python_requires=">=3.10",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    package_data={PACKAGE: ["py.typed", "samples/*/*.md", "samples/*/*/*", "samples/*/*/*/*",
                            "samples/*/*/*/*/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*")),
        (f"share/{PACKAGE}/models", glob("models/*")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    ],
    install_requires=[
        "numpy>=1.24",
        "torch>=2.2,<3",
        "opencv-python-headless>=4.8",
        "pyyaml>=6",
        "tqdm>=4.60",
        "rosbags>=0.10",
        "mcap>=1.1",
    ],
    extras_require={
        "ros": ROS_WHEELS,
        "train": ["matplotlib>=3.7"],
        "test": ["pytest>=7", "ruff>=0.5", "mypy>=1.8", "matplotlib>=3.7", "colcon-core",
                 "colcon-ros", "colcon-python-setup-py", "colcon-package-selection"],
    },
    entry_points={
        "console_scripts": [
            "cropweed = cropweed_ros.cli:main",
            "segmenter = cropweed_ros.ros.entry:segmenter_main",
            "stamper = cropweed_ros.ros.stamper:main",
        ],
    },
    zip_safe=False,
)
