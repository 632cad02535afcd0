"""Transfer of the ICT-FaceKit identity shape modes onto the face template.

bpy-free (numpy + scipy). Reads the open data (``$FACESKETCH_DATA`` or ``../shared/data``),
never copies it.

Steps (:func:`register_ict`):

1. Similarity (Umeyama) from ICT centimetres to the template frame (mm) on a table of
   landmark correspondences (template hm08 vertex <-> multi-PIE 68 index, :data:`LANDMARKS`).
2. Non-rigid ICP of the template onto the aligned ICT neutral face-area surface: landmark
   vertices pulled to the ICT landmarks, the other vertices to their closest points on the ICT
   face-area triangles (rejected when the normals disagree, the closest point lies on the ICT
   boundary, or it is too far), regularised by the Laplacian of the displacement, solved as a
   sparse least-squares system per stiffness level (decreasing stiffness).
3. For every fitted template vertex its closest point on the ICT face-area triangles
   (triangle + barycentric weights). Vertices with a valid correspondence are "covered".
4. ``modes[k]`` = ICT identity delta k interpolated at the correspondences, scaled by the
   similarity scale and rotated into the template frame. Uncovered vertices get the harmonic
   (Laplace) extension of the covered values times a smooth fall-off in their geodesic
   (edge-path) distance to the covered set, reaching exactly 0 at ``FADE_RADIUS_MM``.
   Every step is linear in the delta, so the transfer of a sum is the sum of the transfers.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra
from scipy.sparse.linalg import splu

from ..core import nonrigid as _nr
from ..core.paths import data_dir as _data_dir

#: ICT face area: vertices [0:9409], polygons [0:9230] of generic_neutral_mesh.obj (README).
ICT_FACE_VERTICES = 9409
ICT_FACE_POLYGONS = 9230

#: Landmark correspondences: (hm08 base-mesh vertex, multi-PIE 68 index, weight).
#: Multi-PIE side convention (checked on ICT's figure and coordinates): 0-16 jaw from the
#: subject's right, 36-41 the subject's right eye (x < 0 in both ICT and the template frame).
#: Eye corners / lids, nose, mouth, chin come from the mpfb2 Rigify face points
#: (lid.*, nose*, lip.*, chin) and the template midline profile; lids, brows and nostrils were
#: picked as the template vertex nearest to the ICT landmark after a first similarity on the
#: rigid set. Brows are soft (eyebrows are texture on MakeHuman): weight 0.5.
LANDMARKS: tuple[tuple[int, int, float], ...] = (
    # eyes: corners (lid.B.R@head = outer, lid.T.R@head = inner, and mirrors) and lids
    (22, 36, 1.0), (6, 37, 1.0), (4865, 38, 1.0), (67, 39, 1.0), (47, 40, 1.0), (6777, 41, 1.0),
    (6851, 42, 1.0), (11483, 43, 1.0), (6790, 44, 1.0), (6806, 45, 1.0), (13373, 46, 1.0),
    (6831, 47, 1.0),
    # brows (outer end, middle, inner end)
    (5261, 17, 0.5), (229, 19, 0.5), (233, 21, 0.5),
    (7006, 22, 0.5), (7002, 24, 0.5), (11869, 26, 0.5),
    # nose: bridge (nose@head), tip (nose.002@head), subnasale, nostrils
    (132, 27, 1.0), (297, 30, 1.0), (333, 31, 1.0), (308, 32, 1.0), (343, 33, 1.0),
    (7072, 34, 1.0), (7095, 35, 1.0),
    # mouth: corners (lip.T.R.001@tail / lip.T.L.001@tail), lip midpoints outer + inner
    (402, 48, 1.0), (7162, 54, 1.0), (466, 51, 1.0), (492, 57, 1.0), (468, 62, 1.0),
    (474, 66, 1.0),
    # chin (chin@head)
    (5225, 8, 1.0),
)

#: Template vertices farther than this from the ICT surface have no correspondence (mm).
MAX_CORR_DIST_MM = 5.0
#: Correspondences whose normals differ by more than this are rejected (cosine).
MIN_NORMAL_COS = 0.5
#: The modes fade to exactly 0 at this edge-path distance from the covered vertices (mm).
FADE_RADIUS_MM = 12.0
#: Non-rigid ICP stiffness schedule (weight of the displacement-Laplacian term).
STIFFNESS = (50.0, 20.0, 8.0, 3.0, 1.0, 0.5)
ITERS_PER_STIFFNESS = 2
LANDMARK_WEIGHT = 20.0


@dataclass
class IctData:
    neutral: np.ndarray  # 26719 by 3, cm
    deltas: np.ndarray  # 100 by 26719 by 3, cm (float32, memory-mapped)
    triangles: np.ndarray  # face-area triangles (indices < ICT_FACE_VERTICES)
    landmarks: np.ndarray  # 68 multi-PIE landmark vertex indices


@dataclass
class IctTransfer:
    """The ICT -> template registration and the transferred identity modes.

    Similarity: ``template_mm ~= scale * rotation @ ict_cm + translation``.
    ``fitted_vertices``: the template after the non-rigid fit (2041 by 3, mm).
    ``corr_triangle`` (-1: none), ``corr_bary``: each template vertex's closest point on the ICT
    face-area triangles (``ict_triangles``), as ICT vertex indices + barycentric weights.
    ``covered``: valid correspondence; ``fade``: 1 on covered vertices, falls to 0 at
    ``FADE_RADIUS_MM``; ``modes``: 100 by 2041 by 3, mm, template frame.
    """

    scale: float
    rotation: np.ndarray
    translation: np.ndarray
    landmark_template: np.ndarray  # template vertex indices
    landmark_pie: np.ndarray  # multi-PIE indices
    landmark_ict: np.ndarray  # ICT vertex indices
    fitted_vertices: np.ndarray
    ict_triangles: np.ndarray
    corr_triangle: np.ndarray
    corr_bary: np.ndarray
    corr_distance: np.ndarray
    covered: np.ndarray
    fade: np.ndarray
    modes: np.ndarray
    stats: dict
    _ext: tuple = field(default=None, repr=False)  # (uncovered idx, L_UC, splu(L_UU))

    def ict_to_template(self, points_cm: np.ndarray) -> np.ndarray:
        """ICT positions (cm) to the template frame (mm) with the similarity."""
        return self.scale * np.asarray(points_cm, np.float64) @ self.rotation.T + self.translation

    def transfer_delta(self, delta_cm: np.ndarray) -> np.ndarray:
        """Transfer ICT per-vertex displacements (cm; ``(..., n>=9409, 3)``) to the template
        (``(..., 2041, 3)``, mm). Linear in ``delta_cm``."""
        d = np.asarray(delta_cm, np.float64)
        lead = d.shape[:-2]
        d = d.reshape((-1,) + d.shape[-2:])
        tri = self.ict_triangles[np.maximum(self.corr_triangle, 0)]  # V by 3
        vals = np.einsum("vj,kvjc->kvc", self.corr_bary, d[:, tri])
        cov = self.covered
        out = np.zeros_like(vals)
        out[:, cov] = vals[:, cov]
        if self._ext is not None:
            unc, l_uc, lu = self._ext
            k = len(d)
            rhs = -(l_uc @ vals[:, cov].transpose(1, 0, 2).reshape(cov.sum(), k * 3))
            ext = lu.solve(np.asarray(rhs))
            out[:, unc] = ext.reshape(len(unc), k, 3).transpose(1, 0, 2)
        out *= self.fade[None, :, None]
        out = self.scale * out @ self.rotation.T
        return out.reshape(lead + out.shape[-2:])


# ---------------------------------------------------------------------------------------------
# data


def load_ict(data_dir: os.PathLike | str | None = None):
    """Load ICT-FaceKit: (neutral cm 26719x3, deltas 100x26719x3 cm, face-area triangles,
    68 landmark vertex indices)."""
    root = Path(_data_dir(data_dir)) / "ict_facekit"
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: ICT-FaceKit data not found")
    neutral = np.load(root / "neutral_vertices_f32.npy").astype(np.float64)
    deltas = np.load(root / "identity_deltas_f32.npy", mmap_mode="r")
    tris = read_ict_triangles(root.parent, ICT_FACE_POLYGONS)
    if tris.max() >= ICT_FACE_VERTICES:
        raise ValueError("ICT face-area polygons reference vertices outside the face area")
    doc = json.loads((root / "vertex_indices.json").read_text())
    lm = np.asarray(doc["idx_to_landmark_verts"], np.int64)
    return neutral, deltas, tris, lm


def read_ict_triangles(data_dir: os.PathLike | str | None, n_polygons: int) -> np.ndarray:
    """The first ``n_polygons`` polygons of ``generic_neutral_mesh.obj``, fan-triangulated
    (ICT's parts are polygon ranges, README: 9230 = the face area, 11144 = + head and neck,
    13226 = + mouth socket)."""
    path = Path(_data_dir(data_dir)) / "ict_facekit" / "generic_neutral_mesh.obj"
    tris = []
    n_poly = 0
    with open(path, "r", encoding="utf-8") as fh:
        for line in fh:
            if line.startswith("f "):
                idx = [int(tok.split("/")[0]) - 1 for tok in line.split()[1:]]
                for j in range(1, len(idx) - 1):
                    tris.append((idx[0], idx[j], idx[j + 1]))
                n_poly += 1
                if n_poly == n_polygons:
                    break
    if n_poly < n_polygons or not tris:
        raise ValueError(f"{path}: {n_poly} polygons, ICT-FaceKit's mesh has more than "
                         f"{n_polygons} (an incomplete copy of the open data?)")
    return np.asarray(tris, np.int64)


# ---------------------------------------------------------------------------------------------
# geometry helpers: the generic registration code lives in facesketch.core.nonrigid (runtime);
# the private names stay for the callers (expressions.py) and the ICT settings above.

_ICT_FIT = _nr.FitSettings(stiffness=STIFFNESS, iters_per_stiffness=ITERS_PER_STIFFNESS,
                           landmark_weight=LANDMARK_WEIGHT, min_normal_cos=MIN_NORMAL_COS,
                           max_corr_dist=MAX_CORR_DIST_MM)
umeyama = _nr.umeyama
closest_points_on_triangles = _nr.closest_points_on_triangles
_tri_normals = _nr.tri_normals
_vertex_normals = _nr.vertex_normals
_orient_front = _nr.orient_front
_Surface = _nr.Surface
_laplacian = _nr.laplacian


# ---------------------------------------------------------------------------------------------
# registration


def _template_landmarks(template):
    idx = {int(h): i for i, h in enumerate(template.hm08_vertices)}
    missing = [h for h, _, _ in LANDMARKS if h not in idx]
    if missing:
        raise ValueError(f"landmark hm08 vertices not in the template: {missing}")
    tv = np.asarray([idx[h] for h, _, _ in LANDMARKS], np.int64)
    pie = np.asarray([p for _, p, _ in LANDMARKS], np.int64)
    w = np.asarray([w for _, _, w in LANDMARKS], np.float64)
    return tv, pie, w


def _nonrigid_fit(x0, tris, surf, lm_v, lm_target, lm_w, lap):
    """Non-rigid ICP (see module doc) with the ICT settings. Returns the fitted vertices."""
    return _nr.nonrigid_fit(x0, tris, surf, lm_v, lm_target, lm_w, lap, _ICT_FIT)


def _extension(lap: sp.csr_matrix, covered: np.ndarray):
    unc = np.flatnonzero(~covered)
    if len(unc) == 0:
        return None
    cov = np.flatnonzero(covered)
    l_uu = lap[unc][:, unc] + sp.identity(len(unc)) * 1e-9
    return unc, lap[unc][:, cov].tocsr(), splu(l_uu.tocsc())


def _fade(x, edges, covered):
    n = len(x)
    if covered.all():
        return np.ones(n)
    ln = np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1)
    g = sp.coo_matrix((ln, (edges[:, 0], edges[:, 1])), shape=(n, n)).tocsr()
    dist = dijkstra(g, directed=False, indices=np.flatnonzero(covered), min_only=True)
    t = np.clip(1.0 - dist / FADE_RADIUS_MM, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)  # smoothstep: 1 at the covered set, 0 beyond the radius


def coverage_operators(vertices: np.ndarray, triangles: np.ndarray, covered: np.ndarray):
    """(fade, extension) for a coverage mask: ``fade`` = smoothstep of the edge-path distance
    to the covered set (1 there, 0 beyond ``FADE_RADIUS_MM``); ``extension`` = (uncovered
    indices, L_UC, factorised L_UU) of the harmonic extension (None when all are covered)."""
    covered = np.asarray(covered, bool)
    lap, edges, _ = _laplacian(len(vertices), np.asarray(triangles, np.int64))
    return _fade(np.asarray(vertices, np.float64), edges, covered), _extension(lap, covered)


def register_ict(template, data_dir: os.PathLike | str | None = None) -> IctTransfer:
    """Register ICT-FaceKit to the template and transfer its 100 identity modes."""
    neutral, deltas, ict_tris, lm_ict68 = load_ict(data_dir)
    x0 = np.asarray(template.vertices, np.float64)
    ttris = _orient_front(x0, np.asarray(template.triangles, np.int64))
    lm_v, lm_pie, lm_w = _template_landmarks(template)
    lm_ict = lm_ict68[lm_pie]

    # (a) similarity ICT cm -> template mm on the landmarks
    s, rot, tr = umeyama(neutral[lm_ict], x0[lm_v], lm_w)
    face = neutral[:ICT_FACE_VERTICES] * s @ rot.T + tr
    ict_tris = _orient_front(face, ict_tris)
    lm_target = face[lm_ict]
    rms_sim = float(np.sqrt(((x0[lm_v] - lm_target) ** 2).sum(1).mean()))

    # (b) non-rigid ICP
    surf = _Surface(face, ict_tris)
    lap, _, _ = _laplacian(len(x0), ttris)
    x = _nonrigid_fit(x0, ttris, surf, lm_v, lm_target, lm_w, lap)
    rms_fit = float(np.sqrt(((x[lm_v] - lm_target) ** 2).sum(1).mean()))

    # (c) correspondences of the fitted template
    tri, bary, _, dist, boundary = surf.query(x)
    vn = _vertex_normals(x, ttris)
    normal_ok = (vn * surf.normals[tri]).sum(1) > MIN_NORMAL_COS
    covered = (~boundary) & normal_ok & (dist < MAX_CORR_DIST_MM)
    corr_tri = np.where(covered, tri, -1)

    # (d) modes
    fade, ext = coverage_operators(x, ttris, covered)
    transfer = IctTransfer(
        scale=float(s), rotation=rot, translation=tr, landmark_template=lm_v,
        landmark_pie=lm_pie, landmark_ict=lm_ict, fitted_vertices=x, ict_triangles=ict_tris,
        corr_triangle=corr_tri, corr_bary=np.where(covered[:, None], bary, 0.0),
        corr_distance=dist, covered=covered, fade=fade, modes=None, stats={},
        _ext=ext)
    transfer.modes = transfer.transfer_delta(deltas[:, :ICT_FACE_VERTICES])

    # (e) statistics
    dcov = dist[covered]
    face_d = np.asarray(deltas[:, :ICT_FACE_VERTICES], np.float64)
    ict_rms = np.sqrt((face_d ** 2).sum(-1).mean(-1)) * s
    mode_rms = np.sqrt((transfer.modes ** 2).sum(-1).mean(-1))
    # ICT's own deltas sampled at the covered correspondences (no fade): same region
    tri_v = ict_tris[tri[covered]]
    at_corr = np.einsum("vj,kvjc->kvc", bary[covered], face_d[:, tri_v])
    corr_rms = np.sqrt((at_corr ** 2).sum(-1).mean(-1)) * s
    transfer.stats = {
        "n_landmarks": int(len(lm_v)),
        "similarity_scale": float(s),
        "landmark_rms_similarity_mm": rms_sim,
        "landmark_rms_nonrigid_mm": rms_fit,
        "landmark_max_nonrigid_mm": float(np.linalg.norm(x[lm_v] - lm_target, axis=1).max()),
        "surface_distance_covered_mm": {
            "mean": float(dcov.mean()), "median": float(np.median(dcov)),
            "p95": float(np.percentile(dcov, 95)), "max": float(dcov.max())},
        "surface_distance_all_mm": {
            "mean": float(dist.mean()), "median": float(np.median(dist)),
            "p95": float(np.percentile(dist, 95)), "max": float(dist.max())},
        "n_template_vertices": int(len(x0)),
        "n_uncovered": int((~covered).sum()),
        "n_uncovered_boundary": int(boundary.sum()),
        "n_uncovered_normal": int((~normal_ok).sum()),
        "n_uncovered_far": int((dist >= MAX_CORR_DIST_MM).sum()),
        "n_faded_to_zero": int((fade == 0).sum()),
        "fit_displacement_rms_mm": float(np.sqrt(((x - x0) ** 2).sum(1).mean())),
        "fit_flipped_triangles": int(((_tri_normals(x, ttris) * _tri_normals(x0, ttris)).sum(1)
                                      < 0).sum()),
        "mode_rms_mm_all": [float(v) for v in mode_rms],
        "ict_face_rms_x_scale_mm_all": [float(v) for v in ict_rms],
        "ict_corr_rms_x_scale_mm_all": [float(v) for v in corr_rms],
        "mode_rms_ratio_to_ict_face_median": float(np.median(mode_rms / ict_rms)),
        "mode_rms_ratio_to_ict_corr_median": float(np.median(mode_rms / corr_rms)),
    }
    return transfer


def save_registration_report(transfer: IctTransfer, path: os.PathLike | str) -> None:
    """Write the registration statistics (and the similarity) as JSON."""
    doc = dict(transfer.stats)
    doc["similarity"] = {"scale": transfer.scale,
                         "rotation": [[float(v) for v in r] for r in transfer.rotation],
                         "translation_mm": [float(v) for v in transfer.translation]}
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(doc, indent=1) + "\n")


# ---------------------------------------------------------------------------------------------
# figure (optional; needs matplotlib, imported lazily)


def _draw_mesh(ax, v, f, view, color=(0.8, 0.8, 0.8), alpha=1.0, edges=None):
    from matplotlib.collections import PolyCollection

    if view == "front":
        ij, depth, light = (0, 1), v[:, 2], np.array([0.3, 0.4, 1.0])
    else:  # seen from the subject's right (-X), the face looks to the left of the image
        ij, depth, light = (2, 1), -v[:, 0], np.array([-1.0, 0.4, 0.3])
        v = v.copy()
        v[:, 2] = -v[:, 2]
    light = light / np.linalg.norm(light)
    n = _tri_normals(v if view == "front" else v * [1, 1, -1], f)
    shade = np.clip(np.abs(n @ light), 0.0, 1.0) * 0.8 + 0.2
    order = np.argsort(depth[f].mean(1))
    polys = v[f[order]][:, :, list(ij)]
    fc = np.clip(np.asarray(color)[None, :] * shade[order, None], 0, 1)
    fc = np.concatenate([fc, np.full((len(fc), 1), alpha)], 1)
    ax.add_collection(PolyCollection(polys, facecolors=fc, edgecolors=edges or "none",
                                     linewidths=0.15))
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def render_registration_figure(transfer: IctTransfer, template, path: os.PathLike | str,
                               data_dir: os.PathLike | str | None = None) -> None:
    """Fitted template over the aligned ICT neutral (front, side) and template + 3*mode_0,
    + 3*mode_1 (front, side). Needs matplotlib."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    neutral, _, _, _ = load_ict(data_dir)
    face = transfer.ict_to_template(neutral[:ICT_FACE_VERTICES])
    x0 = np.asarray(template.vertices, np.float64)
    tf = _orient_front(x0, np.asarray(template.triangles, np.int64))
    fig, axes = plt.subplots(2, 4, figsize=(16, 10))
    for k, view in enumerate(("front", "side")):
        ax = axes[0, k]
        _draw_mesh(ax, face, transfer.ict_triangles, view, color=(0.95, 0.6, 0.5))
        _draw_mesh(ax, transfer.fitted_vertices, tf, view, color=(0.5, 0.7, 1.0), alpha=0.55,
                   edges=(0.1, 0.2, 0.5, 0.5))
        unc = ~transfer.covered
        pv = transfer.fitted_vertices[unc]
        ax.plot(pv[:, 0] if view == "front" else -pv[:, 2], pv[:, 1], "k.", ms=2)
        ax.set_title(f"fitted template (blue) over ICT neutral (red), {view}\n"
                     f"black: uncovered template vertices ({int(unc.sum())})", fontsize=9)
    ax = axes[0, 2]
    _draw_mesh(ax, x0, tf, "front", color=(0.8, 0.8, 0.8))
    ax.set_title("template (neutral)", fontsize=9)
    ax = axes[0, 3]
    ax.plot(transfer.stats.get("mode_rms_mm_all", []), ".-", label="transferred mode RMS")
    ax.plot(transfer.stats.get("ict_corr_rms_x_scale_mm_all", []), ".-",
            label="ICT delta RMS at corr. x scale")
    ax.set_yscale("log")
    ax.set_xlabel("mode")
    ax.set_ylabel("RMS (mm)")
    ax.legend(fontsize=8)
    ax.set_title("per-mode RMS", fontsize=9)
    vn0 = _vertex_normals(x0, tf)
    mid = np.flatnonzero(np.abs(x0[:, 0]) < 0.5)
    mid = mid[np.argsort(x0[mid, 1])]
    for k, m in enumerate((0, 1)):
        disp = 3.0 * transfer.modes[m]
        v = x0 + disp
        ax = axes[1, 2 * k]
        _draw_mesh(ax, v, tf, "front", color=(0.85, 0.85, 0.8))
        normal_disp = (disp * vn0).sum(1)
        lim = max(np.abs(normal_disp).max(), 1e-9)
        sc = ax.scatter(v[:, 0], v[:, 1], c=normal_disp, cmap="coolwarm", vmin=-lim, vmax=lim,
                        s=3)
        fig.colorbar(sc, ax=ax, fraction=0.04, label="outward displacement (mm)")
        ax.set_title(f"template + 3 * mode_{m} (front)", fontsize=9)
        ax = axes[1, 2 * k + 1]
        _draw_mesh(ax, v, tf, "side", color=(0.85, 0.85, 0.8))
        ax.plot(-x0[mid, 2], x0[mid, 1], "r-", lw=1.0, label="neutral midline")
        ax.plot(-v[mid, 2], v[mid, 1], "b-", lw=1.0, label="+3 mode midline")
        ax.legend(fontsize=7, loc="lower left")
        ax.set_title(f"template + 3 * mode_{m} (side)", fontsize=9)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
