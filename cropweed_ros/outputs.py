"""The segmenter's outputs: the messages made of one :class:`~cropweed_ros.pipeline.FrameResult`.

One builder for both front ends: the node publishes these messages' CDR bytes under ``~/``,
``cropweed process`` writes the same bytes to a bag under ``--namespace``. Every message carries
the input image's own stamp, to the nanosecond.
"""
from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from . import codec

if TYPE_CHECKING:
    from .pipeline import FrameResult

__all__ = ["OUTPUT_TOPICS", "output_messages"]

#: output key -> topic name under the node's namespace, in publishing order
OUTPUT_TOPICS: dict[str, str] = {"labels": "label_mask", "overlay": "overlay", "targets": "weed_targets",
                                 "markers": "markers", "target_data": "targets"}


def output_messages(result: FrameResult, image: np.ndarray, ns: int, frame_id: str, odom_frame: str = "odom",
                    *, overlay: bool = False) -> Iterator[tuple[str, Any]]:
    """(key of :data:`OUTPUT_TOPICS`, rosbags message) for one frame, the mask first: label mask
    (mono8, the image's ``frame_id``), the overlay of ``image`` when ``overlay`` (rgb8), the weed
    targets (PoseArray), the RViz markers and the target data (PointCloud2, withheld ones last), all
    three in ``odom_frame``. Built one at a time, so the mask can go out before the rest is built."""
    yield "labels", codec.mono_msg(result.labels, ns, frame_id)
    if overlay:
        from .pipeline.overlay import make_overlay
        yield "overlay", codec.image_msg(make_overlay(image, result.labels, result.targets), "rgb8", ns, frame_id)
    yield "targets", codec.pose_array_msg(result.targets, ns, odom_frame)
    yield "markers", codec.marker_array_msg(result.targets, ns, odom_frame)
    yield "target_data", codec.targets_msg(result.targets + result.withheld_targets, ns, odom_frame)
