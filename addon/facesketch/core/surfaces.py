"""The surface methods, landmarks -> face surface (paper section 6.1 and the baselines of
section 8), bpy-free. Each is ``f(rec, landmarks, settings, info) -> vertices``: ``rec`` a loaded
Reconstructor, ``landmarks`` the 3D landmarks (#83 by 3 mm), ``settings`` the user's Settings,
``info`` the report's ``surface`` dict to add to; the result is #V by 3 mm on the template.
They are registered, with their labels, in :data:`.options.METHOD`.
"""

from __future__ import annotations

import numpy as np

#: Landmark noise variance (mm^2) of the linear baseline's MAP fit.
LINEAR_NOISE_MM2 = 1.0
#: The method ``auto`` runs, by the model's training population (``tools/facesketch evaluate``
#: on both held-out sets, README "Issue 14"): with at least AUTO_LINEAR_SUBJECTS subjects
#: (the 300- and 600-subject populations) linear has the lowest similarity-aligned error and the
#: lowest error given the true landmarks on both sets; with fewer (the paper's 100, and 150)
#: meshik has, averaged over the two sets.
AUTO_LINEAR_SUBJECTS = 300


def auto_method(rec) -> str:
    """The method ``auto`` runs for the loaded model (see AUTO_LINEAR_SUBJECTS): fixed once per
    loaded model, the Reconstructor keeps it (``rec.auto_method``, set when it loads)."""
    name = getattr(rec, "auto_method", None)
    if isinstance(name, str):
        return name
    return "linear" if rec.model.num_subjects >= AUTO_LINEAR_SUBJECTS else "meshik"


def meshik(rec, landmarks, settings, info) -> np.ndarray:
    """MeshIK (section 6.1): the group's eigen-surfaces bent to the landmarks (soft constraints),
    Gauss-Newton over the blend weights, x eliminated by the prefactored solve."""
    group, fallback = rec.group_for(settings)
    r = rec.solver.solve(rec.examples(group), landmarks)
    info.update(group=group, group_fallback=fallback, iterations=r.iterations,
                converged=r.converged, landmark_rms_mm=round(r.landmark_rms_mm, 4),
                energy=[round(e, 4) for e in r.energy],
                eigen_surfaces=rec.examples(group).count)
    return np.asarray(r.vertices)


def linear(rec, landmarks, settings, info) -> np.ndarray:
    """The MAP fit of the vertex PCA to the landmarks, LINEAR_NOISE_MM2 noise."""
    v = rec.fs.linear_landmark_fit(rec.vertex_pca(), rec.landmark_vertices, landmarks,
                                   LINEAR_NOISE_MM2)
    info["vertex_pca_components"] = rec.vertex_pca().num_components
    return np.asarray(v)


def aligned_mean(rec, landmarks, info) -> np.ndarray:
    """The mean face similarity-aligned (Umeyama, with scale) to the landmarks (#V by 3)."""
    t = rec.fs.similarity_transform(rec.mean[rec.landmark_vertices], landmarks, True)
    info["similarity_scale"] = round(t.scale, 5)
    return np.asarray(t.apply(rec.mean))


def mean(rec, landmarks, settings, info) -> np.ndarray:
    """The mean face, only moved, rotated and scaled onto the landmarks."""
    return aligned_mean(rec, landmarks, info)


def auto(rec, landmarks, settings, info) -> np.ndarray:
    """The measured most accurate method for this model (:func:`auto_method`); the report
    names it."""
    name = auto_method(rec)  # the Reconstructor's, chosen when the model was loaded
    info["auto"] = name
    return globals()[name](rec, landmarks, settings, info)  # options imports this module


def rbf(rec, landmarks, settings, info) -> np.ndarray:
    """The aligned mean face deformed by biharmonic RBFs (phi = r, affine term), the landmarks
    being the control points."""
    aligned = aligned_mean(rec, landmarks, info)
    v = rec.fs.rbf_deformation(aligned, aligned[rec.landmark_vertices], landmarks)
    info["kernel"] = "biharmonic r, affine term"
    return np.asarray(v)
