#!/usr/bin/env python3
"""Sculpt and paint the six bundled cartoon-style faces (CS-faces, paper section 6.2/7.2, Fig. 7).

Each CS-face is the face template deformed by smooth, landmark-anchored warps (radial falloffs
around landmark handles, monotone 1D stretches and a star-shaped jaw warp; every warp has a
positive-determinant Jacobian by construction and the result is symmetrised through the template's
mirror table), plus a texture painted procedurally in the template's UV chart (flat colours and
gradients; feature shapes placed from the 83 landmarks). Nothing is taken from the MakeHuman skins.

Writes ``data/cartoon/<name>/{face.obj, face.mtl, texture.png}`` (template topology, vertex order
and UVs; 512 by 512 texture) and the preview ``docs/cartoon_faces.png``.

Run from the repository root:  build/venv/bin/python tools/make_cartoon_faces.py
            [--out DIR] [--preview PNG | --no-preview] [--data DIR]
Deterministic: the same inputs give byte-identical files.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if str(REPO / "build" / "python") not in sys.path:
    sys.path.insert(0, str(REPO / "build" / "python"))

import numpy as np  # noqa: E402

from facesketch.core import images  # noqa: E402
from facesketch.core import landmarks83  # noqa: E402
from facesketch.core import native as native_mod  # noqa: E402
from facesketch.core import obj  # noqa: E402
from facesketch.building import template as T  # noqa: E402

TEXTURE_SIZE = 512
FACES = ("toon", "goblin", "anime", "chibi", "caricature", "elf")


# --------------------------------------------------------------------------------------------
# Smooth warps. Every warp maps the (current) vertex positions V (#V by 3) to new positions.
# --------------------------------------------------------------------------------------------

def smootherstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * t * (t * (6.0 * t - 15.0) + 10.0)


def falloff(V, centre, axes, r0, r1):
    """1 inside the ellipsoid |(x - c) / axes| <= r0, smoothly (C2) 0 beyond r1."""
    r = np.linalg.norm((V - centre) / np.asarray(axes, float), axis=1)
    return 1.0 - smootherstep((r - r0) / (r1 - r0))


def scale_about(V, centre, s, axes, r0, r1):
    """Scale by s (per axis) about centre, blended out by the falloff."""
    w = falloff(V, centre, axes, r0, r1)[:, None]
    return V + w * (np.asarray(s, float) - 1.0) * (V - centre)


def translate(V, centre, d, axes, r0, r1):
    """Move by d near centre, blended out by the falloff (|d| |grad w| < 1 keeps it injective)."""
    w = falloff(V, centre, axes, r0, r1)[:, None]
    return V + w * np.asarray(d, float)


def flatten_toward(V, centre, s_xy, s_front, axes, r0, r1, soft=3.0):
    """Shrink (s < 1) or extend (s > 1) a protruding feature: scale x/y by s_xy about centre and
    the part in front of the
    plane z = centre_z by s_front (a smooth positive part, so what lies behind is not pulled
    forward), blended out by the falloff."""
    w = falloff(V, centre, axes, r0, r1)
    out = V.copy()
    out[:, :2] = V[:, :2] + w[:, None] * (np.asarray(s_xy, float) - 1.0) * (V[:, :2] - centre[:2])
    dz = V[:, 2] - centre[2]
    front = soft * np.logaddexp(0.0, dz / soft)
    out[:, 2] = V[:, 2] - w * (1.0 - s_front) * front
    return out


def rotate_z_about(V, centre, angle, axes, r0, r1):
    """Rotate about the Z axis through centre by angle * falloff (radians)."""
    a = angle * falloff(V, centre, axes, r0, r1)
    d = V - centre
    c, s = np.cos(a), np.sin(a)
    out = V.copy()
    out[:, 0] = centre[0] + c * d[:, 0] - s * d[:, 1]
    out[:, 1] = centre[1] + s * d[:, 0] + c * d[:, 1]
    return out


def ramp(y, y0, y1):
    """0 below y0, 1 above y1, C2 in between."""
    return smootherstep((y - y0) / (y1 - y0))


def ramp_integral(y, y0, y1, n=4097):
    """Integral of ramp from -inf to y (monotone, derivative in [0, 1])."""
    grid = np.linspace(y0, y1, n)
    vals = ramp(grid, y0, y1)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (vals[1:] + vals[:-1]) * np.diff(grid))])
    inside = np.interp(y, grid, cum)
    return np.where(y > y1, cum[-1] + (y - y1), np.where(y < y0, 0.0, inside))


def star_warp(V, centre_xy, angles, gains, lower_only=True):
    """Scale every vertex along its ray from centre_xy (front view) by k(angle).

    ``angles``/``gains``: control angles (radians, atan2 of (y, x) about the centre) and gains;
    k is a smooth periodic interpolation of log(gain); vertices above the centre keep k = 1 if
    lower_only (the control gains must then reach 1 at the horizontal)."""
    from scipy.interpolate import CubicSpline

    order = np.argsort(angles)
    a = np.asarray(angles, float)[order]
    g = np.log(np.asarray(gains, float)[order])
    a = np.concatenate([a, [a[0] + 2 * np.pi]])
    g = np.concatenate([g, [g[0]]])
    spline = CubicSpline(a, g, bc_type="periodic")
    d = V[:, :2] - centre_xy
    th = np.arctan2(d[:, 1], d[:, 0])
    th = np.where(th < a[0], th + 2 * np.pi, th)
    k = np.exp(spline(th))
    if lower_only:
        k = np.where(d[:, 1] < 0, k, 1.0)
    out = V.copy()
    out[:, :2] = centre_xy + k[:, None] * d
    return out


def taubin_smooth(V, F, weight, iterations, lam=0.5, mu=-0.53):
    """Taubin (lambda/mu) smoothing with the umbrella operator, moving vertices along their
    normals only (no tangential drift, so the texture does not slide); weight (#V, 0..1) scales
    the step per vertex (0 keeps a vertex fixed). Removes small detail without shrinking."""
    from scipy import sparse

    n = len(V)
    i = np.concatenate([F[:, 0], F[:, 1], F[:, 2], F[:, 1], F[:, 2], F[:, 0]])
    j = np.concatenate([F[:, 1], F[:, 2], F[:, 0], F[:, 0], F[:, 1], F[:, 2]])
    A = sparse.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)).tocsr()
    A.data[:] = 1.0
    deg = np.asarray(A.sum(axis=1)).ravel()
    Wn = sparse.diags(1.0 / deg) @ A
    w = np.asarray(weight, float)[:, None]
    X = V.copy()
    def normals(X):
        fn = triangle_normals(X, F)
        vn = np.zeros_like(X)
        for k in range(3):
            np.add.at(vn, F[:, k], fn)
        return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)

    for _ in range(iterations):
        for step in (lam, mu):
            nrm = normals(X)
            d = ((Wn @ X - X) * nrm).sum(axis=1, keepdims=True) * nrm
            X = X + step * w * d
    return X


def hole_distance_weight(t, near, far):
    """0 on the mesh boundary (outline and openings) and within `near` mm of it, 1 beyond `far`."""
    F = t.triangles
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    u, cnt = np.unique(E, axis=0, return_counts=True)
    bverts = np.unique(u[cnt == 1])
    from scipy.spatial import cKDTree

    d, _ = cKDTree(t.vertices[bverts]).query(t.vertices)
    return smootherstep((d - near) / (far - near))


def symmetrise(V, mirror):
    R = V[mirror] * np.array([-1.0, 1.0, 1.0])
    S = 0.5 * (V + R)
    mid = mirror == np.arange(len(V))
    S[mid, 0] = 0.0
    return S


# --------------------------------------------------------------------------------------------
# The two faces
# --------------------------------------------------------------------------------------------

class Handles:
    """Landmark positions on the template, by name and region."""

    def __init__(self, t, entries):
        self.t = t
        self.entries = entries
        self.idx = {e["name"]: e["template_vertex"] for e in entries}

    def p(self, name):
        return self.t.vertices[self.idx[name]].copy()

    def region(self, region):
        return np.array([self.t.vertices[e["template_vertex"]] for e in self.entries
                         if e["region"] == region])

    def uv(self, name):
        return self.t.uv[self.idx[name]].copy()


def big_forehead(V, lift, widen, bulge) -> None:
    """In place (#V by 3 mm): stretch the head up above the brows (``lift`` = (amount, y0, y1):
    y += amount * integral of the ramp), widen it (``widen`` = (amount, y0, y1): x scaled by
    1 + amount * ramp) and push the forehead forward (``bulge`` = (mm, y0, y1, half width x,
    fade y0, fade y1)). ``y`` is a view of V's column: the widening and bulge see the lifted y."""
    y = V[:, 1]
    V[:, 1] = y + lift[0] * ramp_integral(y, lift[1], lift[2])
    V[:, 0] *= 1.0 + widen[0] * ramp(y, widen[1], widen[2])
    mm, b0, b1, half, f0, f1 = bulge
    V[:, 2] += mm * ramp(y, b0, b1) * (1.0 - smootherstep(np.abs(V[:, 0]) / half)) \
        * (1.0 - ramp(y, f0, f1))


def round_jaw(V, h) -> np.ndarray:
    """Pull the lower outline toward a circle through the temples (toon, chibi): #V by 3 mm."""
    c = np.array([0.0, 12.0])
    out_pts = h.region("outline")[:, :2] - c
    ang = np.arctan2(out_pts[:, 1], out_pts[:, 0])
    rad = np.linalg.norm(out_pts, axis=1)
    gains = (0.5 * (rad[0] + rad[-1]) / rad) ** 0.8
    lower = out_pts[:, 1] < 0
    return star_warp(V, c, list(ang[lower]) + [0.0, np.pi, 0.5 * np.pi],
                     list(gains[lower]) + [1.0, 1.0, 1.0])


def chubby_cheeks(V, out_mm, forward_mm, axes) -> np.ndarray:
    """Both cheeks moved out by ``out_mm`` and forward by ``forward_mm`` (falloff ``axes``)."""
    for sx in (-1.0, 1.0):
        V = translate(V, np.array([sx * 40.0, -22.0, 50.0]), [sx * out_mm, 0.0, forward_mm],
                      axes, 0.0, 1.0)
    return V


def region_centre(V, h, region) -> np.ndarray:
    """The mean of ``region``'s landmark vertices in ``V`` (#V by 3 mm: the template's or the
    face sculpted so far), a fresh (3,) array."""
    return V[[e["template_vertex"] for e in h.entries if e["region"] == region]].mean(axis=0)


def button_nose(V, s_xy, s_front) -> np.ndarray:
    """The nose shrunk toward the face (``s_xy`` = (x, y) scales, ``s_front`` the depth scale:
    toon, anime, chibi)."""
    return flatten_toward(V, np.array([0.0, -6.0, 76.0]), s_xy, s_front, (18.0, 22.0, 20.0),
                          0.7, 2.0)


def small_mouth(V, centre, s_xy, s_front) -> np.ndarray:
    """The mouth shrunk toward a point 2 mm behind ``centre`` (toon, anime, chibi)."""
    return flatten_toward(V, centre + [0.0, 0.0, -2.0], s_xy, s_front, (24.0, 11.0, 20.0),
                          1.0, 2.4)


def big_eyes(V, h, scale, outward, r1, on_template=True) -> np.ndarray:
    """Each eye scaled by ``scale`` (x, y, z) about its centre, the centres moved outward by the
    factor ``outward`` so the eyes stay apart (falloff out to ``r1``); the centres are the
    template's, or (``on_template`` False) those of the face sculpted so far, each eye's taken
    after the eye before it was scaled."""
    for side in ("eye_left", "eye_right"):
        ec = region_centre(h.t.vertices if on_template else V, h, side)
        ec[0] *= outward
        V = scale_about(V, ec, scale, (15.0, 11.0, 15.0), 0.6, r1)
    return V


def smooth_detail(V, t, iterations) -> np.ndarray:
    """Smooth away the human detail (orbital rims, lid folds), keeping the openings' rims."""
    return taubin_smooth(V, t.triangles, hole_distance_weight(t, 2.0, 9.0), iterations)


def cute_features(V, t, h, nose, mouth, eyes, smooth, on_template=True) -> np.ndarray:
    """The toon / anime / chibi features, in this order: a button nose (``nose`` = (s_xy,
    s_front)), a small mouth (``mouth`` = (s_xy, s_front)), big eyes (``eyes`` = (scale,
    outward, r1)), then ``smooth`` Taubin iterations and the mirror symmetrisation. The mouth and
    eye centres are the template's, or (``on_template`` False) the face's sculpted so far."""
    V = button_nose(V, *nose)
    V = small_mouth(V, region_centre(t.vertices if on_template else V, h, "mouth"), *mouth)
    V = big_eyes(V, h, *eyes, on_template=on_template)
    V = smooth_detail(V, t, smooth)
    return symmetrise(V, t.mirror)


def sculpt_toon(t, h: Handles) -> np.ndarray:
    """Big eyes, button nose, small mouth, round jaw, big round forehead."""
    V = t.vertices.copy()
    # Big forehead first (it moves the brows only a little): stretch up above the brows, widen.
    big_forehead(V, (0.30, 30.0, 75.0), (0.10, 20.0, 95.0), (9.0, 35.0, 80.0, 75.0, 100.0, 160.0))
    V = round_jaw(V, h)
    # Cheeks: a little chubbier (forward and out).
    V = chubby_cheeks(V, 2.0, 4.0, (30.0, 25.0, 30.0))
    # A button nose (mostly in depth), a small mouth, big eyes (their centres moved slightly
    # outward so they stay apart).
    return cute_features(V, t, h, nose=((0.72, 0.75), 0.45), mouth=((0.66, 0.8), 0.6),
                         eyes=((1.48, 1.48, 1.05), 1.08, 3.6), smooth=40)


def sculpt_goblin(t, h: Handles) -> np.ndarray:
    """Wide cranium, narrow pointed chin, long pointed nose, heavy brow ridge, slanted eyes,
    wide grinning mouth."""
    V = t.vertices.copy()
    y = V[:, 1]
    # Wide, tall cranium.
    V[:, 0] *= 1.0 + 0.22 * ramp(y, 25.0, 105.0)
    V[:, 1] = y + 0.12 * ramp_integral(y, 40.0, 90.0)
    # Narrow jaw: shrink x progressively below the cheekbones (det = factor > 0).
    y = V[:, 1]
    V[:, 0] *= 1.0 - 0.30 * (1.0 - ramp(y, -90.0, 5.0))
    # Pointed chin: pull the chin down and forward.
    chin = h.p("outline_7")
    V = translate(V, chin, [0.0, -11.0, 9.0], (40.0, 40.0, 40.0), 0.0, 1.2)
    # Heavy brow ridge: push the brows forward (and a little down), joined over the glabella.
    for side in ("brow_left", "brow_right"):
        bc = h.region(side).mean(axis=0)
        V = translate(V, bc + [0.0, 2.0, 0.0], [0.0, -1.5, 7.0], (26.0, 11.0, 22.0), 0.3, 1.6)
    V = translate(V, np.array([0.0, 40.0, 84.0]), [0.0, -1.0, 4.0], (18.0, 12.0, 20.0), 0.2, 1.5)
    # Long pointed nose: stretch the nose away from the face, then droop the tip.
    nb = np.array([0.0, -6.0, 80.0])
    V = flatten_toward(V, nb, (0.85, 1.0), 2.4, (15.0, 20.0, 18.0), 0.5, 1.8)
    tip = V[h.idx["nose_11"]].copy()
    V = translate(V, tip, [0.0, -7.0, 1.0], (15.0, 15.0, 15.0), 0.0, 1.3)
    # Wide mouth with raised corners (a grin).
    m = h.region("mouth")
    mc = m.mean(axis=0)
    V = scale_about(V, mc, (1.22, 1.0, 1.0), (26.0, 12.0, 22.0), 1.0, 2.2)
    for name in ("mouth_0", "mouth_6"):
        p = V[h.idx[name]].copy()
        V = translate(V, p, [0.0, 4.0, 0.0], (13.0, 13.0, 13.0), 0.0, 1.4)
    # Smaller, slanted eyes (outer corners up).
    for side, sgn in (("eye_left", 1.0), ("eye_right", -1.0)):
        ec = h.region(side).mean(axis=0)
        V = scale_about(V, ec, (0.88, 0.8, 1.0), (15.0, 10.0, 15.0), 1.1, 2.4)
        V = rotate_z_about(V, ec, sgn * np.radians(14.0), (15.0, 11.0, 15.0), 1.1, 2.6)
    return symmetrise(V, t.mirror)


def sculpt_anime(t, h: Handles) -> np.ndarray:
    """Huge eyes, a tiny nose and mouth, a small V-shaped chin, a flat smooth face."""
    V = t.vertices.copy()
    y = V[:, 1]
    V[:, 1] = y + 0.15 * ramp_integral(y, 35.0, 80.0)
    # V-shaped jaw: narrower toward the chin (x scaled by a factor in (0, 1], det > 0).
    y = V[:, 1]
    V[:, 0] *= 1.0 - 0.24 * (1.0 - ramp(y, -85.0, 0.0))
    V = translate(V, h.p("outline_7"), [0.0, 5.0, 2.0], (35.0, 30.0, 40.0), 0.0, 1.2)
    # A tiny nose, mostly flattened into the face, a tiny mouth, huge eyes a little taller than
    # wide.
    return cute_features(V, t, h, nose=((0.55, 0.62), 0.32), mouth=((0.5, 0.7), 0.55),
                         eyes=((1.62, 1.78, 1.0), 1.10, 4.0), smooth=50)


def sculpt_chibi(t, h: Handles) -> np.ndarray:
    """A big round head and forehead over a short lower face with a tiny chin; round chubby
    cheeks, big low-set eyes, a button nose and a small mouth."""
    V = t.vertices.copy()
    # Big forehead: stretch up above the brows, widen and round the upper head.
    big_forehead(V, (0.45, 30.0, 70.0), (0.16, 10.0, 90.0), (12.0, 35.0, 85.0, 80.0, 120.0, 180.0))
    V = round_jaw(V, h)
    # Short lower face: compress below the nose (dy'/dy = 1 - 0.45 ramp > 0).
    y = V[:, 1]
    V[:, 1] = y + 0.45 * ramp_integral(-y, 15.0, 60.0)
    V = chubby_cheeks(V, 3.0, 6.0, (32.0, 26.0, 30.0))
    # A button nose, a small mouth and big round eyes, centred on the shortened face.
    return cute_features(V, t, h, nose=((0.62, 0.62), 0.38), mouth=((0.55, 0.7), 0.6),
                         eyes=((1.5, 1.62, 1.0), 1.10, 3.8), smooth=50, on_template=False)


def sculpt_caricature(t, h: Handles) -> np.ndarray:
    """Strong features: a big bulbous nose, a wide square jutting jaw and chin, thick lips,
    small close-set eyes under a heavy brow, a low forehead."""
    V = t.vertices.copy()
    y = V[:, 1]
    # Low forehead: compress above the brows (dy'/dy = 1 - 0.3 ramp > 0).
    V[:, 1] = y - 0.3 * ramp_integral(y, 45.0, 90.0)
    # Wide, square jaw: widen below the mouth.
    y = V[:, 1]
    V[:, 0] *= 1.0 + 0.2 * (1.0 - ramp(y, -75.0, -15.0))
    # Jutting chin: forward and down, wide.
    V = translate(V, h.p("outline_7"), [0.0, -8.0, 11.0], (42.0, 30.0, 40.0), 0.0, 1.2)
    # Heavy brow ridge.
    for side in ("brow_left", "brow_right"):
        bc = h.region(side).mean(axis=0)
        V = translate(V, bc + [0.0, 2.0, 0.0], [0.0, -2.0, 6.0], (26.0, 11.0, 22.0), 0.3, 1.6)
    # Big nose: wider and much more prominent, then a bulbous tip.
    V = flatten_toward(V, np.array([0.0, -6.0, 80.0]), (1.28, 1.3), 1.9, (17.0, 22.0, 18.0),
                       0.5, 1.8)
    tip = V[h.idx["nose_11"]].copy()
    V = scale_about(V, tip - [0.0, 0.0, 5.0], (1.3, 1.25, 1.1), (10.0, 10.0, 10.0), 0.5, 1.8)
    # Thick lips, pushed forward.
    mc = region_centre(V, h, "mouth")
    V = scale_about(V, mc, (1.18, 1.45, 1.0), (26.0, 13.0, 22.0), 0.9, 2.2)
    V = translate(V, mc, [0.0, 0.0, 4.0], (22.0, 13.0, 20.0), 0.4, 1.5)
    # Small, close-set eyes.
    for side, sx in (("eye_left", 1.0), ("eye_right", -1.0)):
        ec = h.region(side).mean(axis=0)
        V = scale_about(V, ec, (0.78, 0.72, 1.0), (15.0, 10.0, 15.0), 1.1, 2.4)
        V = translate(V, ec, [-sx * 3.5, 0.0, 0.0], (16.0, 12.0, 16.0), 0.8, 2.2)
    return symmetrise(V, t.mirror)


def sculpt_elf(t, h: Handles) -> np.ndarray:
    """A long narrow face with a pointed chin, high cheekbones over hollow cheeks, almond eyes
    slanted up, a long straight nose, thin lips and raised brows."""
    V = t.vertices.copy()
    y = V[:, 1]
    # Longer: the lower face down (dy'/dy = 1 + 0.22 ramp), a taller forehead.
    V[:, 1] = y - 0.22 * ramp_integral(-y, 0.0, 40.0) + 0.12 * ramp_integral(y, 40.0, 90.0)
    # Narrow, tapering to a point.
    y = V[:, 1]
    V[:, 0] *= 0.94 * (1.0 - 0.26 * (1.0 - ramp(y, -110.0, -5.0)))
    V = translate(V, V[h.idx["outline_7"]].copy(), [0.0, -7.0, 5.0], (30.0, 30.0, 40.0), 0.0,
                  1.2)
    # High cheekbones over hollow cheeks.
    for sx in (-1.0, 1.0):
        V = translate(V, np.array([sx * 44.0, 8.0, 45.0]), [sx * 4.0, 4.0, 6.0],
                      (18.0, 12.0, 20.0), 0.2, 1.5)
        V = translate(V, np.array([sx * 38.0, -32.0, 45.0]), [-sx * 2.0, 0.0, -5.0],
                      (16.0, 16.0, 20.0), 0.2, 1.5)
    # Long straight nose.
    V = flatten_toward(V, np.array([0.0, -4.0, 80.0]), (0.82, 1.12), 1.35, (14.0, 24.0, 18.0),
                       0.5, 1.8)
    # Thin lips.
    mc = region_centre(V, h, "mouth")
    V = scale_about(V, mc, (0.95, 0.62, 1.0), (24.0, 12.0, 20.0), 1.0, 2.2)
    # Raised brows, almond eyes slanted up at the outer corners.
    for side in ("brow_left", "brow_right"):
        bc = region_centre(V, h, side)
        V = translate(V, bc, [0.0, 4.0, 0.0], (24.0, 10.0, 20.0), 0.3, 1.6)
    for side, sgn in (("eye_left", 1.0), ("eye_right", -1.0)):
        ec = region_centre(V, h, side)
        V = scale_about(V, ec, (1.18, 0.82, 1.0), (15.0, 10.0, 15.0), 1.1, 2.6)
        V = rotate_z_about(V, ec, sgn * np.radians(12.0), (15.0, 11.0, 15.0), 1.1, 2.6)
    V = smooth_detail(V, t, 20)
    return symmetrise(V, t.mirror)


SCULPT = {"toon": sculpt_toon, "goblin": sculpt_goblin, "anime": sculpt_anime,
          "chibi": sculpt_chibi, "caricature": sculpt_caricature, "elf": sculpt_elf}


# --------------------------------------------------------------------------------------------
# Painting (per texel, in the template's UV chart; shapes from the template's front view)
# --------------------------------------------------------------------------------------------

def seg_dist(P, A, B):
    """Distance of points P (N by 2) to segments A->B (M by 2 each): N by M."""
    AB = B - A
    AP = P[:, None, :] - A[None]
    tt = np.clip((AP * AB[None]).sum(-1) / np.maximum((AB * AB).sum(-1), 1e-12), 0.0, 1.0)
    D = AP - tt[..., None] * AB[None]
    return np.sqrt((D * D).sum(-1)), tt


def polygon_sdf(P, poly):
    """Signed distance to a closed polygon (negative inside)."""
    from matplotlib.path import Path as MPath

    A = poly
    B = np.roll(poly, -1, axis=0)
    d, _ = seg_dist(P, A, B)
    d = d.min(axis=1)
    inside = MPath(poly).contains_points(P)
    return np.where(inside, -d, d)


def polyline_dist(P, pts):
    """Distance to an open polyline and the arc-length parameter (0..1) of the closest point."""
    A, B = pts[:-1], pts[1:]
    d, tt = seg_dist(P, A, B)
    j = d.argmin(axis=1)
    seglen = np.linalg.norm(B - A, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seglen)])
    s = (cum[j] + tt[np.arange(len(P)), j] * seglen[j]) / cum[-1]
    return d[np.arange(len(P)), j], s


