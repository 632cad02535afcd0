"""A mesh drawn front-on as a pen line drawing, in numpy (bpy-free), for the landmark detector.

Orthographic camera looking along -Z (the face looks toward +Z, +Y up). Pixel ``(px, py)``
(origin top-left, y down) of a :class:`FrontView` shows the model point
``x = (px - cx) / scale + x0``, ``y = -(py - cy) / scale + y0``.

The drawing imitates the detector's training sketches (:mod:`facesketch.building.sketches`: dark
Freestyle lines on white): the triangles are rasterised back to front (the native UV
rasteriser, later triangles win: a painter's z-buffer), then a pixel is ink where, against a
4-neighbour,

* one is background (silhouette) or faces away from the camera (a hole: eye or mouth openings),
* the depth jumps by more than the surface's slope explains (occluding contours: the jaw over the
  neck, the nose wings, lids over the eyes),
* the normals differ by more than ``crease_deg`` (creases: lip line, lid folds),
* the texture's luminance changes sharply (painted brows, lids, lips), when there is a texture.

Lines are thickened to about ``line_px`` and lightly smoothed; the surface gets a faint Lambert
shading (``shade``, 0 = pure line drawing).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import native as _native
from . import nonrigid as _nr


@dataclass
class FrontView:
    """The pixel <-> model mapping of a front render (see the module doc)."""

    size: int
    scale: float       # pixels per model unit (mm)
    x0: float          # model point at the pixel (cx, cy)
    y0: float

    @property
    def centre(self) -> float:
        return self.size / 2.0

    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """Model x, y (N by 2 or N by 3) to pixels (N by 2)."""
        xy = np.asarray(xy, np.float64)
        c = self.centre
        return np.stack([(xy[:, 0] - self.x0) * self.scale + c,
                         c - (xy[:, 1] - self.y0) * self.scale], 1)

    def to_model(self, px: np.ndarray) -> np.ndarray:
        """Pixels (N by 2) to model x, y (N by 2)."""
        px = np.asarray(px, np.float64)
        c = self.centre
        return np.stack([(px[:, 0] - c) / self.scale + self.x0,
                         -(px[:, 1] - c) / self.scale + self.y0], 1)

    def to_json(self) -> dict:
        return {"projection": "orthographic, looking along -Z", "size": self.size,
                "pixels_per_mm": self.scale, "centre_mm": [self.x0, self.y0]}


@dataclass
class Render:
    image: np.ndarray      # size by size float32 0..1 (1 = paper)
    depth: np.ndarray      # size by size, model z of the visible surface (-inf: background)
    triangle: np.ndarray   # size by size, visible triangle or -1
    view: FrontView
    front: np.ndarray = None  # size by size, the visible triangle faces the camera


def frame(vertices: np.ndarray, size: int, fraction: float = 0.8) -> FrontView:
    """A view showing the whole mesh (its larger x/y extent spans ``fraction`` of the image)."""
    v = np.asarray(vertices, np.float64)
    lo, hi = v[:, :2].min(0), v[:, :2].max(0)
    ext = max(float((hi - lo).max()), 1e-9)
    mid = (lo + hi) / 2
    return FrontView(size, fraction * size / ext, float(mid[0]), float(mid[1]))


def _neighbour_pairs(a: np.ndarray):
    """(a[p], a[q]) for every horizontal and vertical pixel pair p, q."""
    return ((a[:, :-1], a[:, 1:]), (a[:-1, :], a[1:, :]))


def render_front(vertices: np.ndarray, triangles: np.ndarray, view: FrontView,
                 corner_uv: np.ndarray | None = None, texture: np.ndarray | None = None,
                 line_px: float = 2.0, crease_deg: float = 40.0, shade: float = 0.08,
                 keep: np.ndarray | None = None) -> Render:
    """Draw the mesh (``vertices`` #V by 3, ``triangles`` #F by 3; optional ``corner_uv``
    #F by 3 by 2 and ``texture`` H by W by 3) as seen by ``view``. ``keep`` (#F bool),
    when given, keeps only those triangles (the rest is paper)."""
    fs = _native.load()
    v = np.asarray(vertices, np.float64)
    f = np.asarray(triangles, np.int64)
    n = view.size
    px = view.to_pixels(v)
    order = np.argsort(v[f].mean(1)[:, 2], kind="stable")  # back to front: the front wins
    uv = np.stack([px[:, 0] / n, 1.0 - px[:, 1] / n], 1)
    raster = fs.UvRaster(np.ascontiguousarray(uv), np.ascontiguousarray(f[order], np.int32),
                         n, n, 0)
    tri_s = np.asarray(raster.triangle)
    inside = np.asarray(raster.inside) & (tri_s >= 0)
    tri = np.where(inside, order[np.maximum(tri_s, 0)], -1)
    bary = np.asarray(raster.barycentric, np.float64)
    fn = _nr.tri_normals(v, f)
    fg = tri >= 0
    if keep is not None:
        fg &= np.asarray(keep, bool)[np.maximum(tri, 0)]
        tri = np.where(fg, tri, -1)
    # the per-pixel values only where a kept triangle is visible (the rest is paper)
    sel = np.flatnonzero(fg)
    ts = tri.ravel()[sel]
    bs = bary.reshape(-1, 3)[sel]

    def image(vals, fill, dtype=np.float64):
        out = np.full((n * n,) + vals.shape[1:], fill, dtype)
        out[sel] = vals
        return out.reshape((n, n) + vals.shape[1:])

    depth = image(np.einsum("nj,nj->n", bs, v[f[ts], 2]), -np.inf)
    fnt = fn[ts]
    front = image(fnt[:, 2] > 0.0, False, bool)
    pix_mm = 1.0 / view.scale
    # slope of the visible surface (mm of depth per pixel), capped for grazing triangles
    slope = image(np.hypot(fnt[:, 0], fnt[:, 1]) / np.maximum(np.abs(fnt[:, 2]), 0.05) * pix_mm,
                  0.0)
    ink = np.zeros((n, n), bool)
    nrm = image(fnt, 0.0)
    cos_crease = np.cos(np.radians(crease_deg))
    lum = None
    if texture is not None and corner_uv is not None:
        tex = np.asarray(texture, np.float32)
        cuv = np.asarray(corner_uv, np.float64)
        uvp = np.einsum("nj,njc->nc", bs, cuv[ts])
        th, tw = tex.shape[:2]
        xs = np.clip((uvp[:, 0] % 1.0) * tw, 0, tw - 1).astype(np.int64)
        ys = np.clip((1.0 - uvp[:, 1] % 1.0) * th, 0, th - 1).astype(np.int64)
        rgb = tex[ys, xs]
        lum = image(rgb @ np.asarray([0.299, 0.587, 0.114], np.float32), 1.0, np.float32)
    lum_pairs = _neighbour_pairs(lum) if lum is not None else (None, None)
    dz = np.nan_to_num(depth, neginf=-1e30)
    for (a, b), (fa, fb), (da, db), (sa, sb), (na, nb), (ta, tb), lp, (za, zb) in zip(
            _neighbour_pairs(ink), _neighbour_pairs(front), _neighbour_pairs(depth),
            _neighbour_pairs(slope), _neighbour_pairs(nrm), _neighbour_pairs(tri), lum_pairs,
            _neighbour_pairs(dz)):
        edge = fa != fb  # silhouette or front/back boundary
        both = fa & fb
        with np.errstate(invalid="ignore"):
            jump = np.abs(da - db) > 3.0 * np.minimum(sa, sb) + 2.0 * pix_mm + 1.0
        edge |= both & jump
        edge |= both & (ta != tb) & ((na * nb).sum(-1) < cos_crease)
        if lp is not None:
            edge |= both & (np.abs(lp[0] - lp[1]) > 0.18)
        # ink on the nearer pixel of the pair
        near_a = za >= zb
        a |= edge & near_a
        b |= edge & ~near_a
    # thicken to about line_px and smooth
    r = max(int(round(line_px / 2.0)), 1)
    thick = ink.copy()
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            if dx * dx + dy * dy <= r * r + r:
                thick |= np.roll(np.roll(ink, dy, 0), dx, 1)
    light = np.asarray([0.3, 0.4, 1.0])
    light /= np.linalg.norm(light)
    lam = np.clip(np.abs(nrm @ light), 0.0, 1.0)
    img = np.where(front, 1.0 - shade * (1.0 - lam), 1.0)
    img = np.where(thick, 0.0, img).astype(np.float32)
    k = np.asarray([0.25, 0.5, 0.25], np.float32)
    img = np.apply_along_axis(lambda row: np.convolve(row, k, "same"), 1, img)
    img[:, 0], img[:, -1] = img[:, 1], img[:, -2]
    img = (img[:-2] * 0.25 + img[1:-1] * 0.5 + img[2:] * 0.25)
    img = np.concatenate([img[:1], img, img[-1:]]).astype(np.float32)
    return Render(img, depth, tri, view, front)


def lift(render: Render, vertices: np.ndarray, triangles: np.ndarray,
         points_px: np.ndarray, search_px: int = 6):
    """The surface points (N by 3) under pixels ``points_px`` (N by 2): the visible surface at
    the pixel, else at the nearest covered pixel within ``search_px`` (a point on the
    silhouette; surfaces facing away, such as the inside of the head seen through an eye
    opening, do not count); ``ok`` (N bool) is False where there is none."""
    v = np.asarray(vertices, np.float64)
    n = render.view.size
    pts = np.asarray(points_px, np.float64)
    xy = render.view.to_model(pts)
    out = np.zeros((len(pts), 3))
    ok = np.zeros(len(pts), bool)
    for i, (x, y) in enumerate(pts):
        ix, iy = int(np.floor(x)), int(np.floor(y))
        best = None
        for rad in range(0, search_px + 1):
            y0, y1 = max(iy - rad, 0), min(iy + rad + 1, n)
            x0, x1 = max(ix - rad, 0), min(ix + rad + 1, n)
            if y0 >= y1 or x0 >= x1:
                continue
            win = render.triangle[y0:y1, x0:x1] >= 0
            if render.front is not None:  # not the inside of the head seen through a hole
                win = win & render.front[y0:y1, x0:x1]
            if win.any():
                # the nearest surface toward the camera within 2 px more: a point on a lid
                # over a deep socket takes the lid
                y0, y1 = max(iy - rad - 2, 0), min(iy + rad + 3, n)
                x0, x1 = max(ix - rad - 2, 0), min(ix + rad + 3, n)
                win = render.triangle[y0:y1, x0:x1] >= 0
                if render.front is not None:
                    win = win & render.front[y0:y1, x0:x1]
                yy, xx = np.nonzero(win)
                j = int(np.argmax(render.depth[y0:y1, x0:x1][yy, xx]))
                best = (yy[j] + y0, xx[j] + x0)
                break
        if best is None:
            continue
        ok[i] = True
        by, bx = best
        p = xy[i] if (by, bx) == (iy, ix) else render.view.to_model(
            np.asarray([[bx + 0.5, by + 0.5]]))[0]
        out[i] = (p[0], p[1], render.depth[by, bx])
    del triangles, v
    return out, ok
