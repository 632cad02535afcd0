"""The calibrated size prior (issue 14 item 3), fitted at model build on the training subjects.

Under perspective projection size and distance are exactly ambiguous, so the 3D landmark
estimate takes its size from the prior, and that size is biased (the estimate shrinks toward the
prior, and the prior's size is weakly tied to the 2D shape). At build time every training subject
is reconstructed **leave-one-out**: its landmarks are projected by a camera drawn like the
evaluation protocol's (distance U(450, 900) mm, 1 px noise; its own seed), and estimated with a
landmark PCA of the *other* training subjects (as many components as the model's) and the mean of
the other members of its gender x ethnicity group as the prior mean, as the runtime does. The
size ratio is the similarity scale of the estimated landmarks onto the true ones. The
correction is the geometric mean of the ratios, ``factor`` (estimate x factor is unbiased on the
training population), and ``log_std`` the standard deviation of the log ratio after it (the
uncertainty of the size, core/uncertainty.py). Nothing held-out is used.

It is stored in the bundle manifest (format version 3) under ``size_calibration``.
"""

from __future__ import annotations

import math

import numpy as np

from ..core import known_size as _known_size

#: The version of the ``size_calibration`` entry (core/known_size.py checks it when loading).
VERSION = _known_size.CALIBRATION_VERSION
SEED = 4141
NOISE_PX = 1.0
IMAGE_SIDE = 1024
DISTANCE_MM = (450.0, 900.0)
OFFSET_MM = 15.0
FACE_FILL = 0.7
FACE_HEIGHT_MM = 200.0
#: Groups with fewer members use the overall mean (reconstruct.MIN_GROUP_SIZE).
MIN_GROUP_SIZE = 8


def fit(fs, model) -> dict:
    """The ``size_calibration`` entry for a loaded statistical model (native module ``fs``); the
    model's deformation groups give each training subject's group (its prior mean)."""
    lm = np.asarray(model.subject_landmarks, float)            # N by 3L
    n, d = lm.shape
    nl = d // 3
    k = int(model.landmark_pca.num_components)
    groups = {g.group: list(g.subjects) for g in model.deformation}
    member = {}
    for g, subs in groups.items():
        if g == "all":
            continue
        for s in subs:
            member[int(s)] = g
    rng = np.random.default_rng(SEED)
    ratios = []
    kept = []       # (estimated landmarks, posterior covariance, truth) per subject
    pp = (IMAGE_SIDE / 2.0, IMAGE_SIDE / 2.0)
    for j in range(n):
        dist = float(rng.uniform(*DISTANCE_MM))
        dx, dy = (float(v) for v in rng.uniform(-OFFSET_MM, OFFSET_MM, 2))
        noise = rng.standard_normal((nl, 2))
        others = np.delete(np.arange(n), j)
        p = fs.pca(np.ascontiguousarray(lm[others]), 1.0, k)
        est = fs.LandmarkEstimator(p)
        g = member.get(j)
        mates = [s for s in groups.get(g, []) if s != j] if g else []
        prior = lm[mates].mean(axis=0) if len(mates) + 1 >= MIN_GROUP_SIZE else lm[others].mean(axis=0)
        focal = FACE_FILL * IMAGE_SIDE * dist / FACE_HEIGHT_MM
        cam = fs.Camera(fs.Projection.PERSPECTIVE, focal, pp, IMAGE_SIDE, IMAGE_SIDE)
        truth = np.ascontiguousarray(lm[j].reshape(nl, 3))
        uv = np.asarray(fs.LandmarkEstimator.project(truth, cam, np.array([dx, dy, dist]), 0.0))
        uv = uv + NOISE_PX * noise
        e = est.estimate(np.ascontiguousarray(uv), [True] * nl, cam,
                         prior_mean=np.ascontiguousarray(prior))
        t = fs.similarity_transform(np.ascontiguousarray(e.landmarks), truth, True)
        ratios.append(float(t.scale))            # truth size / estimated size
        post = fs.landmark_posterior(est, e, [True] * nl, cam, pixel_noise_px=NOISE_PX)
        kept.append((np.asarray(e.landmarks), np.asarray(post.covariance), truth))
    logs = np.log(np.asarray(ratios))
    mean_log = float(logs.mean())
    factor, log_std = math.exp(mean_log), float(logs.std(ddof=1))
    # The landmark posterior's scale (core/uncertainty.py): the PPCA's isotropic noise under-states
    # how far a face is from the prior's subspace; the RMS z-score of the leave-one-out errors
    # (calibrated landmarks, pose removed) under the predicted covariance (the posterior, scaled
    # with the factor, plus the size term log_std^2 d d^T) is the factor to widen it by.
    from ..core import uncertainty as _uncertainty

    z2 = []
    for x, cov, truth in kept:
        m = x.mean(axis=0)
        xc = m + factor * (x - m)
        d = log_std * (xc - xc.mean(axis=0)).ravel()
        total = factor ** 2 * cov + np.outer(d, d)
        q = _uncertainty.motion_basis(xc)
        var = _uncertainty.projected_diag(total, q)
        t = fs.similarity_transform(np.ascontiguousarray(xc), truth, False)
        err = (np.asarray(t.apply(np.ascontiguousarray(xc))) - truth).ravel()
        z2.append(err ** 2 / np.maximum(var, 1e-12))
    posterior_scale = float(math.sqrt(np.mean(z2)))
    return {"version": VERSION, "factor": round(factor, 6),
            "log_std": round(log_std, 6),
            "posterior_scale": round(posterior_scale, 6),
            "bias_before": round(math.exp(-mean_log) - 1.0, 6),
            "subjects": int(n), "method": "leave-one-out on the training subjects, evaluate-like "
            f"camera, {NOISE_PX:g} px noise, seed {SEED}"}