def gauss(P, c, sx, sy=None):
    sy = sx if sy is None else sy
    return np.exp(-0.5 * (((P[:, 0] - c[0]) / sx) ** 2 + ((P[:, 1] - c[1]) / sy) ** 2))


def aa(d, width=0.8):
    """Anti-aliased coverage of the region d < 0 (d in mm)."""
    return 1.0 - smootherstep(0.5 + d / (2.0 * width))


def mix(img, colour, alpha):
    a = np.clip(alpha, 0.0, 1.0)[:, None]
    img[:] = img * (1.0 - a) + a * np.asarray(colour, float)[None]


def brow_centreline(h: Handles, side):
    b = h.region(side)
    upper = b[0:5]
    lower = b[5:10][::-1]
    return 0.5 * (upper + lower)


def texel_geometry(t, fs, size):
    """Per texel: template position and normal (barycentric interpolation) and the chart mask."""
    tri = np.ascontiguousarray(t.triangles, np.int32)
    tid, bary, inside = fs.rasterize_uv(np.ascontiguousarray(t.uv, np.float64), tri, size, size,
                                        size)  # gutter grown over the whole image
    tid = np.asarray(tid)
    bary = np.asarray(bary, np.float64)
    covered = tid >= 0
    ids = np.where(covered, tid, 0)
    corners = t.triangles[ids]  # H, W, 3
    P = (t.vertices[corners] * bary[..., None]).sum(axis=2)
    Fn = np.cross(t.vertices[t.triangles[:, 1]] - t.vertices[t.triangles[:, 0]],
                  t.vertices[t.triangles[:, 2]] - t.vertices[t.triangles[:, 0]])
    Vn = np.zeros_like(t.vertices)
    for k in range(3):
        np.add.at(Vn, t.triangles[:, k], Fn)
    Vn /= np.maximum(np.linalg.norm(Vn, axis=1, keepdims=True), 1e-12)
    N = (Vn[corners] * bary[..., None]).sum(axis=2)
    N /= np.maximum(np.linalg.norm(N, axis=2, keepdims=True), 1e-12)
    return P.reshape(-1, 3), N.reshape(-1, 3), covered.reshape(-1), np.asarray(inside).reshape(-1)


