"""facesketch.core.nonrigid: the registration code shared by model building (ICT-FaceKit) and
make-cs-face (runtime)."""

import numpy as np
import pytest

from facesketch.core import nonrigid as nr


def _sphere(level=3, radius=50.0):
    v = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, -1]], float)
    f = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1], [5, 2, 1], [5, 3, 2], [5, 4, 3],
                  [5, 1, 4]])
    for _ in range(level):
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), 1)
        uniq, inv = np.unique(e, axis=0, return_inverse=True)
        mid = len(v) + inv.ravel().reshape(3, -1).T
        v = np.concatenate([v, 0.5 * (v[uniq[:, 0]] + v[uniq[:, 1]])])
        a, b, c = f.T
        f = np.concatenate([np.stack([a, mid[:, 0], mid[:, 2]], 1),
                            np.stack([mid[:, 0], b, mid[:, 1]], 1),
                            np.stack([mid[:, 2], mid[:, 1], c], 1), mid])
    return v / np.linalg.norm(v, axis=1, keepdims=True) * radius, f


def test_umeyama_recovers_a_similarity():
    rng = np.random.default_rng(1)
    src = rng.standard_normal((30, 3)) * 40
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    rot = q * np.sign(np.linalg.det(q))
    dst = 1.7 * src @ rot.T + [3.0, -2.0, 5.0]
    s, r, t = nr.umeyama(src, dst)
    assert abs(s - 1.7) < 1e-9 and np.allclose(r, rot) and np.allclose(t, [3, -2, 5])


def test_closest_points_match_brute_force():
    rng = np.random.default_rng(2)
    a, b, c = (rng.standard_normal((200, 3)) for _ in range(3))
    p = rng.standard_normal((200, 3)) * 2
    q, bary = nr.closest_points_on_triangles(p, a, b, c)
    assert np.allclose(bary.sum(1), 1) and (bary >= 0).all()
    # brute force over a fine barycentric grid: never closer than the answer
    g = np.stack(np.meshgrid(np.linspace(0, 1, 41), np.linspace(0, 1, 41)), -1).reshape(-1, 2)
    g = g[g.sum(1) <= 1]
    w = np.concatenate([1 - g.sum(1, keepdims=True), g], 1)
    pts = w[None, :, :1] * a[:, None] + w[None, :, 1:2] * b[:, None] + w[None, :, 2:] * c[:, None]
    best = np.linalg.norm(pts - p[:, None], axis=2).min(1)
    assert (np.linalg.norm(q - p, axis=1) <= best + 1e-9).all()


def test_nonrigid_fit_moves_a_sphere_onto_an_ellipsoid_and_honours_exclude():
    x0, f = _sphere(3, 50.0)
    tv, tf = _sphere(4, 1.0)
    tv = tv * [60.0, 45.0, 50.0]
    surf = nr.Surface(tv, tf)
    lap, _, _ = nr.laplacian(len(x0), f)
    lm = np.array([0, 1, 2])
    target = tv[[np.argmax(tv[:, 2]), np.argmax(tv[:, 0]), np.argmax(tv[:, 1])]]
    x = nr.nonrigid_fit(x0, f, surf, lm, target, np.ones(3), lap)
    _, _, _, d, _ = surf.query(x)
    _, _, _, d0, _ = surf.query(x0)
    assert np.median(d) < 0.2 * np.median(d0) and np.median(d) < 1.0
    assert np.linalg.norm(x[lm] - target, axis=1).max() < 1.0
    # excluded vertices take no closest-point term: they stay farther from the surface
    ex = np.zeros(len(x0), bool)
    ex[x0[:, 0] > 30] = True
    ex[lm] = False
    x2 = nr.nonrigid_fit(x0, f, surf, lm, target, np.ones(3), lap, exclude=ex)
    _, _, _, d2, _ = surf.query(x2)
    assert np.median(d2[ex]) > 2 * np.median(d[ex])
    # start: the same fit from its own result converges to about the same place
    x3 = nr.nonrigid_fit(x0, f, surf, lm, target, np.ones(3), lap, start=x)
    assert np.abs(x3 - x).max() < 2.0


