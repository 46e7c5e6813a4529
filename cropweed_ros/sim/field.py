"""The simulated field: crop rows along odom +x, crops along each row, weeds; every plant an instance.

The field is generated lazily in tiles of ``tile_length`` metres along x, in drive order, so plant
ids are small consecutive integers (1, 2, ...) and the same seed gives the same field whatever
part of it is looked at.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..types import ClassId
from .config import FieldConfig

__all__ = ["Plant", "Field", "WEED_KINDS"]

#: weed shape kinds, in the order of ``FieldConfig.weed_types``
WEED_KINDS: tuple[str, ...] = ("broadleaf", "grass", "rosette")


@dataclass(frozen=True)
class Plant:
    """One plant instance: ``id`` >= 1 (the value in instance masks), position in odom metres.

    ``area`` is the leaf area seen from above in m^2; ``intra_row`` flags weeds closer than
    ``FieldConfig.intra_row_band`` to a row line; ``row`` is the nearest row's index.
    """

    id: int
    cls: ClassId
    x: float
    y: float
    area: float
    kind: str
    angle: float
    intra_row: bool
    row: int
    shape_seed: int

    @property
    def radius(self) -> float:
        """A generous bound of the plant's extent (m) around its position."""
        factor = 3.5 if self.kind == "grass" else 1.6
        return factor * math.sqrt(self.area / math.pi)


def _log_uniform(rng: np.random.Generator, lo_hi: tuple[float, float], n: int) -> np.ndarray:
    lo, hi = (math.log(v) for v in lo_hi)
    return np.exp(rng.uniform(lo, hi, n))