def base_shading(P, N, top, bottom, rim, rim_strength):
    """Vertical gradient between two base colours, darkened toward the face's silhouette."""
    g = ramp(P[:, 1], -80.0, 100.0)[:, None]
    col = (1.0 - g) * np.asarray(bottom, float) + g * np.asarray(top, float)
    r = (1.0 - np.clip(N[:, 2], 0.0, 1.0)) ** 1.5
    col = col * (1.0 - rim_strength * r[:, None]) + rim_strength * r[:, None] * np.asarray(rim)
    return col


def paint_eye(img, P2, h, side, liner, inner, liner_w, upper_extra, wing=None, ring=None):
    e = h.region(side)[:, :2]
    d = polygon_sdf(P2, e)
    ec = e.mean(axis=0)
    up = smootherstep((P2[:, 1] - ec[1]) / 4.0 + 0.5)
    if ring is not None:  # a coloured iris-like ring around the lid edge (drawn first)
        colour, width = ring
        mix(img, colour, aa(d - width - liner_w))
    w = liner_w + upper_extra * up
    mix(img, liner, aa(d - w))
    if wing is not None:  # a flick at the outer corner
        outer = e[0]
        tip = outer + np.array([np.sign(outer[0]) * wing[0], wing[1]])
        dd, s = polyline_dist(P2, np.stack([outer, tip]))
        mix(img, liner, aa(dd - (liner_w + upper_extra) * (1.0 - s) - 0.15))
    mix(img, inner, aa(d + 0.2))
    return d


