"""Face texture synthesis (paper section 7.1) and cartoon textures (section 7.2). bpy-free.

Human texture: for every region (eyes, brows, nose, mouth, outline) the training subjects of the
chosen gender and ethnicity are ranked by Eq. 6, P(LM, T | I) = P(LM | I) x P(T | I):

* P(LM | I): similarity of the estimated 3D landmarks to subject I's in the region's landmark
  PCA space (alpha_LM_Regional): a Gaussian kernel of the Euclidean coefficient distance,
  exp(-d^2 / 2h^2), with h the median candidate distance, normalised over the candidates;
* P(T | I): psi(I, k), the skin-tone likelihood of subject I's texture for the chosen base k.

The outline region's best texture is the base; every other region's best texture is moved into
it by Poisson image editing (Perez et al. 2003) inside the region's UV mask (the convex hull of
its landmarks' UVs, grown about its centroid), restricted to the mask's bounding box, with the
texels outside the UV layout excluded so nothing bleeds across the chart border.

Cartoon texture: the CS-face texture is the base and the human's deviation from the average
human texture is transferred onto it by its gradients, the guidance field being
grad(CS) + (1 - w) grad(human - mean) (w: the cartoon weight, 1 = pure cartoon; the human
texture's own gradients enter through human - mean), solved with the CS texture fixed on a
3-texel border of the layout. In HSV mode only S and V are transferred; H stays the CS-face's.
Several CS-faces (issue 17, ``cartoon_texture_multi``): the base is the weighted mean of their
textures and the human detail enters with 1 - (sum of the weights).
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import images as _images
from . import options as _options
from . import skin_tone as _tone

#: How far each region's UV mask extends beyond the convex hull of its landmarks (scale about the
#: hull's centroid).
REGION_GROWTH = {"eyes": 1.7, "brows": 1.35, "nose": 1.3, "mouth": 1.35}
#: Landmarks83 region names that make up each texture region, split into connected parts.
REGION_PARTS = {"eyes": ("eye_left", "eye_right"), "brows": ("brow_left", "brow_right"),
                "nose": ("nose",), "mouth": ("mouth",)}
BLEND_ORDER = ("nose", "mouth", "brows", "eyes")
DEFAULT_SIZE = _options.TEXTURE_SIZE.default     # options.py: one default and limits
MAX_SIZE = _options.TEXTURE_SIZE.limits[1]


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain: the hull's vertices counter-clockwise (#H by 2)."""
    p = sorted(map(tuple, np.asarray(points, float)))
    if len(p) < 3:
        return np.asarray(p)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for q in p:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    for q in reversed(p):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.asarray(lower[:-1] + upper[:-1])


def polygon_mask(hull_px: np.ndarray, width: int, height: int) -> np.ndarray:
    """Texels whose centres lie inside a convex counter-clockwise polygon (pixel coordinates).

    Evaluated on the polygon's bounding box (plus a texel) only: every texel left of (or on) all
    edges of a polygon whose vertices are not all collinear lies in their convex hull, so the
    result equals the full-grid test. Degenerate polygons (fewer than three vertices or zero
    area) take the full-grid test."""
    hull_px = np.asarray(hull_px, float)
    n = len(hull_px)
    if n < 3 or not np.isfinite(hull_px).all() or _polygon_area2(hull_px) == 0.0:
        return _polygon_mask_full(hull_px, width, height)
    inside = np.zeros((height, width), bool)
    lo = np.floor(hull_px.min(axis=0)).astype(np.int64) - 1
    hi = np.ceil(hull_px.max(axis=0)).astype(np.int64) + 1
    x0, y0 = max(int(lo[0]), 0), max(int(lo[1]), 0)
    x1, y1 = min(int(hi[0]), width - 1), min(int(hi[1]), height - 1)
    if x0 > x1 or y0 > y1:
        return inside
    ys = np.arange(y0, y1 + 1)[:, None]
    xs = np.arange(x0, x1 + 1)[None, :]
    box = np.ones((y1 - y0 + 1, x1 - x0 + 1), bool)
    for i in range(n):  # the same arithmetic as the full-grid test, texel by texel
        a, b = hull_px[i], hull_px[(i + 1) % n]
        box &= ((b[0] - a[0]) * (ys - a[1]) - (b[1] - a[1]) * (xs - a[0])) >= 0
    inside[y0:y1 + 1, x0:x1 + 1] = box
    return inside