def test_orient_front_flips_inward_triangles():
    v, f = _sphere(2)
    assert (nr.orient_front(v, f) == f).all()
    assert (nr.orient_front(v, f[:, ::-1]) == f).all()


def test_ict_module_uses_this_code():
    """Model building registers ICT-FaceKit with these functions (one copy of the code)."""
    from facesketch.building import ict

    assert ict.umeyama is nr.umeyama and ict._Surface is nr.Surface
    assert ict._laplacian is nr.laplacian and ict._orient_front is nr.orient_front
    assert ict._ICT_FIT == nr.FitSettings(ict.STIFFNESS, ict.ITERS_PER_STIFFNESS,
                                          ict.LANDMARK_WEIGHT, ict.MIN_NORMAL_COS,
                                          ict.MAX_CORR_DIST_MM)


def test_grid_knn_is_exact():
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(3)
    v, f = _sphere(4, 50.0)
    pts = v[f].mean(1)
    q = np.concatenate([rng.standard_normal((300, 3)) * 30, v[:200] * 1.05,
                        rng.standard_normal((5, 3)) * 400])  # inside, near, far away
    g = nr.GridKnn(pts)
    d1, i1 = g.query(q, k=8)
    d2, i2 = cKDTree(pts).query(q, k=8)
    assert np.allclose(d1[:, 0], d2[:, 0])  # the nearest is exact
    assert np.allclose(d1, np.linalg.norm(pts[i1] - q[:, None], axis=2))  # true distances
    assert (np.diff(d1, axis=1) >= 0).all() and (d1 >= d2 - 1e-12).all()
    d1, i1 = g.query(q[:10])
    assert i1.shape == (10,) and np.allclose(d1, d2[:10, 0])


def test_numpy_only_fit_matches_the_scipy_one(monkeypatch):
    """Inside Blender there is no scipy: the grid and the dense solve give the same fit."""
    x0, f = _sphere(3, 50.0)
    tv, tf = _sphere(4, 1.0)
    tv = tv * [60.0, 45.0, 50.0]
    lm = np.array([0, 1, 2])
    target = tv[[np.argmax(tv[:, 2]), np.argmax(tv[:, 0]), np.argmax(tv[:, 1])]]
    lap, _, _ = nr.laplacian(len(x0), f)
    ref = nr.nonrigid_fit(x0, f, nr.Surface(tv, tf), lm, target, np.ones(3), lap)
    monkeypatch.setattr(nr, "_NATIVE", [None])  # no native core either
    monkeypatch.setattr(nr, "sp", None)
    monkeypatch.setattr(nr, "cKDTree", None)
    dense, _, _ = nr.laplacian(len(x0), f)
    assert isinstance(dense, np.ndarray) and np.allclose(dense, lap.toarray())
    surf = nr.Surface(tv, tf)
    assert isinstance(surf.tree, nr.GridKnn)
    x = nr.nonrigid_fit(x0, f, surf, lm, target, np.ones(3), dense)
    assert np.abs(x - ref).max() < 1e-3  # mm: rounding of a dense vs a sparse solve


def _ellipsoid_case():
    x0, f = _sphere(3, 50.0)
    tv, tf = _sphere(4, 1.0)
    tv = tv * [60.0, 45.0, 50.0]
    lm = np.array([0, 1, 2])
    target = tv[[np.argmax(tv[:, 2]), np.argmax(tv[:, 0]), np.argmax(tv[:, 1])]]
    return x0, f, tv, tf, lm, target


