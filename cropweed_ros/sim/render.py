"""Rendering: ground tiles (soil texture, plants, labels, instance ids) and the per-frame camera view.

Ground tiles are rendered once at the output's ground resolution, in world-aligned tiles along x
(textures are seamless across tiles because every noise grid and soil object belongs to a world
cell or tile), and each frame is one affine warp of a two-tile strip by the true pose, followed
by lighting, vignetting, motion blur and sensor noise (``realistic`` mode only).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..types import CameraModel, CameraMount, Pose2D
from .config import RenderConfig
from .field import Field, Plant

__all__ = ["GroundStrip", "GroundRenderer", "plant_polygons", "camera_effects", "view_matrix",
           "vignette_map"]


@dataclass(frozen=True)
class GroundStrip:
    """Rendered ground: pixel (col, row) is at world (x0 + col*res, y0 + row*res)."""

    x0: float
    y0: float
    res: float
    image: np.ndarray | None       # (h, w, 4) uint8 R, G, B, NIR; None in arrangement mode
    labels: np.ndarray             # (h, w) uint8 ClassId
    instances: np.ndarray          # (h, w) int32 plant id, 0 = soil


# ------------------------------------------------------------------------------------ plant shapes
def _leaf(length: float, width: float, angle: float, bend: float, petiole: float = 0.15,
          tip: float = 0.8, teeth: int = 0, n: int = 14) -> np.ndarray:
    """Closed leaf outline (2n, 2) in metres from the plant centre, pointing along ``angle``."""
    t = np.linspace(0.0, 1.0, n)
    blade = np.clip((t - petiole) / (1 - petiole), 0, 1)
    half = 0.5 * width * np.sin(np.pi * blade) ** tip
    half = np.maximum(half, 0.06 * width)  # petiole
    if teeth:
        half = half * (1 + 0.35 * np.abs(np.sin(np.pi * teeth * t)))
    along = t * length
    across = bend * length * t * t
    left = np.stack([along, across + half], 1)
    right = np.stack([along, across - half], 1)[::-1]
    pts = np.concatenate([left, right])
    c, s = math.cos(angle), math.sin(angle)
    return pts @ np.array([[c, s], [-s, c]])


def _poly_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))))


def plant_polygons(plant: Plant) -> list[tuple[np.ndarray, float]]:
    """Leaf polygons (metres, relative to the plant position) and a per-leaf brightness factor.

    Shapes are scaled so that the summed leaf area matches ``plant.area``.
    """
    rng = np.random.default_rng(plant.shape_seed)
    a0 = plant.angle
    leaves: list[np.ndarray] = []
    if plant.kind == "sugar_beet":
        cm2 = plant.area * 1e4
        if cm2 < 1.5:   # cotyledons
            n, ratio, petiole = 2, 0.38, 0.1
        else:
            n = int(np.clip(round(2 + 1.6 * math.log2(cm2)), 4, 14))
            ratio, petiole = 0.45, 0.3
        for k in range(n):
            ang = a0 + 2 * math.pi * k / n + (k % 2) * 0.3 + rng.normal(0, 0.2)
            length = 1.0 if k < 4 else 0.75 + 0.25 * rng.random()
            leaves.append(_leaf(length, ratio * length, ang, rng.normal(0, 0.04), petiole, 0.9))
    elif plant.kind == "broadleaf":
        n = int(rng.integers(3, 7))
        for k in range(n):
            ang = a0 + 2 * math.pi * k / n + rng.normal(0, 0.35)
            length = 0.7 + 0.3 * rng.random()
            leaves.append(_leaf(length, 0.75 * length, ang, rng.normal(0, 0.1), 0.2, 0.6))
    elif plant.kind == "grass":
        cm2 = plant.area * 1e4
        n = int(np.clip(rng.integers(1, 4) + cm2 // 6, 1, 12))
        for _ in range(n):
            ang = a0 + rng.normal(0, 0.7)
            length = 0.6 + 0.4 * rng.random()
            leaves.append(_leaf(length, 0.12 * length, ang, rng.normal(0, 0.08), 0.0, 0.5, n=10))
    elif plant.kind == "rosette":
        n = int(rng.integers(7, 13))
        for k in range(n):
            ang = a0 + 2 * math.pi * k / n + rng.normal(0, 0.15)
            length = 0.7 + 0.3 * rng.random()
            leaves.append(_leaf(length, 0.22 * length, ang, rng.normal(0, 0.05), 0.05, 0.7,
                                teeth=4, n=20))
    else:  # blob: a disc of exactly the plant's area
        r = math.sqrt(plant.area / math.pi)
        t = np.linspace(0, 2 * math.pi, 32, endpoint=False)
        return [(np.stack([r * np.cos(t), r * np.sin(t)], 1), 1.0)]
    total = sum(_poly_area(p) for p in leaves)
    overlap = 1.15 if plant.kind in ("sugar_beet", "rosette") else 1.0
    scale = math.sqrt(plant.area * overlap / max(total, 1e-12))
    return [(p * scale, 1.0 + 0.12 * float(rng.normal())) for p in leaves]


# ---------------------------------------------------------------------------------------- textures
def _cell_noise(seed: int, tag: int, cell_px: int, col0_cell: int, ncols: int, nrows: int,
                tile_cells: int) -> np.ndarray:
    """Seamless smooth noise: per-tile random cell grids, upsampled with bicubic interpolation.

    Cells ``col0_cell .. col0_cell + ncols`` (world cell index along x) are returned upsampled to
    ``ncols * cell_px`` columns and ``nrows * cell_px`` rows.
    """
    pad = 2
    first, last = col0_cell - pad, col0_cell + ncols + pad
    cols = []
    for tile in range(math.floor(first / tile_cells), math.floor((last - 1) / tile_cells) + 1):
        g = np.random.default_rng([seed, tag, tile + 1_000_000]).standard_normal(
            (nrows + 2 * pad, tile_cells)).astype(np.float32)
        lo, hi = max(first, tile * tile_cells), min(last, (tile + 1) * tile_cells)
        cols.append(g[:, lo - tile * tile_cells: hi - tile * tile_cells])
    grid = np.concatenate(cols, 1)
    up = cv2.resize(grid, (grid.shape[1] * cell_px, grid.shape[0] * cell_px),
                    interpolation=cv2.INTER_CUBIC)
    o = pad * cell_px
    return up[o: o + nrows * cell_px, o: o + ncols * cell_px]


class GroundRenderer:
    """Renders and caches ground tiles of one field; ``strip(x)`` gives two tiles from tile(x)."""

    def __init__(self, field: Field, res: float, realistic: bool, render: RenderConfig, seed: int) -> None:
        self.field = field
        self.realistic = realistic
        self.render = render
        self.seed = int(seed)
        # the largest noise cell (~0.25 m) sets the tile grid; smaller cells divide it
        self.big = max(16, 16 * round(0.256 / res / 16))
        k = max(1, round(field.tile_length / (self.big * res)))
        self.tile_px = self.big * k
        self.res = field.tile_length / self.tile_px  # exact: tiles are whole pixels
        lo, hi = field.y_range
        self.rows_px = self.big * math.ceil((hi - lo) / self.res / self.big)
        self.y0 = lo
        self._tiles: dict[int, GroundStrip] = {}
        self._strip: tuple[int, GroundStrip] | None = None

    # ------------------------------------------------------------------ tiles
    def tile(self, index: int) -> GroundStrip:
        if index not in self._tiles:
            if len(self._tiles) > 3:
                self._tiles.pop(min(self._tiles))
            self._tiles[index] = self._render_tile(index)
        return self._tiles[index]

    def strip(self, x_min: float) -> GroundStrip:
        """Tiles tile(x_min) and the next one, concatenated along x."""
        i = max(-1, self.field.tile_of(x_min))
        if self._strip is None or self._strip[0] != i:
            a, b = self.tile(i), self.tile(i + 1)
            img = None if a.image is None or b.image is None else np.concatenate([a.image, b.image], 1)
            self._strip = (i, GroundStrip(a.x0, a.y0, a.res, img, np.concatenate([a.labels, b.labels], 1),
                                          np.concatenate([a.instances, b.instances], 1)))
        return self._strip[1]

    def _render_tile(self, index: int) -> GroundStrip:
        h, w = self.rows_px, self.tile_px
        x0 = index * self.field.tile_length
        labels = np.zeros((h, w), np.uint8)
        instances = np.zeros((h, w), np.int32)
        image = self._soil(index) if self.realistic else None
        plants = self.field.plants_between(x0 - 0.3, x0 + self.field.tile_length + 0.3)
        for p in sorted(plants, key=lambda q: q.id):
            self._draw_plant(p, x0, image, labels, instances)
        return GroundStrip(x0, self.y0, self.res, image, labels, instances)

    def _to_px(self, pts: np.ndarray, x0: float) -> np.ndarray:
        """World points (n, 2) -> fixed-point (shift 4) canvas points for cv2.fillPoly."""
        px = np.empty_like(pts)
        px[:, 0] = (pts[:, 0] - x0) / self.res
        px[:, 1] = (pts[:, 1] - self.y0) / self.res
        return np.round(px * 16).astype(np.int32)

    def _draw_plant(self, p: Plant, x0: float, image: np.ndarray | None, labels: np.ndarray,
                    instances: np.ndarray) -> None:
        w = labels.shape[1] * self.res
        if p.x + p.radius < x0 or p.x - p.radius > x0 + w:
            return
        if image is not None and self.render.real_plants > 0 and p.kind != "blob":
            pick = np.random.default_rng(p.shape_seed + 2)
            if pick.random() < self.render.real_plants and self._paste_cutout(p, x0, image, labels, instances, pick):
                return
        polys = plant_polygons(p)
        pts = [self._to_px(poly + (p.x, p.y), x0) for poly, _ in polys]
        cv2.fillPoly(labels, pts, int(p.cls), cv2.LINE_8, 4)
        cv2.fillPoly(instances, pts, int(p.id), cv2.LINE_8, 4)
        if image is None:
            return
        r = self.render
        rng = np.random.default_rng(p.shape_seed + 1)
        base = np.array([*r.plant_rgb, r.plant_nir], np.float64)
        base = base * (1 + r.plant_colour_variation * rng.normal(0, 0.5, 1))
        if p.kind == "grass":
            base = base * (1.05, 1.0, 0.85, 0.9)
        elif p.kind in ("broadleaf", "rosette"):
            base = base * (0.9 + 0.2 * rng.random(), 1.0, 0.9 + 0.2 * rng.random(), 1.0)
        # larger plants: slightly brighter, more saturated
        stage = min(1.0, p.area * 1e4 / 30.0)
        base = base * (1 + 0.1 * stage * np.array([-0.3, 0.4, -0.3, 0.2]))
        for (_poly, bright), q in zip(polys, pts, strict=True):
            col = np.clip(base * bright, 0, 255)
            cv2.fillPoly(image, [q], tuple(float(c) for c in col), cv2.LINE_AA, 4)
        # midribs: a lighter line along the leaves of large-enough plants
        if p.kind in ("sugar_beet", "broadleaf") and math.sqrt(p.area) / self.res > 25:
            rib = tuple(float(c) for c in np.clip(base * (1.12, 1.15, 1.1, 1.05), 0, 255))
            c0 = self._to_px(np.array([[p.x, p.y]]), x0)[0]
            for poly, _ in polys:
                n = len(poly) // 2
                tip = self._to_px(poly[n - 2: n - 1] * 0.85 + (p.x, p.y), x0)[0]
                cv2.line(image, tuple(int(v) for v in c0), tuple(int(v) for v in tip), rib, 1,
                         cv2.LINE_AA, 4)

    def _paste_cutout(self, p: Plant, x0: float, image: np.ndarray, labels: np.ndarray,
                      instances: np.ndarray, rng: np.random.Generator) -> bool:
        """Draw ``p`` as a real plant cut-out (scaled to its area, turned by its angle; coloured either
        as the real plant relative to the field's soil, or to the field's plant colour); False when
        there is no cut-out to use."""
        from .realtex import real_textures
        bank = real_textures(tuple(self.render.real_frames))
        if not bank.cutouts:
            return False
        c = bank.cutouts[int(rng.integers(len(bank.cutouts)))]
        scale = c.res / self.res * math.sqrt(p.area / max(c.area, 1e-12))
        if scale * max(c.mask.shape) < 2:
            return False
        ys, xs = np.nonzero(c.mask)
        cu, cv = float(xs.mean()), float(ys.mean())
        tu, tv = (p.x - x0) / self.res, (p.y - self.y0) / self.res
        half = int(math.ceil(scale * math.hypot(*c.mask.shape))) + 2
        bx0, by0 = int(math.floor(tu)) - half, int(math.floor(tv)) - half
        size = (2 * half + 1, 2 * half + 1)
        ca, sa = math.cos(p.angle) * scale, math.sin(p.angle) * scale
        # cut-out pixel (u, v) -> canvas pixel: rotate and scale about the centroid, then place
        m = np.array([[ca, -sa, tu - bx0 - ca * cu + sa * cv], [sa, ca, tv - by0 - sa * cu - ca * cv]])
        r = self.render
        if rng.random() < 0.5:
            # the real plant's own colour, relative to its soil: the real plant-soil contrast (real
            # beets are hardly greener than the soil in G, darker in R and B, brighter in NIR)
            colour = np.array([*r.soil_rgb, r.soil_nir], np.float32) / np.maximum(bank.soil_mean, 1.0)
        else:
            colour = np.array([*r.plant_rgb, r.plant_nir], np.float32) / np.maximum(bank.plant_mean, 1.0)
        colour = colour * np.float32(1 + r.plant_colour_variation * rng.normal(0, 0.5))
        pix = cv2.warpAffine(c.image * colour, m, size, flags=cv2.INTER_LINEAR, borderValue=0)
        alpha = cv2.warpAffine(c.mask.astype(np.float32), m, size, flags=cv2.INTER_LINEAR, borderValue=0)
        h, w = labels.shape
        ya, yb, xa, xb = max(0, by0), min(h, by0 + size[1]), max(0, bx0), min(w, bx0 + size[0])
        if ya >= yb or xa >= xb:
            return True  # entirely outside this tile
        sub = (slice(ya - by0, yb - by0), slice(xa - bx0, xb - bx0))
        a = alpha[sub][..., None]
        region = image[ya:yb, xa:xb].astype(np.float32)
        image[ya:yb, xa:xb] = np.clip(region * (1 - a) + pix[sub] * a, 0, 255).astype(np.uint8)
        inside = alpha[sub] >= 0.5
        labels[ya:yb, xa:xb][inside] = int(p.cls)
        instances[ya:yb, xa:xb][inside] = int(p.id)
        return True

    def _soil(self, index: int) -> np.ndarray:
        """Soil texture (h, w, 4) uint8 of tile ``index``: noise, moisture, clods, stones, residue;
        or (``real_soil``) a mosaic of real soil, or a blend of both."""
        r = self.render
        h, w = self.rows_px, self.tile_px
        if r.real_soil > 0:
            from .realtex import real_textures
            mean = np.array([*r.soil_rgb, r.soil_nir], np.float32)
            real = real_textures(tuple(r.real_frames)).soil_tile(h, w, self.res, np.random.default_rng([self.seed, 40, index + 1_000_000]),
                                             mean)
            if r.real_soil >= 1.0:
                return np.clip(real, 0, 255).astype(np.uint8)
            proc = self._procedural_soil(index).astype(np.float32)
            return np.clip(r.real_soil * real + (1 - r.real_soil) * proc, 0, 255).astype(np.uint8)
        return self._procedural_soil(index)

    def _procedural_soil(self, index: int) -> np.ndarray:
        r = self.render
        h, w = self.rows_px, self.tile_px
        cells_per_tile_big = self.tile_px // self.big
        shade = np.zeros((h, w), np.float32)
        for tag, div, amp in ((1, 1, 0.10), (2, 4, 0.07), (3, 16, 0.06), (5, 64, 0.07)):
            cell = self.big // div
            if cell < 2:
                continue
            ct = cells_per_tile_big * div
            shade += amp * _cell_noise(self.seed, tag, cell, index * ct, ct, h // cell, ct)
        wet = _cell_noise(self.seed, 4, self.big, index * cells_per_tile_big, cells_per_tile_big,
                          h // self.big, cells_per_tile_big)
        wet = np.clip((wet - 1.0 + 1.6 * r.moisture) * 1.5, 0, 1) * 0.25 * min(1.0, 2 * r.moisture)
        clods = self._clods(index, h)
        fine = np.random.default_rng([self.seed, 32, index + 1_000_000]).standard_normal(
            (h, w), dtype=np.float32) * 0.04
        shade = (1.0 + r.soil_contrast * (shade + clods + fine)) * (1.0 - wet)
        base = np.array([*r.soil_rgb, r.soil_nir], np.float32)
        img = shade[..., None] * base
        # lit clod tops are a little more yellow, crevices greyer
        img[..., 2] *= 1 - 0.3 * np.clip(clods, 0, 1)
        self._soil_objects(index, img)
        return np.clip(img, 0, 255).astype(np.uint8)

    def _clods(self, index: int, h: int) -> np.ndarray:
        """Shading map of soil clods: irregular lit polygons over dark crevices (light from top-left).

        Clods of the neighbouring tiles near the border are drawn too, so tiles join seamlessly.
        """
        r, res, L = self.render, self.res, self.field.tile_length
        out = np.zeros((h, self.tile_px), np.float32)
        shadows: list[np.ndarray] = []
        tops: list[np.ndarray] = []
        bodies: list[list[np.ndarray]] = [[] for _ in range(4)]
        for t in (index - 1, index, index + 1):
            rng = np.random.default_rng([self.seed, 31, t + 1_000_000])
            n = rng.poisson(r.clod_density * L * h * res)
            # heavy-tailed sizes: many crumbs, some big clods
            rad = np.clip(r.clod_size * 0.35 * (1 - rng.random(n)) ** -0.45, 0.0015, 5 * r.clod_size)
            cx = (t - index) * L + rng.uniform(0, L, n)
            cy = rng.uniform(0, h * res, n)
            k = 7
            ang = np.sort(rng.uniform(0, 2 * np.pi, (n, k)), 1)
            rr = rad[:, None] * rng.uniform(0.65, 1.0, (n, k))
            lum = rng.integers(0, 4, n)
            keep = (cx + rad > -0.01) & (cx - rad < L + 0.01)
            for i in np.flatnonzero(keep):
                px = np.stack([cx[i] + rr[i] * np.cos(ang[i]), cy[i] + rr[i] * np.sin(ang[i])], 1) / res
                shift = 0.3 * rad[i] / res
                shadows.append(np.round((px + shift) * 16).astype(np.int32))
                bodies[lum[i]].append(np.round(px * 16).astype(np.int32))
                c = np.array([cx[i], cy[i]]) / res
                tops.append(np.round(((px - c) * 0.55 + c - 0.25 * shift) * 16).astype(np.int32))
        if shadows:
            cv2.fillPoly(out, shadows, -0.35, cv2.LINE_8, 4)
        for level, group in enumerate(bodies):
            if group:
                cv2.fillPoly(out, group, 0.03 + 0.06 * level, cv2.LINE_AA, 4)
        if tops:
            cv2.fillPoly(out, tops, 0.3, cv2.LINE_AA, 4)
        return cv2.GaussianBlur(out, (0, 0), max(0.5, 0.0008 / res))

    def _soil_objects(self, index: int, img: np.ndarray) -> None:
        """Stones (grey polygons) and straw residue (thin bright lines, bright in NIR)."""
        r, res = self.render, self.res
        h = img.shape[0]
        L = self.field.tile_length
        for t in (index - 1, index, index + 1):
            rng = np.random.default_rng([self.seed, 33, t + 1_000_000])
            off = (t - index) * L
            for _ in range(rng.poisson(r.stone_density * L * h * res)):
                c = np.array([off + rng.uniform(0, L), rng.uniform(0, h * res)])
                rad = min(float(rng.gamma(2.0, 0.003)), 0.03)
                k = int(rng.integers(5, 9))
                ang = np.sort(rng.uniform(0, 2 * math.pi, k))
                rr = rad * rng.uniform(0.6, 1.0, k)
                pts = c + np.stack([rr * np.cos(ang), rr * np.sin(ang)], 1)
                grey = rng.uniform(0.9, 1.4)
                col = np.array([*r.soil_rgb, r.soil_nir]) * grey
                col[:3] = col[:3].mean() * 0.4 + col[:3] * 0.6
                q = np.round(pts / res * 16).astype(np.int32)
                cv2.fillPoly(img, [q], tuple(float(v) for v in col), cv2.LINE_AA, 4)
                top = np.round(((pts - c) * 0.5 + c - 0.2 * rad) / res * 16).astype(np.int32)
                cv2.fillPoly(img, [top], tuple(float(v) * 1.12 for v in col), cv2.LINE_AA, 4)
            for _ in range(rng.poisson(r.residue_density * L * h * res)):
                a = np.array([off + rng.uniform(0, L), rng.uniform(0, h * res)])
                phi = float(rng.uniform(0, 2 * math.pi))
                ln = rng.uniform(0.01, 0.05)
                b = a + ln * np.array([math.cos(phi), math.sin(phi)])
                straw = (float(r.soil_rgb[0] * 1.7), float(r.soil_rgb[1] * 1.7), float(r.soil_rgb[2] * 1.5),
                         float(r.soil_nir * 1.8))
                pa, pb = (tuple(int(v) for v in np.round(p / res * 16)) for p in (a, b))
                cv2.line(img, pa, pb, straw, max(1, int(round(0.002 / res))), cv2.LINE_AA, 4)


# ------------------------------------------------------------------------------------- the camera
def view_matrix(camera: CameraModel, mount: CameraMount, pose: Pose2D, strip: GroundStrip) -> np.ndarray:
    """2x3 affine map from output pixel (u, v) to strip pixel (col, row), for WARP_INVERSE_MAP."""
    u = np.array([0.0, 1.0, 0.0])
    v = np.array([0.0, 0.0, 1.0])
    bx, by = mount.pixel_to_base(camera, u, v)
    wx, wy = pose.base_to_odom(bx, by)
    col, row = (wx - strip.x0) / strip.res, (wy - strip.y0) / strip.res
    return np.array([[col[1] - col[0], col[2] - col[0], col[0]],
                     [row[1] - row[0], row[2] - row[0], row[0]]], np.float64)


def camera_effects(image: np.ndarray, render: RenderConfig, vignette: np.ndarray,
                   rng: np.random.Generator) -> np.ndarray:
    """Lighting (intensity, colour), shadows, vignetting, vertical motion blur, defocus, per-channel
    offsets and sensor noise."""
    gain = render.light_intensity * (1 + render.light_variation * float(rng.normal()))
    chan = np.array([*render.light_rgb, 1.0], np.float32) * np.float32(gain)
    img = image.astype(np.float32)
    img *= vignette
    img *= chan
    if render.shadow_probability > 0 and rng.random() < render.shadow_probability:
        img *= _shadow_map(img.shape[0], img.shape[1], render.shadow_strength, rng)[..., None]
    mb = render.motion_blur
    if mb > 0.05:
        # a box of length ``mb`` pixels, with fractional end taps
        n = 3 if mb <= 3 else int(math.ceil(mb)) | 1
        k = np.ones(n, np.float32)
        k[0] = k[-1] = mb / 2 if mb < 1 else max(0.0, (mb - (n - 2)) / 2)
        k /= k.sum()
        img = np.asarray(cv2.filter2D(img, -1, k.reshape(-1, 1), borderType=cv2.BORDER_REFLECT), np.float32)
    if render.defocus > 0.05:
        img = np.asarray(cv2.GaussianBlur(img, (0, 0), render.defocus), np.float32)
    if any(render.channel_offset):
        img += np.array(render.channel_offset, np.float32)[: img.shape[2]]
    if render.sensor_noise > 0:
        img += rng.standard_normal(img.shape, dtype=np.float32) * np.float32(render.sensor_noise)
    return np.clip(img, 0, 255).astype(np.uint8)


def _shadow_map(h: int, w: int, strength: float, rng: np.random.Generator) -> np.ndarray:
    """(h, w) float32 light factor: 1 - ``strength`` behind a soft edge across the view (a random
    straight edge through the image, blurred over ~5 % of the width), 1 elsewhere."""
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    ang = rng.uniform(0, 2 * math.pi)
    cu, cv = rng.uniform(0.2, 0.8) * w, rng.uniform(0.2, 0.8) * h
    d = (u - cu) * math.cos(ang) + (v - cv) * math.sin(ang)
    soft = max(1.0, 0.05 * w)
    inside = 1.0 / (1.0 + np.exp(-d / soft))
    return (1.0 - strength * inside).astype(np.float32)


def vignette_map(camera: CameraModel, strength: float) -> np.ndarray:
    """(H, W, 1) float32 gain, 1 at the principal point, ``1 - strength`` at the farthest corner."""
    v, u = np.mgrid[0:camera.height, 0:camera.width].astype(np.float32)
    r2 = ((u - camera.cx) / camera.width) ** 2 + ((v - camera.cy) / camera.height) ** 2
    r2 /= r2.max()
    return (1.0 - strength * r2)[..., None].astype(np.float32)

