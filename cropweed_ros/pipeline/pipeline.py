"""The ROS-free per-frame pipeline that the node and offline processing both run.

    Frame -> resize to the model's ground resolution (area, resize_area) -> encode once
      -> history buffer (S-1 keyframe codes) -> segment -> labels at camera size (argmax of
         bilinearly upsampled probabilities)
      -> weed components -> odom frame -> tracker (stable ids) -> FrameResult

Odometry enters through :meth:`Pipeline.add_odometry` (or as ``Frame.pose``); discontinuities in it,
a camera that changes size and frame stamps that go backwards reset the history and the tracker.
Frames without a pose, or older than ``max_latency_s`` when ``now`` is given, still get a mask but
no targets: a target must be placed in the odometry frame and acted upon in time.
"""
from __future__ import annotations

import dataclasses
import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConfigError, CropweedError, InputError
from ..imageops import labels_from_probs, resize_area
from ..types import CameraModel, CameraMount, Frame, Pose2D
from .history import HistoryBuffer
from .odometry import OdometryBuffer, OdomEvent
from .targets import TargetConfig, WeedDetection, WeedTarget, extract_targets
from .tracker import TargetTracker

if TYPE_CHECKING:  # the model layer (torch) is needed once a runner exists, not to import this
    from ..model.inference import ModelRunner

__all__ = ["PipelineConfig", "FrameWarning", "FrameNote", "FrameResult", "Counters", "Pipeline"]


@dataclass(frozen=True)
class PipelineConfig:
    """Every pipeline setting, with its default (one place). Loadable with ``config.from_dict``."""

    mount: CameraMount = field(default_factory=CameraMount)
    overlap_margin: float = 0.0
    min_weed_area_m2: float = 5e-5
    safety_distance_m: float = 0.02
    withhold_near_crop: bool = True
    max_latency_s: float = 0.5
    assoc_radius_m: float = 0.03
    track_max_age_s: float = 5.0
    odom_max_age_s: float = 5.0
    odom_max_gap_s: float = 0.25
    odom_max_jump_m: float = 0.25
    odom_extrapolation_s: float = 0.05

    def __post_init__(self) -> None:
        if not 0.0 <= self.overlap_margin < 1.0:
            raise ConfigError(f"overlap_margin must be in [0, 1), got {self.overlap_margin}")
        for name in ("min_weed_area_m2", "safety_distance_m", "max_latency_s", "assoc_radius_m",
                     "track_max_age_s", "odom_max_age_s", "odom_max_gap_s", "odom_max_jump_m",
                     "odom_extrapolation_s"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise ConfigError(f"{name} must be finite and >= 0, got {val}")

    @property
    def targets(self) -> TargetConfig:
        return TargetConfig(self.min_weed_area_m2, self.safety_distance_m,
                            max(TargetConfig.crop_search_m, self.safety_distance_m))


class FrameWarning(str, enum.Enum):
    """Why a frame got a mask but no targets (the value is the node's diagnostics key)."""

    NO_POSE = "no_pose"  # no odometry pose at the frame's stamp
    STALE = "stale"      # older than max_latency_s when processed


@dataclass(frozen=True)
class FrameNote:
    """One warning about a frame: its kind and a message for people (stamp, age)."""

    kind: FrameWarning
    message: str

    def __str__(self) -> str:
        return self.message


@dataclass(frozen=True)
class FrameResult:
    """What the pipeline makes of one frame. ``labels`` at camera size, ``probs`` at model size."""

    stamp: float
    labels: np.ndarray
    probs: np.ndarray
    targets: tuple[WeedTarget, ...]
    withheld: int
    keyframe: bool
    history_fill: int
    model_ms: float
    total_ms: float
    input_size: tuple[int, int]
    pose: Pose2D | None = None
    warnings: tuple[FrameNote, ...] = ()
    #: near-crop targets left out of ``targets`` (withhold_near_crop), marked ``withheld``: reported,
    #: never to be treated
    withheld_targets: tuple[WeedTarget, ...] = ()


@dataclass
class Counters:
    """Running statistics shared by both front ends (the node's diagnostics, the process report)."""

    frames: int = 0
    keyframes: int = 0
    frames_without_pose: int = 0
    stale_frames: int = 0
    detections: int = 0
    targets_published: int = 0
    withheld: int = 0
    model_ms_sum: float = 0.0
    total_ms_sum: float = 0.0
    max_total_ms: float = 0.0
    resets: dict[str, int] = field(default_factory=dict)
    errors: dict[str, int] = field(default_factory=dict)

    def count_reset(self, reason: str) -> None:
        self.resets[reason] = self.resets.get(reason, 0) + 1

    def count_error(self, kind: str) -> None:
        self.errors[kind] = self.errors.get(kind, 0) + 1

    @property
    def mean_model_ms(self) -> float:
        return self.model_ms_sum / self.frames if self.frames else 0.0

    @property
    def mean_total_ms(self) -> float:
        return self.total_ms_sum / self.frames if self.frames else 0.0

    def as_dict(self) -> dict[str, Any]:
        """Flat snapshot (str -> number) for diagnostics key/values and JSON reports."""
        out: dict[str, Any] = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                               if f.name not in ("resets", "errors", "model_ms_sum", "total_ms_sum")}
        out["mean_model_ms"] = round(self.mean_model_ms, 3)
        out["mean_total_ms"] = round(self.mean_total_ms, 3)
        out["max_total_ms"] = round(self.max_total_ms, 3)
        out.update({f"resets.{k}": v for k, v in sorted(self.resets.items())})
        out.update({f"errors.{k}": v for k, v in sorted(self.errors.items())})
        return out


