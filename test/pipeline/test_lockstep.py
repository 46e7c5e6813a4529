"""The lockstep rule: odometry fed up to the first pose at/after each frame's stamp."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from pipeline_helpers import make_frame

from cropweed_ros.pipeline.lockstep import OdometryFeed, lockstep, odometry_ready
from cropweed_ros.types import Frame, Pose2D


@dataclass
class _Recorder:
    """Stands in for a Pipeline: records what it was fed, in order."""

    log: list[tuple[str, float]] = field(default_factory=list)

    def add_odometry(self, pose: Pose2D) -> None:
        self.log.append(("odom", pose.stamp))

    def process(self, frame: Frame) -> str:
        assert frame.pose is None and frame.labels is None
        self.log.append(("frame", frame.stamp))
        return f"result {frame.stamp}"


def test_odometry_ready_is_reached_at_the_stamp() -> None:
    assert not odometry_ready(-math.inf, 0.0)
    assert not odometry_ready(0.99, 1.0)
    assert odometry_ready(1.0, 1.0) and odometry_ready(1.2, 1.0)


def test_lockstep_feeds_up_to_the_first_pose_at_or_after_each_frame() -> None:
    poses = [Pose2D(t, 0.0, 0.0, 0.0) for t in (0.0, 0.5, 1.0, 1.5, 2.0)]
    frames = [make_frame(i, t, Pose2D(t, 9.0, 9.0, 0.0)) for i, t in enumerate((0.2, 1.0, 3.0))]
    rec = _Recorder()
    out = list(lockstep(frames, poses, rec))  # type: ignore[arg-type]
    assert [f.stamp for f, _ in out] == [0.2, 1.0, 3.0] and out[0][1] == "result 0.2"
    assert rec.log == [("odom", 0.0), ("odom", 0.5), ("frame", 0.2), ("odom", 1.0), ("frame", 1.0),
                       ("odom", 1.5), ("odom", 2.0), ("frame", 3.0)]


def test_lockstep_takes_any_item_with_a_frame() -> None:
    frames = {"a": make_frame(0, 0.5, None), "b": make_frame(1, 1.5, None)}
    rec = _Recorder()
    feed = OdometryFeed([Pose2D(1.0, 0.0, 0.0, 0.0)], rec)  # type: ignore[arg-type]
    assert feed.latest == -math.inf
    items = list(lockstep(["a", "b"], [Pose2D(1.0, 0.0, 0.0, 0.0)], rec, frames.__getitem__))  # type: ignore[arg-type]
    assert [k for k, _ in items] == ["a", "b"]
    assert rec.log == [("odom", 1.0), ("frame", 0.5), ("frame", 1.5)]
