"""Per-reconstruction uncertainty (issue 14 item 5), bpy-free.

The 3D landmarks' posterior given the placed 2D landmarks (native ``landmark_posterior``: the
paper's PPCA landmark model linearised at the estimate, the camera marginalised, pixel noise
``PIXEL_NOISE_PX``) is propagated to the surface through the linear Gaussian surface map of the
vertex PCA (Phi: 3#V by #K, variances Lambda; the ``linear`` method's MAP fit):

    b | S  ~  N(G (S - mu_L),  s2 A^-1),   A = Phi_L^T Phi_L + s2 Lambda^-1,   G = A^-1 Phi_L^T
    Cov(b) = G Sigma_S G^T + s2 A^-1                      (law of total covariance)
    Cov(v) = Phi Cov(b) Phi^T

with s2 = surfaces.LINEAR_NOISE_MM2. The first term is the landmark posterior carried through
the surface map, the second what the landmarks leave open of the surface (the synthesis step's
own uncertainty). This is exact for ``linear`` and an approximation for the other methods (the
same map stands in for MeshIK's, whose Jacobian is not formed).

Both are the uncertainty of the *shape*: the pose the sketch cannot tell is removed, as
``evaluate`` removes it, by projecting the covariance onto the complement of the infinitesimal
rigid motions of the points (a rigid alignment of the error, to first order). With a known size
(known_size.py) the scale about the centroid is removed too (it is known) and the covariance is
scaled by k^2.

The size and the scales come from the bundle's ``size_calibration`` (format version 3,
building/size_calibration.py; fitted leave-one-out on the *training* subjects at build, never
on held-out data): ``log_std`` adds the measured spread of the estimated size along the scaling
direction (the PPCA ties size to the 2D shape too tightly), ``posterior_scale`` widens the
landmark covariance and ``surface_scale`` the synthesis part, each to an RMS z-score of 1 on the
leave-one-out errors. A bundle without it gets the raw model (scales 1, no size term), which is
overconfident (docs/uncertainty.md).

The per-vertex ``uncertainty_mm`` is the per-axis RMS standard deviation sqrt(tr Sigma_v / 3)
(mm); per-axis standard deviations are kept beside it. It costs a few ms, so it is computed on a
full reconstruction (pipeline.run), never on a live re-solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import surfaces as _surfaces

#: The standard deviation of a placed landmark's pixel coordinates the posterior assumes (px):
#: the evaluation protocol's 1 px noise.
PIXEL_NOISE_PX = 1.0
#: The file the pipeline writes the per-vertex uncertainty to (an addition to INTERFACE.md).
FILE_NAME = "uncertainty.npz"
#: The Blender colour attribute of the face that shows it.
ATTRIBUTE = "FaceSketch Uncertainty"


@dataclass
class Uncertainty:
    """One reconstruction's uncertainty."""

    landmark_std_mm: np.ndarray     # 83 by 3, per axis (mm)
    vertex_axis_std_mm: np.ndarray  # #V by 3, per axis (mm)
    vertex_std_mm: np.ndarray       # #V: sqrt(tr Sigma_v / 3) (mm), the "uncertainty_mm"
    vertex_landmark_part_mm: np.ndarray  # #V: the part from the landmark posterior
    report: dict

    def arrays(self) -> dict:
        """The arrays of ``uncertainty.npz`` (float32)."""
        return {"uncertainty_mm": self.vertex_std_mm.astype(np.float32),
                "vertex_axis_std_mm": self.vertex_axis_std_mm.astype(np.float32),
                "vertex_landmark_part_mm": self.vertex_landmark_part_mm.astype(np.float32),
                "landmark_std_mm": self.landmark_std_mm.astype(np.float32)}


def motion_basis(points: np.ndarray, scale: bool = False) -> np.ndarray:
    """An orthonormal basis (3#P by 6, or 7 with ``scale``) of the infinitesimal rigid motions
    (and the scaling about the centroid) of #P by 3 points, in x0 y0 z0 x1 ... order."""
    p = np.asarray(points, float)
    c = p - p.mean(axis=0)
    n = len(p)
    cols = []
    for a in range(3):
        t = np.zeros((n, 3))
        t[:, a] = 1.0
        cols.append(t.ravel())
    for a in range(3):
        w = np.zeros(3)
        w[a] = 1.0
        cols.append(np.cross(w, c).ravel())
    if scale:
        cols.append(c.ravel())
    q, _ = np.linalg.qr(np.stack(cols, axis=1))
    return q