def paint_lips(img, P2, h, lips, inner, inset, lips_alpha=1.0) -> None:
    """In place: the lips (the outer mouth landmarks' polygon) in ``lips`` at ``lips_alpha`` and
    the mouth opening (the inner ones', shrunk by ``inset`` mm) in ``inner``."""
    m = h.region("mouth")[:, :2]
    outer, opening = m[0:12], m[12:20]
    mix(img, lips, lips_alpha * aa(polygon_sdf(P2, outer)))
    mix(img, inner, aa(polygon_sdf(P2, opening) - inset))


def paint_toon(img, P2, h):
    # Cheek blush and a soft forehead sheen.
    for sx in (-1.0, 1.0):
        mix(img, (0.96, 0.62, 0.86), 0.55 * gauss(P2, (sx * 40.0, -10.0), 10.0, 7.5))
    mix(img, (0.90, 0.92, 1.0), 0.35 * gauss(P2, (0.0, 75.0), 30.0, 20.0))
    # Eyeshadow above each eye, then the eye.
    for side in ("eye_left", "eye_right"):
        e = h.region(side)[:, :2]
        d = polygon_sdf(P2, e)
        ec = e.mean(axis=0)
        above = smootherstep((P2[:, 1] - ec[1]) / 3.0 + 0.3)
        mix(img, (0.52, 0.47, 0.86), 0.75 * above * (1.0 - smootherstep(d / 6.5)))
        paint_eye(img, P2, h, side, liner=(0.13, 0.07, 0.26), inner=(0.06, 0.04, 0.12),
                  liner_w=0.7, upper_extra=1.4, wing=(5.0, 3.0))
    # Brows: thin arcs, tapering outward, drawn a little above the template brows.
    for side in ("brow_left", "brow_right"):
        cl = brow_centreline(h, side)[:, :2] + np.array([0.0, 1.5])
        d, s = polyline_dist(P2, cl)
        width = 0.9 + 1.6 * smootherstep(s)  # s = 0 outer, 1 inner
        mix(img, (0.25, 0.14, 0.42), aa(d - width))
    # Nose: a small pink tip with a highlight.
    tip = h.p("nose_11")[:2]
    mix(img, (0.95, 0.66, 0.88), 0.55 * gauss(P2, tip + [0.0, -1.0], 5.0, 4.0))
    mix(img, (1.0, 1.0, 1.0), 0.65 * gauss(P2, tip + [1.5, 2.0], 1.6, 1.3))
    # Lips: rosy, darker line at the mouth opening, highlight on the lower lip.
    m = h.region("mouth")[:, :2]
    outer, inner = m[0:12], m[12:20]
    d_out = polygon_sdf(P2, outer)
    mix(img, (0.86, 0.36, 0.62), aa(d_out))
    lower_mid = m[9] + 0.55 * (m[18] - m[9])
    mix(img, (1.0, 0.80, 0.92), 0.55 * gauss(P2, lower_mid, 4.5, 1.4) * aa(d_out))
    d_in = polygon_sdf(P2, inner)
    mix(img, (0.30, 0.06, 0.22), aa(d_in - 0.6))
    return img


