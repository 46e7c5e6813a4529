"""Helpers of the ROS tests (not a test module): the node process helper lives in the package."""
from __future__ import annotations

from cropweed_ros.ros.launcher import NodeProcess

__all__ = ["NodeProcess"]
