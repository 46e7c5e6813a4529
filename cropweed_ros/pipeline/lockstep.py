"""Lockstep: frames and odometry fed to a pipeline in stamp order, every frame, none dropped.

One rule for every front end: a frame at stamp ``t`` is processed once the odometry fed has
reached ``t`` (:func:`odometry_ready`), or the odometry has ended. ``cropweed process``, ``demo``,
``evaluate`` and ``fieldtest`` run :func:`lockstep` over recorded odometry; the node in
``lockstep`` policy waits on the same rule for the odometry still on its way.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import TYPE_CHECKING, Any, TypeVar, overload

from ..types import Frame, Pose2D

if TYPE_CHECKING:
    from .pipeline import FrameResult, Pipeline

__all__ = ["odometry_ready", "OdometryFeed", "lockstep"]

_T = TypeVar("_T")


def odometry_ready(latest_odometry: float, stamp: float) -> bool:
    """Whether a frame at ``stamp`` may be processed: the odometry (latest stamp fed or received)
    has reached it, so the pose at ``stamp`` is an interpolation, not a guess."""
    return latest_odometry >= stamp


class OdometryFeed:
    """Feeds a pipeline recorded odometry (in stamp order) up to the first pose at/after a stamp."""

    def __init__(self, odometry: Sequence[Pose2D], pipe: Pipeline) -> None:
        self.odometry, self.pipe, self.fed = odometry, pipe, 0

    @property
    def latest(self) -> float:
        """The stamp of the last pose fed (-inf before the first)."""
        return self.odometry[self.fed - 1].stamp if self.fed else -float("inf")

    def upto(self, stamp: float) -> None:
        while self.fed < len(self.odometry) and not odometry_ready(self.latest, stamp):
            self.pipe.add_odometry(self.odometry[self.fed])
            self.fed += 1


@overload
def lockstep(items: Iterable[Frame], odometry: Sequence[Pose2D], pipe: Pipeline
             ) -> Iterator[tuple[Frame, FrameResult]]: ...


@overload
def lockstep(items: Iterable[_T], odometry: Sequence[Pose2D], pipe: Pipeline, frame_of: Callable[[_T], Frame]
             ) -> Iterator[tuple[_T, FrameResult]]: ...


def lockstep(items: Iterable[Any], odometry: Sequence[Pose2D], pipe: Pipeline,
             frame_of: Callable[[Any], Frame] | None = None) -> Iterator[tuple[Any, FrameResult]]:
    """Each item's frame (``frame_of(item)``, or the item itself) processed after the odometry up to
    its stamp, without its own pose or labels (the pipeline looks the pose up, as in the node);
    yields (item, result). No latency check: every frame counts."""
    feed = OdometryFeed(odometry, pipe)
    for item in items:
        frame = frame_of(item) if frame_of is not None else item
        assert isinstance(frame, Frame)
        feed.upto(frame.stamp)
        yield item, pipe.process(dataclasses.replace(frame, pose=None, labels=None))