def _polygon_area2(p: np.ndarray) -> float:
    """Twice the signed area of a polygon (shoelace)."""
    x, y = p[:, 0], p[:, 1]
    return float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _polygon_mask_full(hull_px: np.ndarray, width: int, height: int) -> np.ndarray:
    """polygon_mask's test on every texel (the reference; degenerate polygons use it)."""
    ys, xs = np.mgrid[0:height, 0:width]
    inside = np.ones((height, width), bool)
    n = len(hull_px)
    for i in range(n):
        a, b = hull_px[i], hull_px[(i + 1) % n]
        inside &= ((b[0] - a[0]) * (ys - a[1]) - (b[1] - a[1]) * (xs - a[0])) >= 0
    return inside


def _hsv(rgb: np.ndarray) -> np.ndarray:
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    mx = np.maximum(np.maximum(r, g), b)
    d = mx - np.minimum(np.minimum(r, g), b)
    grey = d <= 1e-12
    dd = np.where(grey, 1.0, d)
    h = np.where(mx == r, np.mod((g - b) / dd, 6.0),
                 np.where(mx == g, (b - r) / dd + 2.0, (r - g) / dd + 4.0))
    h[grey] = 0.0
    s = np.where(mx > 1e-12, d / np.maximum(mx, 1e-12), 0.0)
    return np.stack([h / 6.0, s, mx], -1)


def rgb_to_hsv(rgb: np.ndarray) -> np.ndarray:
    """H, S, V in 0..1 (H as a fraction of the colour circle); float32 in, float32 out, else
    float64."""
    rgb = np.asarray(rgb)
    return _hsv(rgb if rgb.dtype == np.float32 else rgb.astype(np.float64))


def hsv_to_rgb(hsv: np.ndarray) -> np.ndarray:
    """The inverse of rgb_to_hsv (S and V clipped to 0..1), in the input's float type."""
    hsv = np.asarray(hsv)
    if hsv.dtype != np.float32:
        hsv = hsv.astype(np.float64)
    h, s, v = hsv[..., 0] * 6.0, np.clip(hsv[..., 1], 0, 1), np.clip(hsv[..., 2], 0, 1)
    fl = np.floor(h)
    i = fl.astype(np.int8) % 6
    f = h - fl
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    sextant = [i == k for k in range(6)]
    return np.stack([np.select(sextant, [v, q, p, p, t, v]),
                     np.select(sextant, [t, v, v, q, p, p]),
                     np.select(sextant, [p, p, t, v, v, q])], -1)


@dataclass
class Layout:
    """The template's UV layout rasterised at one texture size."""

    size: int
    triangle: np.ndarray   # size by size, -1 outside
    inside: np.ndarray     # texel centre inside a triangle
    valid: np.ndarray      # covered incl. the gutter
    raster: object = None  # the native UvRaster the arrays view (resampling reuses it), or None

    @functools.cached_property
    def interior(self) -> np.ndarray:
        """Valid texels at least 3 texels from the layout border (the rest stays the base).
        Computed once (read-only)."""
        v = self.valid.copy()
        for _ in range(3):
            e = v.copy()
            e[1:, :] &= v[:-1, :]
            e[:-1, :] &= v[1:, :]
            e[:, 1:] &= v[:, :-1]
            e[:, :-1] &= v[:, 1:]
            v = e
        v.setflags(write=False)
        return v

    @functools.cached_property
    def valid_index(self) -> np.ndarray:
        """``np.flatnonzero(valid)``: the flat indices of the valid texels, computed once
        (read-only; the skin-tone transfer samples its fit from them)."""
        i = np.flatnonzero(self.valid)
        i.setflags(write=False)
        return i


