"""Real soil and plant appearance for the simulator, taken from the real BoniRob frames the package ships.

* **Soil**: the six frames with their plants removed (NDVI vegetation, dilated by 1 cm, filled by
  OpenCV inpainting in RGB and in NIR). A ground tile is a mosaic of random crops of them (flipped,
  turned by 180 degrees), feathered at the seams, at the simulator's ground resolution, and
  recoloured so that its mean matches the field's soil colour and NIR (which the training variation
  draws per field).
* **Plants**: the NDVI-masked plants of the frames (sugar-beet seedlings) as RGB+NIR cut-outs with
  their masks. The renderer pastes one, scaled to the plant's leaf area, turned by its angle and
  coloured either as it was relative to its soil (real beets are hardly greener than the soil in G,
  darker in R and B, brighter in NIR: measured with the preprocessing probe at git tag research-variants) or to the field's plant
  colour, for a share of crops *and* weeds alike (``RenderConfig.real_plants``): the look of a
  cut-out must not tell the class.

Loaded once per process from :func:`~cropweed_ros.data.samples.bonirob_sample_dir` (never from
../shared). The frames have about 0.79 mm/px; textures are resampled with INTER_AREA.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import cv2
import numpy as np

__all__ = ["RealTextures", "real_textures", "Cutout"]


@dataclass(frozen=True)
class Cutout:
    """A real plant: RGB+NIR pixels (h, w, 4) float32, its mask (h, w) bool, area in m^2 at ``res``."""

    image: np.ndarray
    mask: np.ndarray
    res: float

    @property
    def area(self) -> float:
        return float(self.mask.sum()) * self.res * self.res


@dataclass(frozen=True)
class RealTextures:
    """Plant-free soil images and plant cut-outs, with their ground resolution (m/px)."""

    soil: tuple[np.ndarray, ...]      # (H, W, 4) float32 R, G, B, NIR
    holes: tuple[np.ndarray, ...]     # (H, W) float32, 1 where a plant was inpainted
    cutouts: tuple[Cutout, ...]
    res: float
    soil_mean: np.ndarray             # (4,) mean soil colour
    plant_mean: np.ndarray            # (4,) mean plant colour
    #: soil images and hole masks resized per ground resolution (one simulator renders many tiles)
    _resized_cache: dict[float, tuple[list[np.ndarray], list[np.ndarray]]] = field(
        default_factory=dict, compare=False, repr=False)

    def _resized(self, res: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """The soil images and hole masks at ``res`` m/px (cached: one simulator renders many tiles)."""
        cache = self._resized_cache
        if res not in cache:
            scale = self.res / res
            sizes = [(max(8, round(s.shape[1] * scale)), max(8, round(s.shape[0] * scale))) for s in self.soil]
            cache[res] = ([cv2.resize(s, z, interpolation=cv2.INTER_AREA) for s, z in zip(self.soil, sizes, strict=True)],
                          [cv2.resize(m, z, interpolation=cv2.INTER_AREA) for m, z in zip(self.holes, sizes, strict=True)])
            if len(cache) > 8:
                cache.pop(next(iter(cache)))
        return cache[res]

    def soil_tile(self, h: int, w: int, res: float, rng: np.random.Generator, mean: np.ndarray) -> np.ndarray:
        """A (h, w, 4) float32 soil mosaic at ``res`` m/px whose mean colour is ``mean``."""
        srcs, holes = self._resized(round(res, 7))
        ph = min(s.shape[0] for s in srcs)
        pw = min(s.shape[1] for s in srcs)
        ov = max(2, min(ph, pw) // 8)            # feathered overlap
        sh, sw = ph - ov, pw - ov                # grid step
        acc = np.zeros((h + ph, w + pw, 4), np.float32)
        wsum = np.zeros((h + ph, w + pw, 1), np.float32)
        ramp_y = np.minimum(1.0, np.minimum(np.arange(ph) + 1, ph - np.arange(ph)) / ov).astype(np.float32)
        ramp_x = np.minimum(1.0, np.minimum(np.arange(pw) + 1, pw - np.arange(pw)) / ov).astype(np.float32)
        feather = (ramp_y[:, None] * ramp_x[None, :])[..., None]
        for y in range(0, h + 1, sh):
            for x in range(0, w + 1, sw):
                # a crop with (almost) no inpainted plant in it: smudges must not become a cue
                best = None
                for _ in range(12):
                    k = int(rng.integers(len(srcs)))
                    oy = int(rng.integers(0, srcs[k].shape[0] - ph + 1))
                    ox = int(rng.integers(0, srcs[k].shape[1] - pw + 1))
                    frac = float(holes[k][oy:oy + ph, ox:ox + pw].mean())
                    if best is None or frac < best[0]:
                        best = (frac, k, oy, ox)
                    if frac < 0.002:
                        break
                assert best is not None
                _, k, oy, ox = best
                patch = srcs[k][oy:oy + ph, ox:ox + pw]
                if rng.random() < 0.5:
                    patch = patch[::-1, ::-1]    # 180 degrees: the light keeps coming from one side
                if rng.random() < 0.5:
                    patch = patch[:, ::-1]
                acc[y:y + ph, x:x + pw] += patch * feather
                wsum[y:y + ph, x:x + pw] += feather
        tile = acc[:h, :w] / np.maximum(wsum[:h, :w], 1e-6)
        return tile * (np.asarray(mean, np.float32) / self.soil_mean)


@functools.lru_cache(maxsize=2)
def real_textures(frames: tuple[int, ...] = ()) -> RealTextures:
    """The shipped sample's soil and plants, of ``frames`` (empty: all six; cached, a few hundred
    milliseconds on first use)."""
    from ..data.bonirob import read_bonirob_chunk
    from ..data.samples import bonirob_sample_dir
    from ..eval.weaktruth import vegetation_mask
    chunk = read_bonirob_chunk(bonirob_sample_dir(), indices=list(frames) if frames else None)
    res = chunk.camera.ground_resolution(chunk.mount.height)
    soil: list[np.ndarray] = []
    holes: list[np.ndarray] = []
    cutouts: list[Cutout] = []
    soil_px: list[np.ndarray] = []
    plant_px: list[np.ndarray] = []
    grow = max(3, int(round(0.01 / res)) | 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (grow, grow))
    for f in chunk.frames:
        img = f.image
        veg = vegetation_mask(img, res)
        hole = cv2.dilate(veg.astype(np.uint8), kernel)
        rgb = cv2.inpaint(np.ascontiguousarray(img[..., :3]), hole, 5, cv2.INPAINT_TELEA)
        nir = cv2.inpaint(np.ascontiguousarray(img[..., 3]), hole, 5, cv2.INPAINT_TELEA)
        clean = np.concatenate([rgb, nir[..., None]], 2).astype(np.float32)
        soil.append(clean)
        holes.append(hole.astype(np.float32))
        soil_px.append(clean[hole == 0].reshape(-1, 4))
        n, comp, stats, _ = cv2.connectedComponentsWithStats(veg.astype(np.uint8), connectivity=8)
        for j in range(1, n):
            x, y, w, h = (int(stats[j, k]) for k in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP,
                                                      cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT))
            if stats[j, cv2.CC_STAT_AREA] * res * res < 1e-4:   # below 1 cm^2: too small to be a model
                continue
            if x == 0 or y == 0 or x + w >= img.shape[1] or y + h >= img.shape[0]:
                continue                                         # cut by the image border
            m = comp[y:y + h, x:x + w] == j
            cutouts.append(Cutout(img[y:y + h, x:x + w].astype(np.float32), m, res))
            plant_px.append(img[y:y + h, x:x + w][m].reshape(-1, 4).astype(np.float32))
    soil_mean = np.concatenate(soil_px).mean(0)
    plant_mean = np.concatenate(plant_px).mean(0) if plant_px else np.array([60.0, 80.0, 40.0, 120.0])
    return RealTextures(tuple(soil), tuple(holes), tuple(cutouts), res, soil_mean.astype(np.float32),
                        plant_mean.astype(np.float32))