def test_native_surface_is_exact(native):
    """The native BVH gives the brute-force closest point over every triangle; the scipy
    candidates (nearest centroids) are never closer."""
    rng = np.random.default_rng(7)
    v, f = _sphere(3, 50.0)
    v = v * [1.2, 0.8, 1.0] + rng.standard_normal(v.shape) * 2.0  # bumpy
    q = np.concatenate([rng.standard_normal((300, 3)) * 40, v[:100] * 1.1])
    surf = nr.Surface(v, f, native=True)
    assert surf.exact is not None
    tri, bary, pt, d, _ = surf.query(q)
    a, b, c = (np.broadcast_to(v[f[:, j]], (len(q), len(f), 3)) for j in range(3))
    qq, _ = nr.closest_points_on_triangles(np.broadcast_to(q[:, None], a.shape), a, b, c)
    brute = np.linalg.norm(qq - q[:, None], axis=2).min(1)
    assert np.allclose(d, brute, atol=1e-9)
    assert np.allclose(np.einsum("nj,njk->nk", bary, v[f[tri]]), pt, atol=1e-9)
    assert np.allclose(np.linalg.norm(pt - q, axis=1), d)
    _, _, _, d_kd, _ = nr.Surface(v, f, native=False).query(q)
    assert (d <= d_kd + 1e-9).all()
    # points on the surface: distance 0
    on = (v[f[:50]] * np.array([0.2, 0.3, 0.5])[:, None]).sum(1)
    _, _, _, d_on, _ = surf.query(on)
    assert d_on.max() < 1e-9


def test_native_fit_matches_the_scipy_one(native, monkeypatch):
    """The wrap's kernels (native BVH + sparse LDL^T) give the scipy fit, also without scipy
    (as inside Blender, where the Laplacian is dense)."""
    x0, f, tv, tf, lm, target = _ellipsoid_case()
    lap, _, _ = nr.laplacian(len(x0), f)
    ref = nr.nonrigid_fit(x0, f, nr.Surface(tv, tf, native=False), lm, target, np.ones(3), lap)
    x = nr.nonrigid_fit(x0, f, nr.Surface(tv, tf, native=True), lm, target, np.ones(3), lap)
    assert np.abs(x - ref).max() < 0.05  # mm on a 50 mm sphere (exact vs candidate points)
    monkeypatch.setattr(nr, "sp", None)
    monkeypatch.setattr(nr, "cKDTree", None)
    dense, _, _ = nr.laplacian(len(x0), f)
    surf = nr.Surface(tv, tf)  # default without scipy: native
    assert surf.exact is not None
    x2 = nr.nonrigid_fit(x0, f, surf, lm, target, np.ones(3), dense)
    assert np.abs(x2 - x).max() < 1e-9


def test_native_kernels_refuse_bad_input(native):
    v, f = _sphere(1, 1.0)
    with pytest.raises(ValueError, match="outside"):
        native.TriangleMeshClosestPoint(v, np.array([[0, 1, len(v)]]))
    bad = v.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        native.TriangleMeshClosestPoint(bad, f)
    with pytest.raises(ValueError, match="finite"):
        native.TriangleMeshClosestPoint(v, f).query(np.array([[0.0, np.inf, 0.0]]))
    lap, _, _ = nr.laplacian(len(v), f)
    coo = lap.tocoo()
    s = native.SparseSpdSolver(len(v), len(v), coo.row, coo.col, coo.data)
    with pytest.raises(ValueError, match="outside"):
        native.SparseSpdSolver(len(v), len(v), coo.row + 1, coo.col, coo.data)
    with pytest.raises(RuntimeError, match="positive definite"):
        s.factorize(1.0, np.zeros(len(v)))  # L^T L alone is singular
    s.factorize(2.0, np.ones(len(v)))
    b = np.random.default_rng(0).standard_normal((len(v), 3))
    x = s.solve(b)
    a = 2.0 * (lap.T @ lap).toarray() + np.eye(len(v))
    assert np.abs(a @ x - b).max() < 1e-10
    with pytest.raises(ValueError, match="rows"):
        s.solve(b[:-1])
