"""The rclpy bridge: codec messages as rclpy messages, and the codec's parsers on rclpy messages.

The codec's own round trips and rejections run without rclpy (test/test_codec.py)."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("sensor_msgs")

from rclpy.serialization import serialize_message  # noqa: E402

from cropweed_ros import codec  # noqa: E402
from cropweed_ros.codec import DiagnosticReport  # noqa: E402
from cropweed_ros.ros.convert import RCLPY_TYPES, to_rclpy  # noqa: E402
from cropweed_ros.types import CameraModel, Pose2D, WeedTarget  # noqa: E402

RGBN = np.random.default_rng(0).integers(0, 256, (6, 8, 4), dtype=np.uint8)
NS = 12_500_000_001
CAM = CameraModel(8, 6, 5.0, 5.0, 3.5, 2.5)
TARGETS = [WeedTarget(3, 1.0, 2.0, 2.0 ** -13, 0.875, True, NS / codec.NS, 2, withheld=True)]


@pytest.mark.parametrize("build", [
    lambda: codec.rgbn_msg(RGBN, NS, "cam", "bgra8"), lambda: codec.camera_info_msg(CAM, NS, "cam"),
    lambda: codec.odometry_msg(Pose2D(1.5, 1.0, 2.0, 0.5)), lambda: codec.pose_array_msg(TARGETS, NS),
    lambda: codec.marker_array_msg(TARGETS, NS), lambda: codec.targets_msg(TARGETS, NS),
    lambda: codec.diagnostic_array_msg([DiagnosticReport("seg", 1, "warn", "hw", (("a", "1"),))], NS),
])
def test_to_rclpy_gives_the_rclpy_type(build) -> None:  # type: ignore[no-untyped-def]
    msg = build()
    ros = to_rclpy(msg)
    assert isinstance(ros, RCLPY_TYPES[msg.__msgtype__])
    assert len(serialize_message(ros)) == len(codec.serialize(msg))  # the same layout (padding bytes aside)


def test_the_codec_parses_rclpy_messages() -> None:
    np.testing.assert_array_equal(codec.parse_rgbn(to_rclpy(codec.rgbn_msg(RGBN, NS, "cam", "bgra8"))), RGBN)
    assert codec.parse_camera_info(to_rclpy(codec.camera_info_msg(CAM, NS, "cam"))) == CAM
    assert codec.parse_odometry(to_rclpy(codec.odometry_msg(Pose2D(1.5, 1.0, 2.0, 0.0)))) == Pose2D(1.5, 1.0, 2.0, 0.0)
    assert codec.parse_targets(to_rclpy(codec.targets_msg(TARGETS, NS))) == TARGETS
    rep = DiagnosticReport("seg", 1, "warn", "hw", (("a", "1"),))
    assert codec.parse_diagnostic_array(to_rclpy(codec.diagnostic_array_msg([rep], NS))) == [rep]