def paint_goblin(img, P2, h):
    # Darker brow ridge and cheek hollows, warm-ish olive cheeks.
    for sx in (-1.0, 1.0):
        mix(img, (0.27, 0.44, 0.16), 0.45 * gauss(P2, (sx * 30.0, 31.0), 22.0, 4.5))
        mix(img, (0.58, 0.62, 0.24), 0.45 * gauss(P2, (sx * 40.0, -8.0), 10.0, 8.0))
        mix(img, (0.30, 0.48, 0.18), 0.35 * gauss(P2, (sx * 45.0, -35.0), 8.0, 14.0))
    # Forehead creases.
    for k, yy in enumerate((62.0, 70.0, 78.0)):
        cl = np.stack([np.linspace(-28 + 4 * k, 28 - 4 * k, 9),
                       yy + 2.5 * np.cos(np.linspace(-1.2, 1.2, 9))], axis=1)
        d, s = polyline_dist(P2, cl)
        mix(img, (0.28, 0.45, 0.17), 0.7 * aa(d - 0.55 * np.sin(np.pi * s)))
    # Warts / spots (fixed, deterministic list).
    spots = [(-27.0, -15.0, 1.8), (31.0, -22.0, 1.5), (22.0, 62.0, 1.6), (-36.0, 50.0, 1.2),
             (8.0, -58.0, 1.4), (-46.0, 5.0, 1.3), (47.0, 12.0, 1.7), (-12.0, 86.0, 1.5)]
    for x, yy, r in spots:
        d = np.hypot(P2[:, 0] - x, P2[:, 1] - yy) - r
        mix(img, (0.33, 0.50, 0.18), aa(d))
        mix(img, (0.62, 0.78, 0.40), 0.6 * gauss(P2, (x + 0.35 * r, yy + 0.35 * r), 0.4 * r))
    # Eyes: amber ring, dark liner.
    for side in ("eye_left", "eye_right"):
        paint_eye(img, P2, h, side, liner=(0.10, 0.12, 0.05), inner=(0.05, 0.05, 0.02),
                  liner_w=0.8, upper_extra=0.6, ring=((0.93, 0.62, 0.10), 1.8))
    # Bushy brows: thick, heavier at the inner end.
    for side in ("brow_left", "brow_right"):
        cl = brow_centreline(h, side)[:, :2]
        d, s = polyline_dist(P2, cl)
        width = 1.6 + 1.6 * smootherstep(s)
        mix(img, (0.16, 0.20, 0.08), aa(d - width, 1.0))
    # Nose: a darker, warty tip.
    tip = h.p("nose_11")[:2]
    mix(img, (0.42, 0.55, 0.20), 0.6 * gauss(P2, tip, 6.0, 5.0))
    for side in (-1.0, 1.0):  # nostrils
        n = h.p("nose_4" if side < 0 else "nose_6")[:2]
        mix(img, (0.15, 0.22, 0.08), 0.8 * gauss(P2, n + [-side * 2.0, 1.0], 2.2, 1.5))
    # Lips: dark purple-grey, darker mouth opening.
    paint_lips(img, P2, h, (0.36, 0.30, 0.36), (0.12, 0.06, 0.08), 0.7)
    return img