class Pipeline:
    """Per-frame pipeline around a :class:`ModelRunner`. Not thread-safe: one caller at a time."""

    def __init__(self, runner: ModelRunner, cfg: PipelineConfig | None = None) -> None:
        self.runner = runner
        self.cfg = cfg or PipelineConfig()
        self.history = HistoryBuffer(runner.seq_len, self.cfg.mount, self.cfg.overlap_margin)
        self.tracker = TargetTracker(self.cfg.assoc_radius_m, self.cfg.track_max_age_s)
        self.odometry = OdometryBuffer(self.cfg.odom_max_age_s, self.cfg.odom_max_gap_s,
                                       self.cfg.odom_max_jump_m, self.cfg.odom_extrapolation_s)
        self.counters = Counters()
        self._camera: CameraModel | None = None
        self._input_size: tuple[int, int] | None = None
        self._last_stamp = -math.inf

    def reset(self, reason: str) -> None:
        """Forget the history and the tracks (not the odometry), counting ``reason``."""
        self.history.reset(reason)
        self.tracker.reset()
        self.counters.count_reset(reason)

    def add_odometry(self, pose: Pose2D) -> OdomEvent | None:
        """Feed one odometry pose (in stamp order); a discontinuity resets history and tracks."""
        try:
            event = self.odometry.add(pose)
        except CropweedError as err:
            self.counters.count_error(type(err).__name__)
            raise
        if event is not None:
            self.reset(f"odom_{event.kind}")
        return event

    def input_size_for(self, camera: CameraModel) -> tuple[int, int]:
        """Model input size (w, h) for ``camera`` at the configured mounting height."""
        from ..model.inference import model_input_size
        return model_input_size(camera, self.cfg.mount.height, self.runner.meta)

    def _check(self, frame: Frame) -> None:
        c = frame.image.shape[2]
        need = self.runner.channels
        if c != need:
            names = ", ".join(self.runner.meta.channels)
            raise InputError(f"frame at {frame.stamp:.6f} s has {c} channels but the model takes {need} "
                             f"({names}); feed {'the NIR channel as well' if c < need else 'only those'}")
        if frame.camera != self._camera:
            if self._camera is not None:
                self.reset("camera_changed")
            self._input_size = self.input_size_for(frame.camera)
            self._camera = frame.camera
        if frame.stamp < self._last_stamp:
            self.reset("time_backwards")

    def _targets(self, labels: np.ndarray, probs: np.ndarray, frame: Frame, pose: Pose2D) -> list[WeedDetection]:
        """Weed detections from the model-resolution argmax mask, 10-100x cheaper to search than
        the camera-resolution one (19 ms -> <1 ms per 1296x966 frame); that one upsamples the
        probabilities, so its weed edges may differ from the targets' by up to a model pixel.
        Centroids are given back in camera pixels."""
        cam = frame.camera
        h, w = labels.shape
        if (w, h) == (cam.width, cam.height):
            return extract_targets(labels, probs, frame, self.cfg.mount, self.cfg.targets, pose=pose)
        dets = extract_targets(labels, probs, frame, self.cfg.mount, self.cfg.targets, pose=pose,
                               camera=cam.scaled(w, h))
        sx, sy = cam.width / w, cam.height / h
        return [dataclasses.replace(d, u=(d.u + 0.5) * sx - 0.5, v=(d.v + 0.5) * sy - 0.5) for d in dets]

    def process(self, frame: Frame, now: float | None = None,
                before_pose: Callable[[], None] | None = None) -> FrameResult:
        """Run one frame; ``now`` (same clock as stamps) enables the latency check.

        ``before_pose``: called once before the frame's pose is looked up in the odometry buffer (to
        feed it the odometry received so far). The model needs no pose to segment, so it runs first
        and odometry that arrives while it runs still counts for this frame: the node then waits for
        the odometry after the image stamp during the model's compute instead of before it."""
        try:
            return self._process(frame, now, before_pose)
        except CropweedError as err:
            self.counters.count_error(type(err).__name__)
            raise

    def _process(self, frame: Frame, now: float | None, before_pose: Callable[[], None] | None) -> FrameResult:
        t0 = time.perf_counter()
        self._check(frame)
        assert self._input_size is not None
        cam = frame.camera
        w, h = self._input_size
        image = frame.image
        if (w, h) != (cam.width, cam.height):
            image = resize_area(image, w, h)

        def lookup() -> Pose2D | None:
            if before_pose is not None:
                before_pose()
            return frame.pose if frame.pose is not None else self.odometry.at(frame.stamp)
        past = self.history.past_codes()
        t1 = time.perf_counter()
        step = self.runner.step(image, past)
        model_ms = (time.perf_counter() - t1) * 1e3
        pose = lookup()
        if past and len(self.history) == 0:
            # the odometry that came in meanwhile reset the history (a jump, a gap): segment the
            # frame again without it, as if that odometry had come before the model ran
            past = self.history.past_codes()
            t1 = time.perf_counter()
            step = self.runner.step(image, past)
            model_ms = (time.perf_counter() - t1) * 1e3
        keyframe = self.history.offer(pose, step.code, cam)
        model_labels = step.labels  # the argmax at the model's resolution: the targets' mask
        labels = (model_labels if model_labels.shape == (cam.height, cam.width)
                  else labels_from_probs(step.probs, cam.width, cam.height))

        warnings: list[FrameNote] = []
        targets: tuple[WeedTarget, ...] = ()
        held: tuple[WeedTarget, ...] = ()
        withheld = 0
        c = self.counters
        if pose is None:
            warnings.append(FrameNote(FrameWarning.NO_POSE,
                                      f"no odometry pose at {frame.stamp:.6f} s: mask only, no targets"))
            c.frames_without_pose += 1
        elif now is not None and now - frame.stamp > self.cfg.max_latency_s:
            warnings.append(FrameNote(FrameWarning.STALE, f"frame is {now - frame.stamp:.3f} s old (max_latency_s "
                                                          f"{self.cfg.max_latency_s}): mask only, no targets"))
            c.stale_frames += 1
        else:
            dets = self._targets(model_labels, step.probs, frame, pose)
            tracked = self.tracker.update(dets, frame.stamp)
            withheld = sum(t.near_crop for t in tracked)
            if self.cfg.withhold_near_crop:
                held = tuple(dataclasses.replace(t, withheld=True) for t in tracked if t.near_crop)
                tracked = [t for t in tracked if not t.near_crop]
            targets = tuple(tracked)
            c.detections += len(dets)
            c.withheld += withheld
            c.targets_published += len(targets)
        self._last_stamp = frame.stamp
        total_ms = (time.perf_counter() - t0) * 1e3
        c.frames += 1
        c.keyframes += int(keyframe)
        c.model_ms_sum += model_ms
        c.total_ms_sum += total_ms
        c.max_total_ms = max(c.max_total_ms, total_ms)
        return FrameResult(stamp=frame.stamp, labels=labels, probs=step.probs, targets=targets,
                           withheld=withheld, keyframe=keyframe, history_fill=len(past),
                           model_ms=model_ms, total_ms=total_ms, input_size=(w, h), pose=pose,
                           warnings=tuple(warnings), withheld_targets=held)
