"""Style-shifted held-out sketch sets for the landmark detector (issue 15), bpy-free.

Each set holds the 30 held-out subjects drawn in a style the detector never saw in training.
Two kinds:

* **renderer sets** are drawn by Blender from a style table of :mod:`..building.sketches`
  (``creases``: crease angle 160–166°, no outer lip border, the face filling 35–50 % of the
  width);
* **transform sets** are image transforms (numpy / scipy) of the ``heldout`` renders, with the
  true points moved along where the transform moves the picture:

  ===========  ===========================================================================
  ``thick``    lines thickened by a grey erosion with a disk of radius 1.5–3 px (at 1024 px)
  ``broken``   strokes broken into dashes: the ink where a smooth noise field (σ 3 px at 1024
               px) is below its 30–45 % quantile is erased
  ``hair``     15–30 hair strands (quadratic Bézier curves) falling from 0.8–1.4 IOD above the
               brows to 0.1–0.4 IOD above them, across the forehead
  ``scan``     pencil on toned paper: ink × 0.55–0.8 with a grain, paper 0.80–0.92 with a
               low-frequency tone, blur σ 0.6–1.0 px, noise σ 0.015–0.03, a margin of 5–20 %
               of the side on each side, a rotation by ±(3–9)°, JPEG quality 35–60
  ``sketchy``  overdrawn strokes: the drawing traced a second time, displaced by a smooth
               field (8 cells across) of 1.5–3.5 px at 1024 px, with 45–85 % of the ink
  ``warp``     loose proportions: the drawing bent by a smooth displacement field (6 cells
               across) of 0.03–0.06 IOD, the true points moved along
  ===========  ===========================================================================

``sketchy`` and ``warp`` were added later (issue 15): none of these styles is used in training
(the detector learns from the ``train`` renders alone; an image-space augmentation of those with
clutter strokes, gaps, paper tone and small rotations was measured and not kept).

Each item's transform draws from ``np.random.default_rng(SeedSequence([seed,
TRANSFORM_CODE[name], index]))``; the same inputs give byte-identical PNGs. A transform set is
cached in ``sketches/heldout_<name>/`` with a manifest (the ``facesketch.sketch_set`` format of
:mod:`..building.sketches`, ``"transform"`` naming what was done) whose key hashes the source
set's key, the transform, the seed and this module's source.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
from pathlib import Path
from typing import Callable

import numpy as np

from ..core import images as _images
from ..core import landmark_file as _lf
from ..building import model_folder as _folder

#: Renderer styles (sketches.STYLES) evaluated as style-shifted sets.
RENDERER_SETS = ("creases",)
#: Image transforms of the heldout renders.
TRANSFORM_CODE = {"thick": 11, "broken": 12, "hair": 13, "scan": 14, "sketchy": 15, "warp": 16}
TRANSFORM_SETS = tuple(TRANSFORM_CODE)
#: Every set evaluate --detector reports: the in-style held-out set first.
ALL_SETS = ("heldout",) + RENDERER_SETS + TRANSFORM_SETS
REFERENCE_SIZE = 1024


def _rng(name: str, seed: int, index: int) -> np.random.Generator:
    if name not in TRANSFORM_CODE:
        raise ValueError(f"unknown sketch transform {name!r} (expected one of "
                         f"{', '.join(TRANSFORM_CODE)})")
    return np.random.default_rng(np.random.SeedSequence([int(seed), TRANSFORM_CODE[name],
                                                         int(index)]))


def _disk(r: int) -> np.ndarray:
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return x * x + y * y <= r * r + 0.5


def _eye_dist(points: np.ndarray) -> float:
    return float(np.linalg.norm(points[0:8].mean(0) - points[8:16].mean(0)))


def thick(lum: np.ndarray, points: np.ndarray, rng: np.random.Generator):
    """Lines thickened: grey erosion of the luminance (H by W) with a disk."""
    from scipy import ndimage

    r = max(1, int(round(rng.uniform(1.5, 3.0) * lum.shape[1] / REFERENCE_SIZE)))
    return ndimage.grey_erosion(lum, footprint=_disk(r)), points


def broken(lum: np.ndarray, points: np.ndarray, rng: np.random.Generator):
    """Strokes broken into dashes where a smooth noise field is low."""
    from scipy import ndimage

    s = 3.0 * lum.shape[1] / REFERENCE_SIZE
    noise = ndimage.gaussian_filter(rng.standard_normal(lum.shape), s)
    ink = 1.0 - lum
    inked = ink > 0.1
    cut = np.quantile(noise[inked], rng.uniform(0.30, 0.45)) if inked.any() else -np.inf
    return 1.0 - np.where(noise < cut, 0.0, ink), points


def _strokes(shape, curves: list[np.ndarray], width_px: float) -> np.ndarray:
    """Ink (H by W, 0..1) of polylines (each #P by 2 pixels) drawn ``width_px`` wide."""
    from scipy import ndimage

    h, w = shape
    acc = np.zeros(shape, bool)
    for c in curves:
        seg = np.linalg.norm(np.diff(c, axis=0), axis=1)
        n = max(2, int(4 * seg.sum()))
        t = np.concatenate([[0], np.cumsum(seg)])
        u = np.linspace(0, t[-1], n)
        x = np.interp(u, t, c[:, 0])
        y = np.interp(u, t, c[:, 1])
        i, j = np.floor(y).astype(int), np.floor(x).astype(int)
        ok = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        acc[i[ok], j[ok]] = True
    r = max(0, int(round(0.5 * (width_px - 1))))
    if r:
        acc = ndimage.binary_dilation(acc, _disk(r))
    return ndimage.gaussian_filter(acc.astype(float), 0.5)


def hair(lum: np.ndarray, points: np.ndarray, rng: np.random.Generator):
    """Hair strands over the forehead, from above the hairline down to just above the brows."""
    d = _eye_dist(points)
    brows = points[16:36]
    top = brows[:, 1].min()
    x0, x1 = brows[:, 0].min() - 0.3 * d, brows[:, 0].max() + 0.3 * d
    curves = []
    t = np.linspace(0, 1, 24)[:, None]
    for _ in range(int(rng.integers(15, 31))):
        a = np.array([rng.uniform(x0, x1), top - rng.uniform(0.8, 1.4) * d])
        b = np.array([a[0] + rng.uniform(-0.4, 0.4) * d, top - rng.uniform(0.1, 0.4) * d])
        c = 0.5 * (a + b) + np.array([rng.uniform(-0.3, 0.3) * d, 0.0])
        curves.append((1 - t) ** 2 * a + 2 * (1 - t) * t * c + t ** 2 * b)
    width = max(1.0, rng.uniform(1.2, 2.5) * lum.shape[1] / REFERENCE_SIZE)
    return np.minimum(lum, 1.0 - _strokes(lum.shape, curves, width)), points


def scan(lum: np.ndarray, points: np.ndarray, rng: np.random.Generator):
    """Pencil on toned paper, scanned: faint grainy ink, paper tone, blur, noise, a margin, a
    rotation and JPEG compression. The points follow the margin and the rotation."""
    from PIL import Image as _PIL
    from scipy import ndimage

    h, w = lum.shape
    ink = (1.0 - lum) * rng.uniform(0.55, 0.8)
    ink *= np.clip(1.0 + 0.3 * ndimage.gaussian_filter(rng.standard_normal(lum.shape), 1.0)
                   / 0.28, 0.2, 1.6)
    m = [int(round(rng.uniform(0.05, 0.2) * s)) for s in (w, w, h, h)]  # left right top bottom
    H, W = h + m[2] + m[3], w + m[0] + m[1]
    big = np.zeros((H, W))
    big[m[2]:m[2] + h, m[0]:m[0] + w] = ink
    ang = math.radians(rng.uniform(3.0, 9.0) * (1 if rng.random() < 0.5 else -1))
    c = np.array([W / 2.0, H / 2.0])
    rot = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
    # output pixel centre q (x, y) samples input at rot^T (q - c) + c (pixel centres at +0.5)
    inv = rot.T
    mat = inv[::-1, ::-1]  # (row, col) order
    q_c = c[::-1] - 0.5
    offset = q_c - mat @ q_c
    big = ndimage.affine_transform(big, mat, offset=offset, order=1, cval=0.0)
    pts = (points + np.array([m[0], m[2]]) - c) @ rot.T + c
    paper = rng.uniform(0.80, 0.92) + 0.03 * ndimage.zoom(
        rng.standard_normal((4, 4)), (H / 4, W / 4), order=3)[:H, :W]
    out = paper * (1.0 - np.clip(big, 0, 1))
    out = ndimage.gaussian_filter(out, rng.uniform(0.6, 1.0))
    out += rng.normal(0.0, rng.uniform(0.015, 0.03), out.shape)
    u8 = np.clip(np.round(out * 255), 0, 255).astype(np.uint8)
    buf = io.BytesIO()
    _PIL.fromarray(u8, "L").save(buf, "JPEG", quality=int(rng.integers(35, 61)))
    buf.seek(0)
    return np.asarray(_PIL.open(buf).convert("L"), np.float64) / 255.0, pts


def _smooth_field(shape, cells: int, rng: np.random.Generator) -> np.ndarray:
    """A smooth random field (H by W, unit-ish amplitude): a cells by cells normal grid, cubic."""
    from scipy import ndimage

    h, w = shape
    g = rng.standard_normal((cells, cells))
    return ndimage.zoom(g, (h / cells + 1e-9, w / cells + 1e-9), order=3)[:h, :w]


def sketchy(lum: np.ndarray, points: np.ndarray, rng: np.random.Generator):
    """Overdrawn strokes: the drawing traced a second time, displaced by a smooth field of
    1.5–3.5 px (at 1024) and drawn with 45–85 % of the ink, over the first."""
    from scipy import ndimage

    h, w = lum.shape
    amp = rng.uniform(1.5, 3.5) * w / REFERENCE_SIZE
    dx = amp * _smooth_field(lum.shape, 8, rng)
    dy = amp * _smooth_field(lum.shape, 8, rng)
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    second = ndimage.map_coordinates(1.0 - lum, [yy + dy, xx + dx], order=1, cval=0.0)
    return np.minimum(lum, 1.0 - rng.uniform(0.45, 0.85) * second), points


def warp(lum: np.ndarray, points: np.ndarray, rng: np.random.Generator):
    """Loose proportions: the whole drawing bent by a smooth displacement field of 0.03–0.06
    IOD (about 6 cells across the image); the points move with the picture."""
    from scipy import ndimage

    h, w = lum.shape
    amp = rng.uniform(0.03, 0.06) * _eye_dist(points)
    dx = amp * _smooth_field(lum.shape, 6, rng)
    dy = amp * _smooth_field(lum.shape, 6, rng)
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    # output pixel (x, y) shows the input at (x + dx, y + dy)
    out = 1.0 - ndimage.map_coordinates(1.0 - lum, [yy + dy, xx + dx], order=1, cval=0.0)
    # a point p moves to q with q + d(q) = p (fixed-point iterations; |∇d| << 1)
    q = np.asarray(points, float).copy()
    for _ in range(6):
        c = [np.clip(q[:, 1] - 0.5, 0, h - 1), np.clip(q[:, 0] - 0.5, 0, w - 1)]
        d = np.stack([ndimage.map_coordinates(dx, c, order=1),
                      ndimage.map_coordinates(dy, c, order=1)], 1)
        q = points - d
    return out, q


TRANSFORMS: dict[str, Callable] = {"thick": thick, "broken": broken, "hair": hair, "scan": scan,
                                   "sketchy": sketchy, "warp": warp}


def apply(name: str, lum: np.ndarray, points: np.ndarray, seed: int, index: int):
    """(luminance H' by W' in 0..1, #L by 2 points) of transform ``name`` of one sketch
    (luminance H by W, points in its pixels); deterministic in (name, seed, index)."""
    rng = _rng(name, seed, index)
    out, pts = TRANSFORMS[name](np.asarray(lum, np.float64), np.asarray(points, float), rng)
    return np.clip(out, 0.0, 1.0), np.asarray(pts, float)


def _key(source_key: str, name: str, seed: int) -> str:
    h = hashlib.sha256()
    h.update(json.dumps([source_key, name, int(seed)]).encode())
    h.update(Path(__file__).read_bytes())
    return h.hexdigest()


def transform_set(source_dir: Path, name: str, out_dir: Path, seed: int = 0,
                  progress=None) -> dict:
    """Write transform ``name`` of every item of the sketch set in ``source_dir`` to
    ``out_dir`` (PNG + landmark file + manifest.json; cached by key) and return the manifest."""
    from ..building import sketches as _sk

    src = _sk.load_sketch_set(source_dir)
    key = _key(src["key"], name, seed)
    out_dir = Path(out_dir)
    try:
        old = _sk.load_sketch_set(out_dir)
        if old.get("key") == key and all((out_dir / it["image"]).is_file()
                                         for it in old["items"]):
            return old
    except (OSError, ValueError):
        pass
    out_dir.mkdir(parents=True, exist_ok=True)
    items = []
    for k, it in enumerate(src["items"]):
        lf = _lf.read(source_dir / it["landmarks"])
        img = _images.read_image(source_dir / it["image"])
        lum = img[..., 0] if img.ndim == 3 else img
        out, pts = apply(name, lum, np.asarray(lf.points, float), seed, k)
        _images.write_image(np.round(out * 255) / 255, out_dir / it["image"])
        doc = lf.to_json()
        doc["image"] = dict(doc["image"], width=int(out.shape[1]), height=int(out.shape[0]))
        doc["points"] = [[float(x), float(y)] for x, y in pts]
        if (out.shape[1], out.shape[0]) != (lf.width, lf.height):
            doc.pop("camera", None)  # the margin moved the principal point
        _lf.write_text_file(out_dir / it["landmarks"], _lf.dumps(doc))
        items.append(dict(it, style=dict(it["style"], transform=name)))
    manifest = dict(src, key=key, style=f"{src['style']}+{name}", transform=name,
                    items=items, count=len(items))
    _lf.write_text_file(out_dir / _sk.MANIFEST, json.dumps(manifest, indent=1) + "\n")
    if progress:
        progress(f"sketches: wrote {out_dir} ({len(items)} {name} transforms)")
    return manifest


def sketch_sets(model_dir: Path, blender=None, progress=print) -> dict[str, tuple[Path, dict]]:
    """Every set of ALL_SETS: name -> (directory, manifest), rendering or transforming what is
    not cached (one Blender process)."""
    from ..building import sketches as _sk

    folder = _folder.of(model_dir)
    out = {}
    for name in ("heldout",) + RENDERER_SETS:
        d = folder.sketches("heldout" if name == "heldout" else f"heldout_{name}")
        out[name] = (d, _sk.render_sketch_set(model_dir, "heldout", d, variants=1, seed=0,
                                              blender=blender, jobs=1, style=name,
                                              progress=progress))
    for name in TRANSFORM_SETS:
        d = folder.sketches(f"heldout_{name}")
        out[name] = (d, transform_set(out["heldout"][0], name, d, progress=progress))
    return out
