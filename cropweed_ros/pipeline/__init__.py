"""pipeline layer: the ROS-free per-frame pipeline (history, targets, tracker) shared by node and bags."""
from __future__ import annotations

from .history import Footprint, HistoryBuffer
from .lockstep import OdometryFeed, lockstep, odometry_ready
from .odometry import OdometryBuffer, OdomEvent
from .overlay import make_overlay
from .pipeline import Counters, FrameNote, FrameResult, FrameWarning, Pipeline, PipelineConfig
from .targets import TargetConfig, WeedDetection, WeedTarget, extract_targets
from .tracker import TargetTracker

__all__ = ["Footprint", "HistoryBuffer", "OdomEvent", "OdometryBuffer", "make_overlay", "Counters",
           "FrameResult", "Pipeline", "PipelineConfig", "TargetConfig", "WeedDetection", "WeedTarget",
           "extract_targets", "TargetTracker", "FrameNote", "FrameWarning", "OdometryFeed", "lockstep", "odometry_ready"]
