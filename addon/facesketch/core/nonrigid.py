"""Rigid and non-rigid registration of one triangle mesh onto another (runtime, bpy-free).

numpy + scipy only. Used at model-build time to register ICT-FaceKit onto the template
(:mod:`facesketch.building.ict`) and at run time to wrap the template onto any character mesh
(:mod:`facesketch.core.wrap`).

- :func:`umeyama`: the least-squares similarity between two point sets (Umeyama 1991).
- :func:`closest_points_on_triangles`, :class:`Surface`: closest points on a triangle mesh.
- :func:`laplacian`: the combinatorial graph Laplacian of a triangle mesh.
- :func:`nonrigid_fit`: non-rigid ICP of a source mesh onto a target surface. Per stiffness
  level ``a`` (decreasing) and iteration, with closest points ``q_i`` (rejected when the
  normals disagree, ``q_i`` lies on the target's boundary, or it is too far) and landmark
  targets ``l_i``, the vertices ``X`` (V by 3) minimise

      a |L (X - X0)|^2 + sum_i w_i |x_i - q_i|^2 + sum_j W c_j |x_j - l_j|^2

  (``L``: graph Laplacian of the source, so the smoothness acts on the displacement), solved
  as the sparse normal equations ``(a L^T L + D) X = a L^T L X0 + D Q``.

Kernels, best first: the native core (``facesketch._core``, in Blender too):
``TriangleMeshClosestPoint`` (a BVH, exact closest points) and ``SparseSpdSolver`` (sparse
LDLᵀ of the normal equations, ordering computed once per fit); else scipy (candidates from a
k-d tree of triangle centroids, ``splu``); else numpy alone (slow: a uniform grid,
:class:`GridKnn`, and dense solves).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

try:  # the command line and model building; Blender has numpy only (the fall-backs below)
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu
    from scipy.spatial import cKDTree
except ImportError:  # pragma: no cover - exercised by the Blender scenario and a unit test
    sp = splu = cKDTree = None

_NATIVE = []  # [facesketch._core or None], looked up once


def _native():
    """``facesketch._core`` when it is built and has the registration kernels, else None."""
    if not _NATIVE:
        from . import native as _native_mod
        try:
            core = _native_mod.load()
        except _native_mod.NativeModuleMissing:
            core = None
        ok = core is not None and hasattr(core, "TriangleMeshClosestPoint")
        _NATIVE.append(core if ok else None)
    return _NATIVE[0]


@dataclass(frozen=True)
class FitSettings:
    """Settings of :func:`nonrigid_fit` (lengths in the source's units, mm for the template).

    ``stiffness``: the schedule of the displacement-Laplacian weight ``a`` (decreasing);
    ``iters_per_stiffness``: closest-point updates per level; ``landmark_weight``: ``W``;
    ``min_normal_cos``: closest points whose normal differs more (cosine) are rejected;
    ``max_corr_dist``: closest points farther than ``max(4 a, 3 max_corr_dist)`` are rejected.
    """

    stiffness: tuple = (50.0, 20.0, 8.0, 3.0, 1.0, 0.5)
    iters_per_stiffness: int = 2
    landmark_weight: float = 20.0
    min_normal_cos: float = 0.5
    max_corr_dist: float = 5.0


def umeyama(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None):
    """Similarity (s, R, t) minimising sum w |s R src + t - dst|^2 (Umeyama 1991).

    ``src``, ``dst``: N by 3; ``weights``: N (default all 1). Returns the scale (float), the
    rotation (3 by 3, det +1) and the translation (3).
    """
    w = np.ones(len(src)) if weights is None else np.asarray(weights, np.float64)
    w = w / w.sum()
    ms, md = w @ src, w @ dst
    a, b = src - ms, dst - md
    cov = (b * w[:, None]).T @ a
    u, sig, vt = np.linalg.svd(cov)
    d = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        d[2] = -1.0
    rot = (u * d) @ vt
    var = (w * (a ** 2).sum(1)).sum()
    s = float((sig * d).sum() / var)
    return s, rot, md - s * rot @ ms


def tri_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Unit normals (F by 3) of the triangles ``f`` (F by 3 indices) of ``v`` (V by 3);
    degenerate triangles give (near) zero vectors."""
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (V by 3)."""
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # area weighted
    vn = np.zeros_like(v)
    for j in range(3):
        np.add.at(vn, f[:, j], n)
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)


def orient_front(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """``f`` (F by 3), flipped if its normals point into the head (the face looks toward
    +Z): the front half's (centroid z above the median vertex z) normals must sum to z >= 0."""
    n = tri_normals(v, f)
    front = v[f].mean(1)[:, 2] > np.median(v[:, 2])
    return f if n[front, 2].sum() >= 0 else f[:, ::-1].copy()


def closest_points_on_triangles(p, a, b, c):
    """Closest point of each p on triangle (a, b, c) (all ``(..., 3)``; Ericson's regions).
    Returns (point ``(..., 3)``, barycentric weights ``(..., 3)``)."""
    ab, ac = b - a, c - a
    ap, bp, cp = p - a, p - b, p - c
    dot = lambda x, y: np.einsum("...i,...i->...", x, y)  # noqa: E731
    d1, d2 = dot(ab, ap), dot(ac, ap)
    d3, d4 = dot(ab, bp), dot(ac, bp)
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    eps = 1e-30
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        den = np.where(np.abs(den) < eps, eps, den)
        v, w = vb / den, vc / den
        bary = np.stack([1 - v - w, v, w], -1)

        def put(mask, b0, b1, b2):
            nonlocal bary
            new = np.stack(np.broadcast_arrays(b0, b1, b2), -1)
            bary = np.where(mask[..., None], new, bary)

        zero = np.zeros_like(d1)
        one = np.ones_like(d1)
        # reverse of Ericson's test order so that the earlier tests win
        t = (d4 - d3) / np.maximum((d4 - d3) + (d5 - d6), eps)
        put((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), zero, 1 - t, t)  # edge BC
        t = d2 / np.where(np.abs(d2 - d6) < eps, eps, d2 - d6)
        put((vb <= 0) & (d2 >= 0) & (d6 <= 0), 1 - t, zero, t)  # edge AC
        put((d6 >= 0) & (d5 <= d6), zero, zero, one)  # vertex C
        t = d1 / np.where(np.abs(d1 - d3) < eps, eps, d1 - d3)
        put((vc <= 0) & (d1 >= 0) & (d3 <= 0), 1 - t, t, zero)  # edge AB
        put((d3 >= 0) & (d4 <= d3), zero, one, zero)  # vertex B
        put((d1 <= 0) & (d2 <= 0), one, zero, zero)  # vertex A
    bary = np.clip(np.nan_to_num(bary), 0.0, 1.0)
    bary /= bary.sum(-1, keepdims=True)
    q = bary[..., :1] * a + bary[..., 1:2] * b + bary[..., 2:] * c
    return q, bary


class GridKnn:
    """k nearest of ``points`` (N by 3) without scipy, cKDTree's ``query(p, k)`` interface
    ((distances, indices), each M by k, or M for k = 1). The points are bucketed in a uniform
    grid; a query searches the cells within ``r`` of its own, ``r`` growing (to ``MAX_RING``)
    until its nearest candidate is closer than ``r`` cells (so the nearest is exact; the other
    k - 1 are the nearest among the cells searched: candidates, as Surface uses them), else all
    points."""

    MAX_RING = 3
    CHUNK = 8192
    BUDGET = 2_000_000  # candidate distances computed at once

    def __init__(self, points: np.ndarray):
        self.p = np.asarray(points, np.float64)
        self.lo = self.p.min(0)
        ext = np.maximum(self.p.max(0) - self.lo, 1e-9)
        area = 2.0 * (ext[0] * ext[1] + ext[1] * ext[2] + ext[0] * ext[2])
        self.h = max(float(np.sqrt(4.0 * area / max(len(self.p), 1))), 1e-9)
        for _ in range(4):  # a surface's cells hold about (h / spacing)^2: aim at <= 16
            self.dims = (ext / self.h).astype(np.int64) + 1
            key = self._key(self._cell(self.p))
            self.order = np.argsort(key, kind="stable")
            self.keys, self.start, counts = np.unique(key[self.order], return_index=True,
                                                      return_counts=True)
            full = float(np.percentile(counts, 99.5))
            if full <= 16:
                break
            self.h *= max(np.sqrt(16.0 / full), 0.3)
        self.end = self.start + counts
        # cells fuller than this (rare) send their queries to the exhaustive search
        self.cap = int(min(counts.max(), 32))

    def _cell(self, q):
        return np.floor((q - self.lo) / self.h).astype(np.int64)

    def _key(self, c):
        return (c[:, 0] * self.dims[1] + c[:, 1]) * self.dims[2] + c[:, 2]

    def query(self, p, k=1):
        p = np.asarray(p, np.float64).reshape(-1, 3)
        k = min(int(k), len(self.p))
        dist = np.empty((len(p), k))
        idx = np.empty((len(p), k), np.int64)
        for a in range(0, len(p), self.CHUNK):
            d, i = self._query(p[a:a + self.CHUNK], k)
            dist[a:a + self.CHUNK], idx[a:a + self.CHUNK] = d, i
        if k == 1:
            return dist[:, 0], idx[:, 0]
        return dist, idx

    def _query(self, q, k):
        out_d = np.full((len(q), k), np.inf)
        out_i = np.zeros((len(q), k), np.int64)
        todo = np.arange(len(q))
        cell = self._cell(q)
        for r in range(1, self.MAX_RING + 1):
            if not len(todo):
                break
            rng = np.arange(-r, r + 1)
            off = np.stack(np.meshgrid(rng, rng, rng, indexing="ij"), -1).reshape(-1, 3)
            step = max(1, self.BUDGET // (len(off) * self.cap))
            left = []
            for a in range(0, len(todo), step):
                left.append(self._ring(q, cell, todo[a:a + step], off, r, k, out_d, out_i))
            todo = np.concatenate(left) if left else todo
        step = max(1, self.BUDGET // len(self.p))
        for a in range(0, len(todo), step):  # far from all, or an over-full cell: every point
            t = todo[a:a + step]
            d = np.linalg.norm(self.p[None] - q[t][:, None], axis=-1)
            part = np.argpartition(d, k - 1, axis=1)[:, :k]
            dd = np.take_along_axis(d, part, 1)
            srt = np.argsort(dd, axis=1, kind="stable")
            out_d[t], out_i[t] = np.take_along_axis(dd, srt, 1), np.take_along_axis(part, srt, 1)
        return out_d, out_i

    def _ring(self, q, cell, todo, off, r, k, out_d, out_i):
        """Search the cells within ``r`` for the queries ``todo``; fills the exact ones and
        returns the others."""
        c = cell[todo][:, None, :] + off[None]  # m by O by 3
        inside = ((c >= 0) & (c < self.dims)).all(-1)
        key = self._key(c.reshape(-1, 3)).reshape(c.shape[:2])
        pos = np.clip(np.searchsorted(self.keys, key), 0, len(self.keys) - 1)
        hit = inside & (self.keys[pos] == key)
        s0 = np.where(hit, self.start[pos], 0)
        n0 = np.where(hit, self.end[pos] - self.start[pos], 0)
        j = np.arange(self.cap)
        valid = j[None, None, :] < n0[..., None]
        cand = self.order[np.minimum(s0[..., None] + j, len(self.order) - 1)]
        cand = np.where(valid, cand, -1).reshape(len(todo), -1)
        d = np.linalg.norm(self.p[np.maximum(cand, 0)] - q[todo][:, None, :], axis=-1)
        d = np.where(cand >= 0, d, np.inf)
        kk = min(k, d.shape[1])
        part = np.argpartition(d, kk - 1, axis=1)[:, :kk]
        dd = np.take_along_axis(d, part, 1)
        ii = np.take_along_axis(cand, part, 1)
        srt = np.argsort(dd, axis=1, kind="stable")
        dd, ii = np.take_along_axis(dd, srt, 1), np.take_along_axis(ii, srt, 1)
        full = (n0 <= self.cap).all(1)
        ok = full & (dd.shape[1] == k) & np.isfinite(dd[:, -1]) & (dd[:, 0] <= r * self.h)
        done = todo[ok]
        out_d[done], out_i[done] = dd[ok], ii[ok]
        return todo[~ok]


class Surface:
    """Closest-point queries on a triangle mesh ``verts`` (V by 3), ``tris`` (F by 3): exact
    with the native core; else the ``k`` triangles with the nearest centroids are the
    candidates. ``native``: True uses the native core when it is built (the wrap: exact and
    about twice as fast as scipy), None only when scipy is missing (model building keeps its
    scipy results byte-identical), False never. :func:`nonrigid_fit` solves natively when its
    surface is native."""

    def __init__(self, verts: np.ndarray, tris: np.ndarray, k: int = 24,
                 native: bool | None = None):
        self.v, self.f = verts, tris
        self.k = min(k, len(tris))
        use = native is True or (native is None and cKDTree is None)
        core = _native() if use else None
        self.exact = None
        if core is not None:
            self.exact = core.TriangleMeshClosestPoint(np.asarray(verts, np.float64),
                                                       np.asarray(tris, np.int32))
        else:
            cent = verts[tris].mean(1)
            self.tree = cKDTree(cent) if cKDTree is not None else GridKnn(cent)
        self.normals = tri_normals(verts, tris)
        # boundary edges (used by one triangle): flag per (triangle, opposite corner)
        e = np.sort(np.stack([tris[:, [1, 2]], tris[:, [2, 0]], tris[:, [0, 1]]], 1), -1)
        flat = e.reshape(-1, 2)
        _, inv, cnt = np.unique(flat, axis=0, return_inverse=True, return_counts=True)
        self.edge_boundary = (cnt[inv.ravel()] == 1).reshape(-1, 3)  # opposite corner j

    def query(self, p: np.ndarray):
        """For points ``p`` (N by 3): (triangle N, barycentric N by 3, closest point N by 3,
        distance N, on-boundary N bool)."""
        if self.exact is not None:
            q, tri, bary, d = self.exact.query(np.asarray(p, np.float64))
            tri = tri.astype(np.int64)
            on_edge = bary < 1e-6  # corner j weight 0 -> on the edge opposite j
            return tri, bary, q, d, (on_edge & self.edge_boundary[tri]).any(1)
        _, cand = self.tree.query(p, k=self.k)
        cand = cand.reshape(len(p), -1)
        a, b, c = (self.v[self.f[cand, j]] for j in range(3))
        q, bary = closest_points_on_triangles(p[:, None, :], a, b, c)
        d = np.linalg.norm(q - p[:, None, :], axis=-1)
        best = np.argmin(d, axis=1)
        r = np.arange(len(p))
        tri = cand[r, best]
        bary = bary[r, best]
        on_edge = bary < 1e-6  # corner j weight 0 -> on the edge opposite j
        boundary = (on_edge & self.edge_boundary[tri]).any(1)
        return tri, bary, q[r, best], d[r, best], boundary


def laplacian(n: int, tris: np.ndarray):
    """Combinatorial graph Laplacian (D - A, n by n CSR) of the triangles ``tris`` (F by 3),
    the unique edges (E by 2, sorted pairs) and the vertex degrees (n)."""
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    e = np.unique(np.sort(e, 1), axis=0)
    if sp is None:  # dense (numpy only)
        adj = np.zeros((n, n))
        adj[e[:, 0], e[:, 1]] = 1.0
        adj[e[:, 1], e[:, 0]] = 1.0
        deg = adj.sum(1)
        return np.diag(deg) - adj, e, deg
    adj = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    adj = (adj + adj.T).tocsr()
    deg = np.asarray(adj.sum(1)).ravel()
    return (sp.diags(deg) - adj).tocsr(), e, deg


def nonrigid_fit(x0, tris, surf: Surface, lm_v, lm_target, lm_w, lap,
                 settings: FitSettings = FitSettings(),
                 progress: Callable[[int, int], None] | None = None,
                 start: np.ndarray | None = None, exclude: np.ndarray | None = None):
    """Non-rigid ICP of the source ``x0`` (V by 3, triangles ``tris`` F by 3, Laplacian
    ``lap`` V by V from :func:`laplacian`) onto ``surf`` (see the module doc for the energy;
    solved by the native ``SparseSpdSolver`` when ``surf`` is native, else scipy or numpy).

    ``lm_v`` (M source vertex indices) are pulled to ``lm_target`` (M by 3) with weights
    ``settings.landmark_weight * lm_w`` (M) and take no closest-point term. ``progress(i, n)``
    is called after each of the ``n`` solves. ``start`` (V by 3, default ``x0``): where the
    closest points are first looked up; ``exclude`` (V bool): vertices without a closest-point
    term (they follow their neighbours). Returns the fitted vertices (V by 3).
    """
    n = len(x0)
    core = _native() if getattr(surf, "exact", None) is not None else None
    if core is not None:  # sparse LDL^T, ordering once per fit
        if sp is not None and sp.issparse(lap):
            coo = lap.tocoo()
            r, c, val = coo.row, coo.col, coo.data
        else:
            lap = np.asarray(lap)
            r, c = np.nonzero(lap)
            val = lap[r, c]
        solver = core.SparseSpdSolver(lap.shape[0], n, r.astype(np.int32), c.astype(np.int32),
                                      np.asarray(val, np.float64))

        def solve(stiff, diag, rhs):
            solver.factorize(stiff, diag)
            return solver.solve(rhs)
        lap_x0 = solver.normal_product(np.asarray(x0, np.float64))
    elif sp is not None and sp.issparse(lap):
        ltl = (lap.T @ lap).tocsc()

        def solve(stiff, diag, rhs):
            return splu((stiff * ltl + sp.diags(diag)).tocsc()).solve(rhs)
        lap_x0 = ltl @ x0
    else:  # numpy only: dense
        ltl = _ltl_dense(np.asarray(lap))

        def solve(stiff, diag, rhs):
            a = stiff * ltl
            a[np.diag_indices(n)] += diag
            return np.linalg.solve(a, rhs)
        lap_x0 = ltl @ x0
    x = x0.copy() if start is None else np.asarray(start, np.float64).copy()
    lm_weight = np.zeros(n)
    np.add.at(lm_weight, lm_v, settings.landmark_weight * lm_w)
    lm_rhs = np.zeros_like(x0)
    np.add.at(lm_rhs, lm_v, (settings.landmark_weight * lm_w)[:, None] * lm_target)
    is_lm = lm_weight > 0
    total = len(settings.stiffness) * settings.iters_per_stiffness
    step = 0
    for stiff in settings.stiffness:
        for _ in range(settings.iters_per_stiffness):
            tri, _, q, d, boundary = surf.query(x)
            vn = vertex_normals(x, tris)
            ok = (~boundary) & ((vn * surf.normals[tri]).sum(1) > settings.min_normal_cos)
            ok &= d < max(4.0 * stiff, 3.0 * settings.max_corr_dist)
            ok &= ~is_lm
            if exclude is not None:
                ok &= ~exclude
            wd = ok.astype(np.float64)
            rhs = stiff * lap_x0 + wd[:, None] * q + lm_rhs
            x = solve(stiff, wd + lm_weight, rhs)
            step += 1
            if progress is not None:
                progress(step, total)
    return x


def _ltl_dense(lap: np.ndarray) -> np.ndarray:
    """L^T L of a dense Laplacian from its non-zeros (a few per row), not a dense product."""
    r, c = np.nonzero(lap)
    v = lap[r, c]
    n = len(lap)
    starts = np.searchsorted(r, np.arange(n + 1))
    out = np.zeros_like(lap)
    for k in range(n):  # row k of L contributes L[k, i] L[k, j]
        cols, vals = c[starts[k]:starts[k + 1]], v[starts[k]:starts[k + 1]]
        out[np.ix_(cols, cols)] += np.outer(vals, vals)
    return out