def fit_surface(fs, model, train_vertices: np.ndarray, noise_mm2: float) -> float:
    """The surface part's scale (core/uncertainty.py): each training subject's surface fitted
    by the linear map of a vertex PCA of the *other* subjects (as many components as the model's)
    to its true landmarks; the RMS z-score of the errors (pose removed) under the predicted
    covariance s2 A^-1 of that map is the factor to widen the synthesis part by."""
    from ..core import uncertainty as _uncertainty

    verts = np.asarray(train_vertices, float)
    n, nv, _ = verts.shape
    flat = verts.reshape(n, -1)
    k = int(model.vertex_pca.num_components)
    lmv = list(model.landmark_vertices)
    rows = np.ravel([[3 * v, 3 * v + 1, 3 * v + 2] for v in lmv])
    z2 = []
    for j in range(n):
        others = np.delete(np.arange(n), j)
        p = fs.pca(np.ascontiguousarray(flat[others]), 1.0, k)
        phi = np.asarray(p.components, float).T
        lam = np.asarray(p.variances, float)
        phi_l = phi[rows]
        a = phi_l.T @ phi_l + np.diag(noise_mm2 / lam)
        ainv = np.linalg.inv(a)
        truth = verts[j]
        b = ainv @ (phi_l.T @ (flat[j][rows] - np.asarray(p.mean)[rows]))
        fit_v = (np.asarray(p.mean) + phi @ b).reshape(nv, 3)
        q = _uncertainty.motion_basis(fit_v)
        phr = phi - q @ (q.T @ phi)
        var = _uncertainty.rows_var(phr, noise_mm2 * 0.5 * (ainv + ainv.T))
        t = fs.similarity_transform(np.ascontiguousarray(fit_v), np.ascontiguousarray(truth), False)
        err = (np.asarray(t.apply(np.ascontiguousarray(fit_v))) - truth).ravel()
        z2.append(err ** 2 / np.maximum(var, 1e-12))
    return float(math.sqrt(np.mean(z2)))