def circle(P2, c, r):
    """Signed distance to a circle (negative inside)."""
    return np.hypot(P2[:, 0] - c[0], P2[:, 1] - c[1]) - r


def paint_anime(img, P2, h):
    # Blush with three short hatch strokes on each cheek.
    for sx in (-1.0, 1.0):
        mix(img, (0.98, 0.62, 0.80), 0.5 * gauss(P2, (sx * 38.0, -12.0), 11.0, 6.0))
        for k in range(3):
            x0 = sx * (30.0 + 6.0 * k)
            d, _ = polyline_dist(P2, np.array([[x0 - 1.6, -15.0], [x0 + 1.6, -9.0]]))
            mix(img, (0.90, 0.42, 0.62), 0.8 * aa(d - 0.45))
    # Eyes: a teal iris ring, a very thick upper lash line with a wing, a thin lower lash.
    for side in ("eye_left", "eye_right"):
        e = h.region(side)[:, :2]
        ec = e.mean(axis=0)
        d = polygon_sdf(P2, e)
        below = 1.0 - smootherstep((P2[:, 1] - ec[1]) / 3.0 + 0.5)
        mix(img, (0.72, 0.52, 0.88), 0.55 * (1.0 - below) * (1.0 - smootherstep(d / 5.5)))
        paint_eye(img, P2, h, side, liner=(0.10, 0.05, 0.20), inner=(0.05, 0.03, 0.10),
                  liner_w=0.55, upper_extra=2.6, wing=(6.0, 3.5), ring=((0.10, 0.62, 0.70), 1.6))
    # Brows: thin short arcs, high above the eyes.
    for side in ("brow_left", "brow_right"):
        cl = brow_centreline(h, side)[:, :2] + np.array([0.0, 4.0])
        d, s = polyline_dist(P2, cl[1:])
        mix(img, (0.36, 0.20, 0.42), aa(d - (0.5 + 0.7 * smootherstep(s))))
    # Nose: a tiny shadow dot under the tip; mouth: small pink lips, dark line.
    tip = h.p("nose_11")[:2]
    mix(img, (0.66, 0.48, 0.72), 0.7 * gauss(P2, tip + [0.0, -3.0], 1.8, 1.1))
    paint_lips(img, P2, h, (0.96, 0.58, 0.76), (0.42, 0.10, 0.26), 0.5, lips_alpha=0.8)
    return img


def paint_chibi(img, P2, h):
    # Round blush discs and a forehead shine.
    for sx in (-1.0, 1.0):
        mix(img, (1.0, 0.62, 0.70), 0.75 * aa(circle(P2, (sx * 40.0, -14.0), 8.5), 2.0))
    mix(img, (0.95, 1.0, 0.97), 0.4 * gauss(P2, (-12.0, 72.0), 14.0, 10.0))
    # Eyes: a wide dark ring with two sparkles on the upper rim.
    for side in ("eye_left", "eye_right"):
        e = h.region(side)[:, :2]
        ec = e.mean(axis=0)
        paint_eye(img, P2, h, side, liner=(0.12, 0.10, 0.16), inner=(0.06, 0.05, 0.08),
                  liner_w=1.6, upper_extra=1.2, ring=((0.30, 0.22, 0.40), 1.2))
        top = e[np.argmax(e[:, 1])]
        mix(img, (1.0, 1.0, 1.0), aa(circle(P2, top + [-2.5, -0.2], 1.1), 0.4))
        mix(img, (1.0, 1.0, 1.0), aa(circle(P2, top + [1.8, 0.4], 0.6), 0.3))
        _ = ec
    # Brows: short round dashes, high up.
    for side in ("brow_left", "brow_right"):
        cl = brow_centreline(h, side)[:, :2]
        mid = cl[1:4] + np.array([0.0, 6.0])
        d, _ = polyline_dist(P2, mid)
        mix(img, (0.20, 0.36, 0.30), aa(d - 1.6))
    # Nose: a small pink oval; mouth: a little smile, rosy inside.
    tip = h.p("nose_11")[:2]
    mix(img, (0.96, 0.62, 0.70), aa(np.hypot((P2[:, 0] - tip[0]) / 1.5, P2[:, 1] - tip[1] + 1.5)
                                    - 2.0, 0.6))
    paint_lips(img, P2, h, (0.98, 0.56, 0.64), (0.50, 0.12, 0.22), 0.8, lips_alpha=0.85)
    return img


def paint_caricature(img, P2, h):
    ink = (0.08, 0.09, 0.20)
    # Stubble over the jaw and upper lip: a fixed hexagonal grid of small dots.
    gy, gx = np.mgrid[-90.0:-20.0:2.6, -60.0:60.0:2.6]
    gx = gx + 1.3 * (np.round(gy / 2.6) % 2)
    dots = np.stack([gx.ravel(), gy.ravel()], axis=1)
    m = h.region("mouth")[:, :2]
    keep = (np.hypot(dots[:, 0] / 58.0, (dots[:, 1] + 52.0) / 40.0) < 1.0) \
        & (polygon_sdf(dots, m[0:12] * [1.15, 1.3] + m.mean(axis=0) * [-0.15, -0.3]) > 1.5)
    from scipy.spatial import cKDTree

    dd, _ = cKDTree(dots[keep]).query(P2)
    mix(img, (0.30, 0.38, 0.58), 0.85 * aa(dd - 0.42, 0.35))
    # Ink lines: nasolabial folds, eye bags, crow's feet, forehead furrows.
    for sx in (-1.0, 1.0):
        wing = h.p("nose_6" if sx > 0 else "nose_4")[:2]
        corner = h.p("mouth_6" if sx > 0 else "mouth_0")[:2]
        fold = np.stack([wing + [sx * 4.0, 2.0], wing + [sx * 11.0, -10.0],
                         corner + [sx * 7.0, -2.0], corner + [sx * 6.0, -10.0]])
        d, s = polyline_dist(P2, fold)
        mix(img, ink, 0.85 * aa(d - 0.8 * np.sin(np.pi * s) - 0.15))
        ec = h.region("eye_left" if sx > 0 else "eye_right")[:, :2].mean(axis=0)
        for k in range(2):
            bag = np.stack([ec + [-sx * 9.0, -7.0 - 3.0 * k], ec + [0.0, -10.0 - 3.2 * k],
                            ec + [sx * 9.0, -7.5 - 3.0 * k]])
            d, s = polyline_dist(P2, bag)
            mix(img, ink, 0.6 * aa(d - 0.5 * np.sin(np.pi * s)))
        for a in (-0.35, 0.0, 0.35):
            o = ec + [sx * 15.0, 0.0]
            d, s = polyline_dist(P2, np.stack([o, o + [sx * 7.0 * np.cos(a), 7.0 * np.sin(a)]]))
            mix(img, ink, 0.6 * aa(d - 0.5 * (1.0 - s)))
    for k, yy in enumerate((50.0, 57.0, 64.0)):
        cl = np.stack([np.linspace(-32 + 5 * k, 32 - 5 * k, 9),
                       yy + 2.0 * np.cos(np.linspace(-1.3, 1.3, 9))], axis=1)
        d, s = polyline_dist(P2, cl)
        mix(img, ink, 0.7 * aa(d - 0.65 * np.sin(np.pi * s)))
    # Eyes: small, dark outlined; brows: huge and bushy, meeting over the nose.
    for side in ("eye_left", "eye_right"):
        paint_eye(img, P2, h, side, liner=ink, inner=(0.04, 0.04, 0.08), liner_w=1.0,
                  upper_extra=0.6, ring=((0.96, 0.96, 1.0), 1.2))
    for side in ("brow_left", "brow_right"):
        cl = brow_centreline(h, side)[:, :2]
        cl = np.vstack([cl, [[0.0, cl[-1, 1] - 1.0]]])
        d, s = polyline_dist(P2, cl)
        mix(img, (0.06, 0.07, 0.14), aa(d - (2.2 + 1.4 * np.sin(np.pi * np.clip(s, 0, 0.9))),
                                        1.0))
    # Nose: rosy bulb with an ink outline around the wings; lips: dark red, inked.
    tip = h.p("nose_11")[:2]
    mix(img, (0.80, 0.42, 0.62), 0.6 * gauss(P2, tip + [0.0, -2.0], 10.0, 8.0))
    for sx in (-1.0, 1.0):
        n = h.p("nose_6" if sx > 0 else "nose_4")[:2]
        d, s = polyline_dist(P2, np.stack([n + [sx * 1.0, 8.0], n + [sx * 3.5, 1.0],
                                           n + [0.0, -4.0], n + [-sx * 7.0, -5.0]]))
        mix(img, ink, 0.8 * aa(d - 0.7 * np.sin(np.pi * s)))
    outer, inner = m[0:12], m[12:20]
    d_out = polygon_sdf(P2, outer)
    mix(img, (0.62, 0.16, 0.30), aa(d_out))
    mix(img, ink, 0.8 * aa(np.abs(d_out) - 0.5))
    mix(img, (0.16, 0.04, 0.08), aa(polygon_sdf(P2, inner) - 0.8))
    return img