def _median(v: np.ndarray) -> float:
    """The median (np.median imports numpy.ma: 10-15 ms on a cold one-shot run)."""
    s = np.sort(np.asarray(v, float))
    n = len(s)
    return float(0.5 * (s[(n - 1) // 2] + s[n // 2]))


def _remove(mat: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """(I - Q Q^T) mat."""
    return mat - basis @ (basis.T @ mat)


class _SurfaceMap:
    """The vertex PCA's linear map, prepared once per model."""

    def __init__(self, rec):
        p = rec.vertex_pca()
        phi = np.asarray(p.components, float).T           # 3#V by K
        lam = np.asarray(p.variances, float)
        rows = np.ravel([[3 * v, 3 * v + 1, 3 * v + 2] for v in rec.landmark_vertices])
        phi_l = phi[rows]
        s2 = float(_surfaces.LINEAR_NOISE_MM2)
        a = phi_l.T @ phi_l + np.diag(s2 / lam)
        ainv = np.linalg.inv(a)
        self.phi = phi
        self.g = ainv @ phi_l.T                              # K by 3#L
        self.surface_cov = 0.5 * s2 * (ainv + ainv.T)        # K by K
        self.surface_root = psd_root(self.surface_cov)       # R R^T = surface_cov, per model
        self.components = phi.shape[1]


def _surface_map(rec) -> _SurfaceMap:
    m = getattr(rec, "_uncertainty_map", None)
    if m is None:
        m = rec._uncertainty_map = _SurfaceMap(rec)
    return m


def projected_diag(cov: np.ndarray, q: np.ndarray) -> np.ndarray:
    """diag((I - Q Q^T) cov (I - Q Q^T)) for an orthonormal Q (D by r), in O(D^2 r)."""
    cq = cov @ q
    m = q.T @ cq
    return np.diag(cov) - 2.0 * (q * cq).sum(axis=1) + ((q @ m) * q).sum(axis=1)


def psd_root(cov: np.ndarray) -> np.ndarray:
    """R with R R^T = cov for a PSD cov (by its eigendecomposition: robust to rank loss)."""
    w, u = np.linalg.eigh(0.5 * (cov + cov.T))
    return u * np.sqrt(np.clip(w, 0.0, None))


def rows_var(m: np.ndarray, cov: np.ndarray | None = None, root: np.ndarray | None = None) -> np.ndarray:
    """diag(m cov m^T) for a PSD cov, or for cov = root root^T (a cached :func:`psd_root`)."""
    r = psd_root(cov) if root is None else root
    return ((m @ r) ** 2).sum(axis=1)


def landmark_posterior(rec, lf, settings, estimate, pixel_noise_px: float = PIXEL_NOISE_PX):
    """The native posterior of an estimate of ``rec.landmarks3d(lf, ...)``."""
    cam = rec.camera(lf, settings.projection)
    return rec.fs.landmark_posterior(rec.estimator, estimate, [bool(o) for o in lf.observed], cam,
                                     pixel_noise_px=float(pixel_noise_px))


def compute(rec, lf, settings, estimate, landmarks: np.ndarray, vertices: np.ndarray,
            size_scale: float = 1.0, known_size: bool = False,
            pixel_noise_px: float = PIXEL_NOISE_PX) -> Uncertainty:
    """The uncertainty of one reconstruction: its estimate (from ``rec.sized_landmarks3d``), the
    landmarks and vertices it produced, the known-size factor k and whether a size was known."""
    if not (np.isfinite(pixel_noise_px) and pixel_noise_px > 0):
        raise ValueError(f"pixel noise must be > 0 px, got {pixel_noise_px!r}")
    post = landmark_posterior(rec, lf, settings, estimate, pixel_noise_px)
    cov_s = np.asarray(post.covariance) * float(size_scale) ** 2    # 3#L by 3#L
    lm = np.asarray(landmarks, float)
    verts = np.asarray(vertices, float)
    # The size: the PPCA ties it to the 2D shape more tightly than faces do (the landmark PCA
    # keeps 95% of the variance, the rest is isotropic), so its posterior along the scaling
    # direction is too narrow. The bundle's calibrated size prior (known_size.calibrate) measured
    # the real spread of the estimated size on the training subjects, leave-one-out: log_std.
    # It is added along the scaling about the centroid, d = vec(X - m): Sigma_S += log_std^2 d d^T.
    calib = getattr(getattr(rec, "bundle", None), "size_calibration", None)
    size_term = None
    d = None
    if not known_size and calib is not None:
        size_term = float(calib["log_std"])
        d = size_term * (lm - lm.mean(axis=0)).ravel()
    # The posterior's own calibration (leave-one-out on the training subjects, at build:
    # building/size_calibration.py): its covariance widened by posterior_scale^2.
    post_scale = float(calib.get("posterior_scale", 1.0)) if calib is not None else 1.0
    cov_s = post_scale ** 2 * cov_s
    if d is not None:
        d = post_scale * d
    # The landmarks' shape uncertainty: pose (and a known scale) removed.
    ql = motion_basis(lm, scale=known_size)
    lm_var = projected_diag(cov_s, ql)
    if d is not None:
        lm_var = lm_var + _remove(d[:, None], ql)[:, 0] ** 2
    lm_var = lm_var.reshape(-1, 3)
    smap = _surface_map(rec)
    qv = motion_basis(verts, scale=known_size)
    phi = _remove(smap.phi, qv)                                       # 3#V by K
    cov_b_lm = smap.g @ cov_s @ smap.g.T
    if d is not None:
        gd = smap.g @ d
        cov_b_lm = cov_b_lm + np.outer(gd, gd)
    var_lm = rows_var(phi, cov_b_lm).reshape(-1, 3)
    surf_scale = float(calib.get("surface_scale", 1.0)) if calib is not None else 1.0
    var_surf = surf_scale ** 2 * rows_var(phi, root=smap.surface_root).reshape(-1, 3)
    var = var_lm + var_surf
    axis_std = np.sqrt(var)
    vstd = np.sqrt(var.sum(axis=1) / 3.0)
    lm_part = np.sqrt(var_lm.sum(axis=1) / 3.0)
    method = settings.method
    report = {
        "model": "PPCA landmark posterior (linearised, camera marginalised) through the vertex "
                 "PCA's linear surface map; pose removed" + (", known scale removed" if known_size else ""),
        "exact_for_method": method == "linear" or (method == "auto" and _surfaces.auto_method(rec) == "linear"),
        "pixel_noise_px": float(pixel_noise_px),
        "posterior_scale": post_scale,
        "surface_scale": surf_scale,
        "size_log_std": size_term if size_term is not None else (
            "known size" if known_size else "none: the bundle has no size calibration"),
        "placed": int(post.placed),
        "landmarks_std_mm": {"mean": round(float(np.sqrt((lm_var.sum(axis=1) / 3).clip(0)).mean()), 4),
                             "max": round(float(np.sqrt((lm_var.sum(axis=1) / 3).clip(0)).max()), 4)},
        "vertex_std_mm": {"mean": round(float(vstd.mean()), 4), "max": round(float(vstd.max()), 4),
                          "median": round(_median(vstd), 4)},
        "vertex_landmark_part_mm": {"mean": round(float(lm_part.mean()), 4)},
        "file": FILE_NAME,
    }
    return Uncertainty(landmark_std_mm=np.sqrt(lm_var.clip(0)), vertex_axis_std_mm=axis_std,
                       vertex_std_mm=vstd, vertex_landmark_part_mm=lm_part, report=report)


def from_result(rec, lf, settings, result) -> Uncertainty:
    """The uncertainty of a ``rec.reconstruct(lf, settings)`` result."""
    return compute(rec, lf, settings, result.estimate, result.landmarks3d, result.vertices,
                   size_scale=result.size_scale, known_size="known_size" in result.report)


def for_surface(rec, lf, settings, landmarks: np.ndarray, vertices: np.ndarray) -> Uncertainty:
    """The uncertainty of the surface ``vertices`` made from ``landmarks`` =
    ``rec.sized_landmarks3d(lf, settings)``'s (the estimate is made again: about 3 ms)."""
    est, _lm3, _c, k, size_info = rec.sized_landmarks3d(lf, settings)
    return compute(rec, lf, settings, est, landmarks, vertices, size_scale=k,
                   known_size=size_info is not None)


def for_geometry(rec, geom) -> Uncertainty:
    """The uncertainty of the human surface of a pipeline.Geometry (its request's landmarks and
    settings; its estimate when it carries one, else it is made again)."""
    req = geom.request
    est = getattr(geom, "estimate", None)
    if est is None:
        return for_surface(rec, req.landmarks, req.settings, geom.landmarks3d, geom.vertices)
    return compute(rec, req.landmarks, req.settings, est, geom.landmarks3d, geom.vertices,
                   size_scale=geom.size_scale, known_size="known_size" in geom.report)


def write_npz(unc: Uncertainty, path) -> None:
    """Write ``uncertainty.npz`` (arrays of :meth:`Uncertainty.arrays`) at ``path``."""
    with open(path, "wb") as fh:
        np.savez(fh, **unc.arrays())


def heat_colors(vertex_std_mm: np.ndarray, vmax_mm: float | None = None) -> np.ndarray:
    """RGBA (0..1, #V by 4) of a blue (certain) -> red (uncertain) heat map of the per-vertex
    std; ``vmax_mm`` (default: the max) maps to red."""
    s = np.asarray(vertex_std_mm, float)
    top = float(vmax_mm) if vmax_mm is not None else float(s.max() if s.size else 1.0)
    t = np.clip(s / max(top, 1e-9), 0.0, 1.0)
    rgba = np.empty((len(s), 4))
    rgba[:, 0] = np.clip(1.5 * t - 0.25, 0, 1) ** 0.8
    rgba[:, 1] = np.clip(1.0 - 2.0 * np.abs(t - 0.5), 0, 1)
    rgba[:, 2] = np.clip(1.25 - 1.5 * t, 0, 1)
    rgba[:, 3] = 1.0
    return rgba