class Field:
    """Lazily generated plants of one field, in tiles along x (``tile >= -1``)."""

    def __init__(self, config: FieldConfig, seed: int, y_range: tuple[float, float],
                 tile_length: float = 1.0, arrangement: bool = False) -> None:
        self.config = config
        self.seed = int(seed)
        self.y_range = (float(y_range[0]), float(y_range[1]))
        self.tile_length = float(tile_length)
        self.arrangement = arrangement
        cfg = config
        rng = np.random.default_rng([self.seed, 11])
        #: arrangement mode: one blob area (m^2) for the whole sequence
        self.blob_area = float(_log_uniform(rng, cfg.blob_area_cm2, 1)[0]) * 1e-4
        lo, hi = self.y_range
        j0 = math.floor((lo - 0.1 - cfg.row_offset) / cfg.row_spacing)
        j1 = math.ceil((hi + 0.1 - cfg.row_offset) / cfg.row_spacing)
        #: row index -> lateral position of the row line
        self.rows: dict[int, float] = {j: cfg.row_offset + j * cfg.row_spacing for j in range(j0, j1 + 1)}
        #: row index -> along-row phase of the crop slots
        self.row_phase: dict[int, float] = {
            j: float(np.random.default_rng([self.seed, 12, j - j0]).uniform(0, cfg.intra_row_spacing))
            for j in self.rows}
        self._tiles: list[tuple[Plant, ...]] = []   # index k holds tile k - 1
        self._by_id: dict[int, Plant] = {}

    def nearest_row(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row index and signed lateral distance (m) of points ``y`` to the nearest row line."""
        cfg = self.config
        j = np.round((np.asarray(y, dtype=np.float64) - cfg.row_offset) / cfg.row_spacing).astype(int)
        return j, np.asarray(y) - (cfg.row_offset + j * cfg.row_spacing)

    def tile_of(self, x: float) -> int:
        return math.floor(x / self.tile_length)

    def tile(self, index: int) -> tuple[Plant, ...]:
        """Plants whose position falls into tile ``index`` (x in [index*L, (index+1)*L))."""
        if index < -1:
            raise InputError(f"field tile {index} is behind the start (tiles start at -1)")
        while len(self._tiles) <= index + 1:
            self._tiles.append(self._generate(len(self._tiles) - 1))
        return self._tiles[index + 1]

    def plant(self, plant_id: int) -> Plant:
        return self._by_id[plant_id]

    def plants_between(self, x0: float, x1: float) -> list[Plant]:
        """All plants of the tiles overlapping [x0, x1] (not filtered by x)."""
        out: list[Plant] = []
        for t in range(max(-1, self.tile_of(x0)), self.tile_of(x1) + 1):
            out.extend(self.tile(t))
        return out

    def _generate(self, index: int) -> tuple[Plant, ...]:
        cfg = self.config
        rng = np.random.default_rng([self.seed, 13, index + 1])
        d, L = cfg.intra_row_spacing, self.tile_length
        x0, x1 = index * L, (index + 1) * L
        lo, hi = self.y_range
        sigma = cfg.position_noise * d
        next_id = len(self._by_id) + 1
        plants: list[Plant] = []

        # crops: one slot every d along each row, perturbed, some missing
        cx, cy, crow = [], [], []
        for j, yj in self.rows.items():
            phase = self.row_phase[j]
            k0, k1 = math.ceil((x0 - phase) / d), math.ceil((x1 - phase) / d)
            n = max(0, k1 - k0)
            xs = phase + d * np.arange(k0, k1)
            keep = rng.random(n) >= cfg.missing_rate
            noise = rng.normal(0.0, sigma, (n, 2)) if sigma > 0 else np.zeros((n, 2))
            cx.append(xs[keep] + noise[keep, 0])
            cy.append(yj + noise[keep, 1])
            crow.append(np.full(int(keep.sum()), j))
        crop_x, crop_y, crop_row = np.concatenate(cx), np.concatenate(cy), np.concatenate(crow)
        n_crop = len(crop_x)
        crop_area = (np.full(n_crop, self.blob_area) if self.arrangement
                     else _log_uniform(rng, cfg.crop_area_cm2, n_crop) * 1e-4)
        crop_angle = rng.uniform(0, 2 * math.pi, n_crop)
        crop_seed = rng.integers(0, 2**31, n_crop)

        # weeds: pressure x (crops of this tile on the rows inside the lateral range), stochastically
        # rounded; a fraction on a row line. Counting the crops of rows outside the range too (as
        # before) put ~70 % weeds among the visible plants, where "all vegetation is weed" is a
        # loss minimum.
        row_ids = np.array(list(self.rows))
        row_y = np.array([self.rows[j] for j in row_ids])
        visible_rows = (row_y >= lo) & (row_y <= hi)
        visible_ids = set(row_ids[visible_rows].tolist())
        n_crop_in_range = int(sum(1 for j in crop_row if int(j) in visible_ids))
        n_weed = int(math.floor(cfg.weed_pressure * n_crop_in_range + rng.random()))
        wx = rng.uniform(x0, x1, n_weed)
        on_row = rng.random(n_weed) < cfg.intra_row_weed_fraction
        wy = rng.uniform(lo, hi, n_weed)
        choice_rows = row_y[visible_rows] if visible_rows.any() else row_y
        pick = rng.integers(0, len(choice_rows), n_weed)
        band = 0.95 * cfg.intra_row_band
        wy = np.where(on_row, choice_rows[pick] + rng.uniform(-band, band, n_weed), wy)
        w_row, w_dist = self.nearest_row(wy)
        intra = np.abs(w_dist) < cfg.intra_row_band
        weed_area = (np.full(n_weed, self.blob_area) if self.arrangement
                     else _log_uniform(rng, cfg.weed_area_cm2, n_weed) * 1e-4)
        weights = np.asarray(cfg.weed_types, dtype=np.float64)
        kinds = rng.choice(len(WEED_KINDS), n_weed, p=weights / weights.sum())
        weed_angle = rng.uniform(0, 2 * math.pi, n_weed)
        weed_seed = rng.integers(0, 2**31, n_weed)

        # ids in x order so that they grow along the drive
        entries = [(float(crop_x[i]), 0, i) for i in range(n_crop)]
        entries += [(float(wx[i]), 1, i) for i in range(n_weed)]
        entries.sort()
        for _, is_weed, i in entries:
            if is_weed:
                p = Plant(next_id, ClassId.WEED, float(wx[i]), float(wy[i]), float(weed_area[i]),
                          "blob" if self.arrangement else WEED_KINDS[int(kinds[i])],
                          float(weed_angle[i]), bool(intra[i]), int(w_row[i]), int(weed_seed[i]))
            else:
                p = Plant(next_id, ClassId.CROP, float(crop_x[i]), float(crop_y[i]), float(crop_area[i]),
                          "blob" if self.arrangement else "sugar_beet", float(crop_angle[i]), False,
                          int(crop_row[i]), int(crop_seed[i]))
            plants.append(p)
            self._by_id[p.id] = p
            next_id += 1
        return tuple(plants)