def paint_elf(img, P2, h):
    # A silver sheen along the cheekbones, a soft shadow in the hollows below.
    for sx in (-1.0, 1.0):
        d, s = polyline_dist(P2, np.array([[sx * 28.0, 2.0], [sx * 44.0, 8.0], [sx * 56.0, 18.0]]))
        mix(img, (0.98, 1.0, 1.0), 0.7 * (1.0 - smootherstep(d / 6.0)) * np.sin(np.pi * s))
        mix(img, (0.56, 0.74, 0.80), 0.45 * gauss(P2, (sx * 38.0, -28.0), 8.0, 12.0))
    # Eyes: emerald ring, dark liner with a long upswept wing, lilac lid shadow.
    for side in ("eye_left", "eye_right"):
        e = h.region(side)[:, :2]
        ec = e.mean(axis=0)
        d = polygon_sdf(P2, e)
        above = smootherstep((P2[:, 1] - ec[1]) / 3.0 + 0.3)
        mix(img, (0.66, 0.60, 0.86), 0.6 * above * (1.0 - smootherstep(d / 7.0)))
        paint_eye(img, P2, h, side, liner=(0.06, 0.18, 0.20), inner=(0.03, 0.08, 0.08),
                  liner_w=0.6, upper_extra=1.0, wing=(9.0, 6.0), ring=((0.08, 0.62, 0.38), 1.6))
    # Brows: thin, rising to the outer end.
    for side in ("brow_left", "brow_right"):
        cl = brow_centreline(h, side)[:, :2] + np.array([0.0, 2.5])
        cl = cl + np.outer(np.linspace(1.0, 0.0, len(cl)), [0.0, 4.0])  # s = 0 outer: lift it
        d, s = polyline_dist(P2, cl)
        mix(img, (0.30, 0.42, 0.46), aa(d - (0.6 + 0.9 * smootherstep(s))))
    # A small gold-and-teal diamond on the forehead.
    c = np.array([0.0, 58.0])
    dia = np.abs(P2[:, 0] - c[0]) / 3.2 + np.abs(P2[:, 1] - c[1]) / 5.5 - 1.0
    mix(img, (0.86, 0.70, 0.24), aa(dia * 3.0, 0.6))
    mix(img, (0.10, 0.56, 0.50), aa(dia * 3.0 + 1.4, 0.5))
    # Nose: a faint highlight along the bridge; lips: thin, lilac.
    d, _ = polyline_dist(P2, np.array([[0.0, 18.0], [0.0, -8.0]]))
    mix(img, (1.0, 1.0, 1.0), 0.35 * (1.0 - smootherstep(d / 2.5)))
    paint_lips(img, P2, h, (0.66, 0.54, 0.78), (0.24, 0.16, 0.32), 0.5, lips_alpha=0.9)
    return img


#: Each style's base shading (:func:`base_shading`): top and bottom colours, rim colour, rim
#: strength.
BASE = {
    "toon": ((0.78, 0.80, 0.98), (0.66, 0.70, 0.95), (0.50, 0.50, 0.82), 0.35),
    "goblin": ((0.50, 0.70, 0.30), (0.40, 0.62, 0.24), (0.20, 0.36, 0.14), 0.45),
    "anime": ((0.94, 0.78, 0.97), (0.88, 0.68, 0.94), (0.62, 0.44, 0.80), 0.32),
    "chibi": ((0.68, 0.94, 0.80), (0.56, 0.88, 0.72), (0.30, 0.60, 0.50), 0.34),
    "caricature": ((0.52, 0.66, 0.84), (0.46, 0.60, 0.80), (0.14, 0.20, 0.40), 0.6),
    "elf": ((0.72, 0.90, 0.93), (0.60, 0.84, 0.88), (0.30, 0.52, 0.62), 0.4),
}


PAINT = {"toon": paint_toon, "goblin": paint_goblin, "anime": paint_anime,
         "chibi": paint_chibi, "caricature": paint_caricature, "elf": paint_elf}


def paint(name, t, h, fs, size=TEXTURE_SIZE):
    P, N, covered, _inside = texel_geometry(t, fs, size)
    img = PAINT[name](base_shading(P, N, *BASE[name]), P[:, :2], h)
    # Texels no triangle reaches (none with a full gutter) take the base colour of the chart.
    if not covered.all():
        img[~covered] = img[covered].mean(axis=0)
    img = np.clip(img, 0.0, 1.0)
    # Quantise here so the PNG is the exact image (deterministic bytes).
    img = np.round(img * 255.0) / 255.0
    return img.reshape(size, size, 3).astype(np.float32)


# --------------------------------------------------------------------------------------------
# Checks and stats
# --------------------------------------------------------------------------------------------

def triangle_normals(V, F):
    return np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])


