"""Stable weed ids across overlapping frames: greedy nearest-neighbour association in ``odom``.

Consecutive images overlap, so a weed is detected several times. Detections are matched to the
existing tracks by distance in the odometry frame (greedy, closest pairs first, within
``assoc_radius_m``); a matched track averages the positions, an unmatched detection starts a new
track. Tracks not seen for ``max_age_s`` are dropped, and at most ``max_tracks`` are kept.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from ..errors import InputError
from ..types import WeedTarget
from .targets import WeedDetection

__all__ = ["TargetTracker"]


def _absorb(t: WeedTarget, d: WeedDetection) -> WeedTarget:
    """The track ``t`` seen again as ``d``: running means of position, area and confidence; its
    stamp is the latest sighting's."""
    hits = t.hits + 1
    k = 1.0 / hits
    return dataclasses.replace(
        t, hits=hits, x=t.x + k * (d.x - t.x), y=t.y + k * (d.y - t.y),
        area_m2=t.area_m2 + k * (d.area_m2 - t.area_m2), confidence=t.confidence + k * (d.confidence - t.confidence),
        near_crop=t.near_crop or d.near_crop, stamp=max(t.stamp, d.stamp))


class TargetTracker:
    """Associates per-frame detections with weed tracks; see the module docstring."""

    def __init__(self, assoc_radius_m: float = 0.03, max_age_s: float = 5.0, max_tracks: int = 10000) -> None:
        if not (math.isfinite(assoc_radius_m) and assoc_radius_m >= 0):
            raise InputError(f"TargetTracker: assoc_radius_m must be finite and >= 0, got {assoc_radius_m}")
        if not (math.isfinite(max_age_s) and max_age_s >= 0):
            raise InputError(f"TargetTracker: max_age_s must be finite and >= 0, got {max_age_s}")
        if max_tracks < 1:
            raise InputError(f"TargetTracker: max_tracks must be >= 1, got {max_tracks}")
        self.assoc_radius_m = float(assoc_radius_m)
        self.max_age_s = float(max_age_s)
        self.max_tracks = int(max_tracks)
        self._tracks: dict[int, WeedTarget] = {}  # by id, stamped with the latest sighting
        self._next_id = 1
        self._latest = -math.inf

    def __len__(self) -> int:
        return len(self._tracks)

    @property
    def total_tracks(self) -> int:
        """Number of distinct weeds seen since the last reset (ids handed out)."""
        return self._next_id - 1

    def reset(self) -> None:
        """Forget every track (odometry discontinuity); ids keep increasing, never reused."""
        self._tracks.clear()
        self._latest = -math.inf

    def update(self, detections: Sequence[WeedDetection], stamp: float) -> list[WeedTarget]:
        """Associate one frame's detections; returns one target per detection, in input order."""
        self._latest = max(self._latest, stamp)
        self._drop_stale()
        tracks = list(self._tracks.values())
        assigned: list[WeedTarget | None] = [None] * len(detections)
        if tracks and detections:
            dx = np.array([d.x for d in detections])[:, None] - np.array([t.x for t in tracks])[None, :]
            dy = np.array([d.y for d in detections])[:, None] - np.array([t.y for t in tracks])[None, :]
            dist = np.hypot(dx, dy)
            pairs = np.argwhere(dist <= self.assoc_radius_m)
            order = np.argsort(dist[pairs[:, 0], pairs[:, 1]], kind="stable")
            used_t: set[int] = set()
            for di, ti in pairs[order]:
                if assigned[di] is None and ti not in used_t:
                    assigned[di] = tracks[ti]
                    used_t.add(int(ti))
        out: list[WeedTarget] = []
        for d, tr in zip(detections, assigned, strict=True):
            if tr is None:
                tr = WeedTarget(self._next_id, d.x, d.y, d.area_m2, d.confidence, d.near_crop, d.stamp, 1)
                self._next_id += 1
            else:
                tr = _absorb(tr, d)
            self._tracks[tr.id] = tr
            out.append(dataclasses.replace(tr, stamp=d.stamp, u=d.u, v=d.v))
        self._bound()
        return out

    def _drop_stale(self) -> None:
        horizon = self._latest - self.max_age_s
        for tid in [tid for tid, t in self._tracks.items() if t.stamp < horizon]:
            del self._tracks[tid]

    def _bound(self) -> None:
        extra = len(self._tracks) - self.max_tracks
        if extra > 0:
            oldest = sorted(self._tracks.values(), key=lambda t: (t.stamp, t.id))[:extra]
            for t in oldest:
                del self._tracks[t.id]
