"""Helpers of the ROS tests (not a test module): frames, messages, waiting on conditions."""
from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from cropweed_ros.types import CameraModel, Pose2D

#: a 64x48 camera that sees the ground at the tiny model's 4 mm/px from 0.85 m
CAMERA = CameraModel(64, 48, 212.5, 212.5, 31.5, 23.5)


def frames(n: int, seed: int = 0) -> list[np.ndarray]:
    """``n`` random RGBN images of CAMERA's size."""
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (CAMERA.height, CAMERA.width, 4), dtype=np.uint8) for _ in range(n)]


def pose(t: float, speed: float = 0.5) -> Pose2D:
    return Pose2D(t, speed * t, 0.0, 0.0, speed, 0.0, 0.0)


def wait_for(cond: Callable[[], bool], timeout: float = 10.0, what: str = "condition") -> None:
    """Poll ``cond`` until true; AssertionError after ``timeout`` seconds."""
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.005)


class Spinner:
    """Spin ``node`` in a background thread of its own executor until :meth:`stop`."""

    def __init__(self, node: object, context: object) -> None:
        import threading

        from rclpy.executors import SingleThreadedExecutor
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def stop(self) -> None:
        self.executor.shutdown()
        self.thread.join(5.0)


def last_status(diags: list, suffix: str = "segmentation") -> dict[str, str]:
    """The values of the newest ``... : <suffix>`` status among received DiagnosticArrays ({} if none)."""
    from cropweed_ros import codec
    for msg in reversed(diags):
        for rep in codec.parse_diagnostic_array(msg):
            if rep.name.endswith(suffix):
                return dict(rep.values)
    return {}