def stats(t, V):
    n0 = triangle_normals(t.vertices, t.triangles)
    n1 = triangle_normals(V, t.triangles)
    a0 = np.linalg.norm(n0, axis=1)
    a1 = np.linalg.norm(n1, axis=1)
    cos = (n0 * n1).sum(axis=1) / np.maximum(a0 * a1, 1e-12)
    ext0 = t.vertices.max(axis=0) - t.vertices.min(axis=0)
    ext1 = V.max(axis=0) - V.min(axis=0)
    sym = np.abs(V[t.mirror] * np.array([-1.0, 1.0, 1.0]) - V).max()
    return {"flipped": int((cos <= 0).sum()), "min_normal_cos": float(cos.min()),
            "min_area_ratio": float((a1 / a0).min()), "max_area_ratio": float((a1 / a0).max()),
            "size_ratio": float(np.linalg.norm(ext1) / np.linalg.norm(ext0)),
            "extent_ratio_xyz": (ext1 / ext0).round(3).tolist(), "symmetry_error_mm": float(sym)}


# --------------------------------------------------------------------------------------------
# Preview
# --------------------------------------------------------------------------------------------

def boundary_loops(F):
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    key = np.sort(E, axis=1)
    u, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    directed = E[cnt[inv.ravel()] == 1]
    nxt = {int(a): int(b) for a, b in directed}
    loops, seen = [], set()
    for s in sorted(nxt):
        if s in seen:
            continue
        loop, cur = [], s
        while cur not in seen:
            seen.add(cur)
            loop.append(cur)
            cur = nxt[cur]
        loops.append(loop)
    return loops


def subdivide(F, n):
    """Barycentric weights and corner-index rows of a level-n split of every triangle."""
    rows = []
    idx = {}
    for i in range(n + 1):
        for j in range(n + 1 - i):
            idx[(i, j)] = len(rows)
            rows.append((i / n, j / n, 1.0 - (i + j) / n))
    sub = []
    for i in range(n):
        for j in range(n - i):
            sub.append((idx[(i, j)], idx[(i + 1, j)], idx[(i, j + 1)]))
            if i + j < n - 1:
                sub.append((idx[(i + 1, j)], idx[(i + 1, j + 1)], idx[(i, j + 1)]))
    return np.asarray(rows), np.asarray(sub)


def render_preview(faces, t, path, level=3):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    F = t.triangles
    loops = boundary_loops(F)
    outer = max(loops, key=len)
    holes = [lp for lp in loops if lp is not outer]
    B, S = subdivide(F, level)  # B: k by 3 weights, S: m by 3 rows of B
    wc = B[S].mean(axis=1)  # m by 3: weights of each sub-triangle's centroid
    uvc = np.einsum("mk,fkd->fmd", wc, t.uv[F]).reshape(-1, 2)
    views = [("front", 0.0), ("3/4", np.radians(38.0))]
    fig, axes = plt.subplots(len(faces), 3, figsize=(9.6, 4.2 * len(faces)), squeeze=False)
    light = np.array([0.35, 0.45, 1.0])
    light /= np.linalg.norm(light)
    for fi, (name, V, tex) in enumerate(faces):
        Hh, Ww = tex.shape[:2]
        px = np.clip((uvc[:, 0] * Ww).astype(int), 0, Ww - 1)
        py = np.clip(((1.0 - uvc[:, 1]) * Hh).astype(int), 0, Hh - 1)
        albedo = tex[py, px, :3].astype(np.float64)
        for vi, (vname, yaw) in enumerate(views):
            ax = axes[fi, vi]
            c, s = np.cos(yaw), np.sin(yaw)
            Rm = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
            W = V @ Rm.T
            fn = triangle_normals(W, F)
            vn = np.zeros_like(W)
            for k in range(3):
                np.add.at(vn, F[:, k], fn)
            vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)
            # Sub-triangles: corners interpolated linearly, normals from the vertex normals.
            P = np.einsum("kc,fcd->fkd", B, W[F])  # f, k, 3
            subP = P[:, S].reshape(-1, 3, 3)
            nrm = np.einsum("mc,fcd->fmd", wc, vn[F]).reshape(-1, 3)
            nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
            shade = 0.28 + 0.72 * np.clip(nrm @ light, 0.0, 1.0)
            front = np.repeat(fn[:, 2] > 0, len(S))
            polys = [subP[front]]
            cols = [(albedo * shade[:, None])[front]]
            # Render aid: the template's eye and mouth openings are capped in a dark colour.
            for lp in holes:
                lp = np.asarray(lp)
                cen = W[lp].mean(axis=0) - [0.0, 0.0, 3.0]
                fan = np.stack([W[lp], W[np.roll(lp, -1)], np.tile(cen, (len(lp), 1))], axis=1)
                polys.append(fan)
                cols.append(np.tile([[0.05, 0.04, 0.07]], (len(fan), 1)))
            PP = np.concatenate(polys)
            CC = np.clip(np.concatenate(cols), 0.0, 1.0)
            order = np.argsort(PP[:, :, 2].mean(axis=1), kind="stable")
            pc = PolyCollection(PP[order][:, :, :2], facecolors=CC[order],
                                edgecolors=CC[order], linewidths=0.3, antialiaseds=False)
            ax.add_collection(pc)
            ax.set_xlim((-84, 84) if yaw == 0.0 else (-74, 94))
            ax.set_ylim(-106, 134)
            ax.set_aspect("equal")
            ax.axis("off")
            ax.set_title(f"{name} ({vname})", fontsize=10)
        ax = axes[fi, 2]
        ax.imshow(np.clip(tex, 0, 1), interpolation="bilinear")
        ax.set_title(f"{name}: texture.png (UV chart)", fontsize=10)
        ax.axis("off")
    fig.suptitle("FaceSketch bundled CS-faces (data/cartoon): textured, Lambert shading; "
                 "eye/mouth openings capped dark for display", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(path, dpi=80)
    plt.close(fig)


# --------------------------------------------------------------------------------------------

def build(t, entries, fs, out: Path, names=FACES):
    h = Handles(t, entries)
    results = []
    for name in names:
        V = SCULPT[name](t, h)
        st = stats(t, V)
        if st["flipped"]:
            raise RuntimeError(f"{name}: {st['flipped']} flipped triangles")
        tex = paint(name, t, h, fs)
        d = out / name
        d.mkdir(parents=True, exist_ok=True)
        obj.write_obj(d / "face.obj", V, t.triangles, t.uv, mtl_name="face.mtl",
                      material=f"facesketch_cartoon_{name}")
        obj.write_mtl(d / "face.mtl", "texture.png", material=f"facesketch_cartoon_{name}")
        images.write_image(tex, d / "texture.png", level=9)
        results.append((name, V, tex, st))
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=REPO / "data" / "cartoon")
    ap.add_argument("--preview", type=Path, default=REPO / "docs" / "cartoon_faces.png")
    ap.add_argument("--no-preview", action="store_true")
    ap.add_argument("--data", type=Path, default=None, help="open data dir (template source)")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    t = T.build_template(a.data)
    entries = landmarks83.load_landmarks83_json(str(REPO / "data" / "landmarks83.json"))
    fs = native_mod.load()
    results = build(t, entries, fs, a.out)
    if not a.quiet:
        for name, _V, _tex, st in results:
            print(f"{name}: " + ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                         for k, v in st.items()))
    if not a.no_preview:
        render_preview([(n, V, tex) for n, V, tex, _ in results], t, a.preview)
        if not a.quiet:
            print(f"preview: {a.preview}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