class TextureSynthesizer:
    """Region search (Eq. 6) and Poisson blending for one model; caches textures and masks."""

    def __init__(self, rec, size: int = DEFAULT_SIZE):
        _options.TEXTURE_SIZE.check(size)
        self.rec = rec
        self.fs = rec.fs
        self.size = size
        self.train = rec.bundle.train_subjects
        if len(self.train) != rec.model.num_subjects:
            raise ValueError(f"{rec.bundle.root}: bundle and model disagree on the training subjects")
        self._tri32 = np.ascontiguousarray(rec.triangles, np.int32)
        # One native raster per size: the layout's arrays are read-only views of it, and every
        # texture resampled to this size reuses it (_resize).
        raster = self.fs.UvRaster(rec.uv, self._tri32, size, size, 4)
        tri = raster.triangle
        self.layout = Layout(size, tri, raster.inside, tri >= 0, raster)
        self._textures: dict[int, np.ndarray] = {}
        self._mean: np.ndarray | None = None
        self._masks: dict[str, np.ndarray] = {}
        names = list(rec.model.landmark_names)
        from . import landmarks83
        regions = {e["name"]: e["region"] for e in
                   landmarks83.load_landmarks83_json(rec.bundle.table("landmarks83.json"))}
        self.landmark_region = [regions[n] for n in names]

    # ---- images
    def _resize(self, img: np.ndarray) -> np.ndarray:
        """A texture in the template layout at this synthesizer's size (bilinear, native)."""
        img = np.asarray(img, np.float32)
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=2)
        if img.shape[0] == self.size and img.shape[1] == self.size:
            return np.ascontiguousarray(img[..., :3])
        # Within the template layout onto its own raster (the one the constructor made): the same
        # values as resampling to rec.uv at this size with the 4-texel gutter, without rasterising.
        return np.asarray(self.fs.resample_texture(np.ascontiguousarray(img[..., :3]), self.rec.uv,
                                                   self._tri32, self.layout.raster, 0.0))

    def subject_texture(self, i: int) -> np.ndarray:
        if i not in self._textures:
            self._textures[i] = self._resize(_images.read_image(self.rec.bundle.texture_file(i)))
        return self._textures[i]

    def mean_texture(self) -> np.ndarray:
        if self._mean is None:
            self._mean = self._resize(_images.read_image(self.rec.bundle.mean_texture_file))
        return self._mean

    def region_mask(self, region: str) -> np.ndarray:
        if region not in self._masks:
            uv = self.rec.uv[self.rec.landmark_vertices]
            mask = np.zeros((self.size, self.size), bool)
            for part in REGION_PARTS[region]:
                ids = [i for i, r in enumerate(self.landmark_region) if r == part]
                px = np.column_stack([uv[ids, 0] * self.size - 0.5, (1.0 - uv[ids, 1]) * self.size - 0.5])
                hull = convex_hull(px)
                c = hull.mean(axis=0)
                hull = c + REGION_GROWTH[region] * (hull - c)
                mask |= polygon_mask(hull, self.size, self.size)
            self._masks[region] = mask & self.layout.interior
        return self._masks[region]

    @functools.cached_property
    def forehead_index(self) -> np.ndarray:
        """Flat indices of the forehead patch's texels (read-only), the patch the skin-tone
        bases were measured on: skin_tone.forehead_triangles, here on the mean face."""
        rec = self.rec
        tris = _tone.forehead_triangles(rec.mean, rec.triangles, rec.landmark_vertices,
                                        rec.model.landmark_names, self.landmark_region)
        i = np.flatnonzero(np.isin(self.layout.triangle, tris) & self.layout.inside)
        i.setflags(write=False)
        return i

    @functools.cached_property
    def forehead_mask(self) -> np.ndarray:
        """The forehead patch's texels (size by size bool, read-only): :attr:`forehead_index`."""
        mask = np.zeros(self.size * self.size, bool)
        mask[self.forehead_index] = True
        mask = mask.reshape(self.size, self.size)
        mask.setflags(write=False)
        return mask

    # ---- search (Eq. 6)
    def candidates(self, gender: str, ethnicity: str) -> list[int]:
        c = [i for i, s in enumerate(self.train) if s["gender"] == gender and s["ethnicity"] == ethnicity]
        if not c:
            raise ValueError(f"no training subjects are {gender} and {ethnicity}")
        return c

    def search(self, landmarks3d: np.ndarray, gender: str, ethnicity: str, skin_tone: int) -> dict:
        """Per region: candidates ranked by P(LM|I) x P(T|I), best first."""
        m = self.rec.model
        psi = np.asarray(m.skin_tone_likelihood)
        if not 0 <= skin_tone < psi.shape[1]:
            raise ValueError(f"skin tone must be 0..{psi.shape[1] - 1}, got {skin_tone}")
        cand = self.candidates(gender, ethnicity)
        subj = np.asarray(m.subject_landmarks)
        out = {}
        for reg in m.regions:
            ids = list(reg.landmarks)
            cols = np.concatenate([[3 * i, 3 * i + 1, 3 * i + 2] for i in ids])
            comp = np.asarray(reg.pca.components)
            mean = np.asarray(reg.pca.mean)
            q = comp @ (landmarks3d[ids].ravel() - mean)
            b = (subj[np.ix_(cand, cols)] - mean) @ comp.T
            d2 = ((b - q) ** 2).sum(axis=1)
            h2 = max(float(np.median(d2)), 1e-12)
            p_lm = np.exp(-(d2 - d2.min()) / (2.0 * h2))
            p_lm /= p_lm.sum()
            p_t = psi[cand, skin_tone]
            score = p_lm * p_t
            order = np.argsort(-score, kind="stable")
            out[reg.name] = [{"subject": int(cand[k]), "subject_id": self.train[cand[k]]["subject_id"],
                              "score": float(score[k]), "p_landmarks": float(p_lm[k]),
                              "p_tone": float(p_t[k]), "distance": float(np.sqrt(d2[k]))}
                             for k in order]
        return out

    # ---- synthesis
    def blend_regions(self, landmarks3d: np.ndarray, gender: str, ethnicity: str,
                      skin_tone: int):
        """Section 7.1 as the paper has it: each region's best subject (Eq. 6) Poisson-blended
        into the outline's, in BLEND_ORDER. (size by size by 3 float32 0..1, report)."""
        ranking = self.search(landmarks3d, gender, ethnicity, skin_tone)
        best = {r: ranking[r][0] for r in ranking}
        img = self.subject_texture(best["outline"]["subject"]).copy()
        valid = self.layout.valid
        for region in BLEND_ORDER:
            guide = self.subject_texture(best[region]["subject"])
            img = np.asarray(self.fs.poisson_blend(img, guide, self.region_mask(region), valid))
        img = np.clip(img, 0.0, 1.0).astype(np.float32)
        report = {"method": "region search (Eq. 6) + Poisson blending", "size": self.size,
                  "skin_tone": skin_tone, "base_region": "outline",
                  "regions": {r: {k: (round(v, 6) if isinstance(v, float) else v)
                                  for k, v in best[r].items()} for r in best},
                  "candidates": len(ranking["outline"])}
        return img, report

    def synthesize(self, landmarks3d: np.ndarray, gender: str, ethnicity: str, skin_tone: int):
        """The human texture (size by size by 3, 0..1) and the report of the choices:
        blend_regions, then the chosen swatch sets the skin (issue 14; skin_tone.transfer_tone
        moves the forehead onto the skin-tone base)."""
        img, report = self.blend_regions(landmarks3d, gender, ethnicity, skin_tone)
        swatch = np.asarray(self.rec.model.skin_tones.means)[skin_tone]
        img, tone = _tone.transfer_tone(img, self.forehead_index, self.layout.valid, swatch,
                                        self.fs, self.layout.valid_index)
        report["method"] += " + skin-tone transfer"
        report["tone_transfer"] = tone.as_dict()
        return img, report

    def _transfer(self, base: np.ndarray, detail: np.ndarray) -> np.ndarray:
        """Poisson transfer of ``detail``'s gradients onto ``base`` over the whole layout interior,
        the base fixed on the border: the solution is base + detail − h with h harmonic inside and
        equal to ``detail`` on the border. h is smooth, so it is solved at 1/4 resolution (by
        the same native Poisson solver with zero guidance) and upsampled bilinearly."""
        interior = self.layout.interior & self.layout.inside
        f = 4 if self.size >= 256 and self.size % 4 == 0 else 1
        n = self.size // f
        c = detail.shape[2]
        small = detail.reshape(n, f, n, f, c).mean(axis=(1, 3)).astype(np.float32)
        small_mask = interior.reshape(n, f, n, f).all(axis=(1, 3))
        small_valid = self.layout.valid.reshape(n, f, n, f).any(axis=(1, 3))
        h = np.asarray(self.fs.poisson_blend(np.ascontiguousarray(small), np.zeros_like(small),
                                             small_mask, small_valid))
        if f > 1:
            h = _upsample(h, f)
        out = base.copy()
        out[interior] = (base + detail - h)[interior]
        return out

    def cartoon_texture(self, human: np.ndarray, cs_texture: np.ndarray, weight: float,
                        color: str) -> np.ndarray:
        """Section 7.2: human detail (gradients of human and of human − mean) onto the CS-face."""
        _options.CARTOON_COLOR.check(color)
        (weight,) = _options.check_weights([weight])
        return self._cartoon_on(human, self._resize(cs_texture), weight, color)

    def cartoon_texture_multi(self, human: np.ndarray, textures, color: str) -> np.ndarray:
        """Several CS-faces (issue 17): ``textures`` a list of (CS texture, weight), the weights
        summing to W <= 1. The base is the weighted mean of the CS textures (sum_k w_k tex_k / W,
        in RGB) and the human detail enters with 1 - W, as for one CS-face of weight W; a
        single texture gives exactly ``cartoon_texture``."""
        _options.CARTOON_COLOR.check(color)
        textures = list(textures)
        if not textures:
            raise ValueError("a cartoon texture blend needs at least one CS texture")
        weights = _options.check_weights([w for _t, w in textures])
        total = sum(weights)
        if len(textures) == 1:
            return self.cartoon_texture(human, textures[0][0], weights[0], color)
        base = None
        for (tex, _w), w in zip(textures, weights):
            k = w / total if total > 0.0 else 1.0 / len(textures)
            t = k * self._resize(tex).astype(np.float32)
            base = t if base is None else base + t
        return self._cartoon_on(human, base.astype(np.float32), min(total, 1.0), color)

    def _cartoon_on(self, human: np.ndarray, cs: np.ndarray, weight: float,
                    color: str) -> np.ndarray:
        """Section 7.2 onto the CS base ``cs`` (already at this size)."""
        mean = self.mean_texture()
        k = 1.0 - weight
        if color == "rgb":
            out = self._transfer(cs, (k * (human - mean)).astype(np.float32))
            return np.clip(out, 0.0, 1.0).astype(np.float32)
        m_hsv = getattr(self, "_mean_hsv", None)
        if m_hsv is None or m_hsv.shape[:2] != mean.shape[:2]:
            m_hsv = self._mean_hsv = rgb_to_hsv(mean.astype(np.float32))
        c_hsv, h_hsv = rgb_to_hsv(cs.astype(np.float32)), rgb_to_hsv(human.astype(np.float32))
        sv = self._transfer(c_hsv[..., 1:].astype(np.float32),
                            (k * (h_hsv[..., 1:] - m_hsv[..., 1:])).astype(np.float32))
        out_hsv = np.concatenate([c_hsv[..., :1], np.clip(sv, 0.0, 1.0)], axis=-1)
        return hsv_to_rgb(out_hsv).astype(np.float32)


def _upsample(img: np.ndarray, f: int) -> np.ndarray:
    """Bilinear upsampling by an integer factor (texel centres aligned)."""
    n = img.shape[0]
    pos = (np.arange(n * f) + 0.5) / f - 0.5
    i0 = np.clip(np.floor(pos).astype(int), 0, n - 1)
    i1 = np.clip(i0 + 1, 0, n - 1)
    w = np.clip(pos - np.floor(pos), 0, 1)
    w = np.where(pos < 0, 0.0, w)
    rows = img[i0] * (1 - w)[:, None, None] + img[i1] * w[:, None, None]
    return rows[:, i0] * (1 - w)[None, :, None] + rows[:, i1] * w[None, :, None]
