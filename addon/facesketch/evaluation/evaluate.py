"""Reconstruction accuracy on the 30 held-out faces (paper section 8, Figs. 2 and 8), bpy-free.

Protocol (deterministic, ``SEED``): every held-out subject's 83 ground-truth landmarks (its
vertices at the template's landmark vertices) are projected by a perspective camera at a random
portrait distance D ~ U(450, 900) mm, centre C = (dx, dy, D) with dx, dy ~ U(-15, 15) mm, into a
1024 x 1024 image with principal point (512, 512) and focal length f = 0.7 * 1024 * D / 200 px
(a 200 mm face fills ~70% of the image). Gaussian pixel noise sigma in {0, 1, 2} px is added per
coordinate (the same unit noise pattern per subject, scaled by sigma). Each landmark file is
reconstructed twice: with the true camera in the file ("camera known") and without a camera
("camera unknown": the INTERFACE.md defaults, f = 2.75 x 1024 px, principal point = centre),
by every method with the subject's gender and ethnicity labels. The Fig. 2 comparison
reconstructs the camera-known files with ``projection='parallel'`` (MeshIK).

Error: the mean per-vertex Euclidean distance to the ground truth after a rigid alignment
(Kabsch, no scale) of the reconstruction onto the truth. Under perspective projection size and
distance are exactly ambiguous (scaling the face about the camera centre leaves every projection
unchanged), so this error contains the prior's size uncertainty; the error after a similarity
alignment (with scale) is reported beside it as a diagnostic, with the fitted size ratios.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from ..core import landmark_file as _lf
from ..core import options as _options
from ..core import reconstruct as _rc
from ..core import surfaces as _surfaces
from ..building import model_folder as _folder
from ..core.paths import REPO_DIR, project_data_dir
from ..building import wide_heldout as _wide

SEED = 20240806
IMAGE_SIDE = 1024
PRINCIPAL_POINT = (512.0, 512.0)
FACE_HEIGHT_MM = 200.0
FACE_FILL = 0.7
DISTANCE_MM = (450.0, 900.0)
OFFSET_MM = 15.0
NOISE_PX = (0.0, 1.0, 2.0)
QUICK_SUBJECTS = 5
QUICK_NOISE_PX = (1.0,)
METHODS = _rc.METHODS                       # meshik, rbf, linear, mean
PARALLEL = "meshik_parallel"
CAMERAS = ("camera_known", "camera_unknown")
REGIONS = ("eyes", "brows", "nose", "mouth", "outline")
#: The goals, at 1 px noise with the camera known.
GOAL_VS_RBF = 0.75
GOAL_VS_MEAN = 0.6
GOAL_MEAN_MM = 1.6
#: The held-out sets: the first (from the training generator) and the second (wider, issue 14).
HELDOUT_SETS = ("heldout", _wide.NAME)
#: Methods whose error is decomposed into size / depth / x,y / surface (and auto, registered).
DECOMPOSED = tuple(m for m in ("meshik", "rbf", "linear", "auto") if m in METHODS)
DECOMPOSITION_PARTS = ("size", "depth", "xy", "surface")
#: The goals on the second held-out set (issue 14), 1 px noise, camera known.
WIDE_GOAL_SIM_MM = 2.3
WIDE_GOAL_SIM_VS_RBF = 0.85
WIDE_GOAL_ORACLE_MM = 1.5
WIDE_GOAL_KNOWN_SIZE_MM = 2.5


def noise_key(sigma: float) -> str:
    return f"{sigma:g}px"


# ---------------------------------------------------------------- error measures
def aligned_errors(fs, recon: np.ndarray, truth: np.ndarray, with_scale: bool = False):
    """Per-vertex distances after aligning ``recon`` onto ``truth`` (rigid, or similarity with
    ``with_scale``), and the transform (its ``scale`` is truth size / recon size)."""
    recon = np.ascontiguousarray(recon, dtype=float)
    truth = np.ascontiguousarray(truth, dtype=float)
    t = fs.similarity_transform(recon, truth, bool(with_scale))
    d = np.linalg.norm(np.asarray(t.apply(recon)) - truth, axis=1)
    return d, t


def rms_size(verts: np.ndarray) -> float:
    """A face's size: the RMS distance of its vertices (#V by 3 mm) from their centroid (mm)."""
    v = np.asarray(verts, float)
    return float(np.sqrt(((v - v.mean(axis=0)) ** 2).sum(axis=1).mean()))


def decompose(rec, held: list[dict], truth: np.ndarray, est_landmarks: np.ndarray,
              err: dict, err_sim: dict, oracle: dict, rec_size: dict, true_size: np.ndarray) -> dict:
    """Where each method's rigid error comes from, as a chain of errors on the same subjects
    (means over subjects and vertices, mm):

    * E0 the rigid error of the full reconstruction; E1 the same after a similarity alignment;
    * E2 the similarity-aligned error of the surface from the estimated landmarks with their
      depth replaced by the truth's (the estimate similarity-aligned onto the true landmarks
      first, then z := true z): only the x, y landmark error is left;
    * E3 the rigid error of the surface from the true landmarks (the surface step alone).

    size = E0 - E1, depth = E1 - E2, xy = E2 - E3, surface = E3 (they sum to E0).
    ``est_landmarks``: #N by 83 by 3 (the estimates, method-independent); ``err``/``err_sim``/
    ``oracle``: per method #N by #V per-vertex errors; ``rec_size``: per method #N sizes
    (:func:`rms_size`) of the reconstructions, ``true_size`` #N of the truths."""
    fs, lmv = rec.fs, rec.landmark_vertices
    n = len(held)
    regions = [r.replace("_left", "").replace("_right", "") for r in _landmark_regions()]
    axis_sq = np.zeros((n, len(lmv), 3))
    xy_only = {m: np.zeros(n) for m in err}
    for i in range(n):
        gt = np.ascontiguousarray(truth[i][lmv])
        t = fs.similarity_transform(np.ascontiguousarray(est_landmarks[i]), gt, True)
        al = np.asarray(t.apply(np.ascontiguousarray(est_landmarks[i])))
        axis_sq[i] = (al - gt) ** 2
        fixed = al.copy()
        fixed[:, 2] = gt[:, 2]
        settings = _rc.Settings(gender=held[i]["gender"], ethnicity=held[i]["ethnicity"])
        for m in err:
            v, _ = rec.surface(np.ascontiguousarray(fixed), m, settings)
            xy_only[m][i] = aligned_errors(fs, v, truth[i], True)[0].mean()
    out = {"methods": {}, "note": decompose.__doc__.split("\n\n")[0].strip(),
           "landmark_rms_mm": {ax: float(np.sqrt(axis_sq[..., k].mean()))
                               for k, ax in enumerate("xyz")},
           "landmark_rms_z_per_region_mm": {
               r: float(np.sqrt(axis_sq[:, [j for j, q in enumerate(regions) if q == r], 2].mean()))
               for r in dict.fromkeys(regions)}}
    for m in err:
        e0, e1 = float(err[m].mean()), float(err_sim[m].mean())
        e2, e3 = float(xy_only[m].mean()), float(oracle[m].mean())
        ratio = rec_size[m] / true_size
        out["methods"][m] = {
            "rigid_mm": e0, "similarity_mm": e1, "xy_only_mm": e2, "true_landmarks_mm": e3,
            "size": e0 - e1, "depth": e1 - e2, "xy": e2 - e3, "surface": e3,
            "size_ratio": _stats(ratio),
            "corr_size_vs_true": (float(np.corrcoef(rec_size[m], true_size)[0, 1])
                                  if n > 2 and rec_size[m].std() > 0 else None)}
    return out


def vertex_regions(mean: np.ndarray, landmark_vertices, landmark_regions) -> np.ndarray:
    """The region (index into REGIONS) of each template vertex: that of its nearest landmark on
    the mean face; left and right are merged."""
    merged = [r.replace("_left", "").replace("_right", "") for r in landmark_regions]
    merged = ["eyes" if r == "eye" else "brows" if r == "brow" else r for r in merged]
    lm_region = np.array([REGIONS.index(r) for r in merged])
    lm = mean[list(landmark_vertices)]
    d2 = ((mean[:, None, :] - lm[None, :, :]) ** 2).sum(axis=2)
    return lm_region[np.argmin(d2, axis=1)]


def _landmark_regions() -> list[str]:
    doc = json.loads((project_data_dir() / "landmarks83.json").read_text())
    return [l["region"] for l in doc["landmarks"]]


# ---------------------------------------------------------------- protocol
def draw_protocol(n_subjects: int, seed: int = SEED) -> list[dict]:
    """Camera and unit noise per subject, drawn in a fixed order, so a subset (``--subjects``,
    ``--quick``) sees exactly the draws of the full run."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_subjects):
        d = float(rng.uniform(*DISTANCE_MM))
        dx, dy = (float(v) for v in rng.uniform(-OFFSET_MM, OFFSET_MM, 2))
        unit = rng.standard_normal((_lf.NUM_LANDMARKS, 2))
        out.append({"distance_mm": d, "centre_mm": [dx, dy, d],
                    "focal_length_px": FACE_FILL * IMAGE_SIDE * d / FACE_HEIGHT_MM,
                    "unit_noise": unit})
    return out


def landmark_doc(points_px: np.ndarray, camera: dict | None) -> dict:
    doc = {"format": _lf.FORMAT, "version": _lf.VERSION,
           "image": {"width": IMAGE_SIDE, "height": IMAGE_SIDE},
           "points": [[float(x), float(y)] for x, y in points_px]}
    if camera is not None:
        doc["camera"] = camera
    return doc


def _stats(values) -> dict:
    a = np.asarray(values, float)
    return {"mean": float(a.mean()), "std": float(a.std(ddof=1)) if len(a) > 1 else 0.0}


def _summary(per_vertex: np.ndarray, per_vertex_sim: np.ndarray, scales, regions: np.ndarray,
             extra: dict) -> dict:
    """per_vertex: subjects x vertices rigid errors; per_vertex_sim: the same after similarity."""
    subj = per_vertex.mean(axis=1)
    subj_sim = per_vertex_sim.mean(axis=1)
    s = _stats(subj)
    out = {
        "mean_mm": s["mean"], "std_mm": s["std"],
        "median_mm": float(np.median(per_vertex)),
        "median_subject_mm": float(np.median(subj)),
        "per_subject_mm": [round(float(v), 4) for v in subj],
        "per_region_mm": {r: float(per_vertex[:, regions == k].mean()) for k, r in enumerate(REGIONS)},
        "similarity_aligned": {
            "mean_mm": float(subj_sim.mean()),
            "std_mm": _stats(subj_sim)["std"],
            "median_mm": float(np.median(per_vertex_sim)),
            "per_region_mm": {r: float(per_vertex_sim[:, regions == k].mean())
                              for k, r in enumerate(REGIONS)},
            # recon size / true size = 1 / (similarity scale of recon onto truth)
            "size_ratio": _stats(1.0 / np.asarray(scales)),
        },
    }
    out.update(extra)
    return out


# ---------------------------------------------------------------- the run
def heldout_set(rec, name: str = "heldout", data=None, progress=None) -> tuple[list[dict], np.ndarray]:
    """The held-out subjects (labels) and their true vertices (#N by #V by 3 mm) of set ``name``:
    ``heldout`` (the first set, from the training generator) or ``wide`` (the second,
    :mod:`..building.wide_heldout`; made from the open data ``data`` and cached when the model
    directory does not hold it yet)."""
    if name == "heldout":
        folder = _folder.of(rec.model_dir)
        truth_all = np.load(folder.vertices_file("heldout"))
        held = folder.subjects("heldout")
    elif name == _wide.NAME:
        ws = _wide.ensure(rec.model_dir, data, progress=progress)
        held, truth_all = ws.subjects, ws.vertices
    else:
        raise ValueError(f"unknown held-out set {name!r} (expected {' or '.join(HELDOUT_SETS)})")
    if len(held) != len(truth_all):
        raise ValueError(f"{dset}: {len(held)} held-out subjects but {len(truth_all)} vertex sets")
    if truth_all.shape[1:] != rec.mean.shape:
        raise ValueError(f"{dset}: held-out set {name!r} has {truth_all.shape[1]} vertices, the "
                         f"model {rec.mean.shape[0]} (rebuild the model)")
    return held, truth_all


def run(model=None, n_subjects: int | None = None, quick: bool = False, progress=print,
        heldout: str = "heldout", data=None, rec=None) -> dict:
    """Run the protocol on held-out set ``heldout`` (:func:`heldout_set`); returns the results
    document and the arrays the figures need. ``rec``: a loaded Reconstructor to reuse."""
    t_start = time.perf_counter()
    rec = rec if rec is not None else _rc.Reconstructor(model)
    fs = rec.fs
    held, truth_all = heldout_set(rec, heldout, data, progress)
    total = len(held)
    if n_subjects is None:
        n = QUICK_SUBJECTS if quick else total
    else:
        n = int(n_subjects)
    if not 1 <= n <= total:
        raise ValueError(f"--subjects must be 1..{total}, got {n}")
    noises = QUICK_NOISE_PX if quick else NOISE_PX
    protocol = draw_protocol(total)[:n]
    regions = vertex_regions(rec.mean, rec.landmark_vertices, _landmark_regions())
    lmv = rec.landmark_vertices
    nv = rec.mean.shape[0]

    variants = [(m, c) for m in METHODS for c in CAMERAS] + [(PARALLEL, "camera_known")]
    err = {(m, sg, c): np.zeros((n, nv)) for m, c in variants for sg in noises}
    err_sim = {k: np.zeros((n, nv)) for k in err}
    scale = {k: np.zeros(n) for k in err}
    lm_err = {k: np.zeros(n) for k in err}
    lm_conv = {k: np.zeros(n, bool) for k in err}
    dist_ratio = {k: np.full(n, np.nan) for k in err}
    keep = {}           # reconstructions for the Fig. 2 figure (1 px, camera known)
    est_lm = {(sg, c): np.zeros((n, len(lmv), 3)) for sg in noises for c in CAMERAS}
    lf_known = {}       # the camera-known landmark files, for the known-size runs
    rec_size = {k: np.zeros(n) for k in err}
    subjects_out = []
    # The pixel noise actually added to the landmark files, per noise level (RMS per
    # coordinate): the protocol's check that the files are the noisy ones.
    noise_sq = {sg: [0.0, 0] for sg in noises}
    t_rec = 0.0
    n_rec = 0
    for i in range(n):
        s, p = held[i], protocol[i]
        truth = truth_all[i]
        gt_lm = np.ascontiguousarray(truth[lmv])
        cam = fs.Camera(fs.Projection.PERSPECTIVE, p["focal_length_px"], PRINCIPAL_POINT,
                        IMAGE_SIDE, IMAGE_SIDE)
        uv = np.asarray(fs.LandmarkEstimator.project(gt_lm, cam, np.array(p["centre_mm"]), 0.0))
        inside = bool(((uv >= 0) & (uv <= IMAGE_SIDE)).all())
        subjects_out.append({
            "index": i, "subject_id": s["subject_id"], "gender": s["gender"],
            "ethnicity": s["ethnicity"], "camera_distance_mm": round(p["distance_mm"], 3),
            "camera_centre_mm": [round(v, 3) for v in p["centre_mm"]],
            "focal_length_px": round(p["focal_length_px"], 3),
            "landmarks_bbox_px": [round(float(v), 1) for v in (*uv.min(0), *uv.max(0))],
            "landmarks_inside_image": inside})
        for sg in noises:
            pts = uv + sg * p["unit_noise"]
            noise_sq[sg][0] += float(((pts - uv) ** 2).sum())
            noise_sq[sg][1] += pts.size
            for c in CAMERAS:
                camera = ({"model": "perspective", "focal_length_px": p["focal_length_px"],
                           "principal_point": list(PRINCIPAL_POINT)} if c == "camera_known" else None)
                lf = _lf.parse(landmark_doc(pts, camera), f"{s['subject_id']} {noise_key(sg)} {c}")
                if c == "camera_known":
                    lf_known[(sg, i)] = lf
                jobs = [(m, None) for m in METHODS]
                if c == "camera_known":
                    jobs.append((PARALLEL, "parallel"))
                for m, proj in jobs:
                    settings = _rc.Settings(gender=s["gender"], ethnicity=s["ethnicity"],
                                            method="meshik" if m == PARALLEL else m,
                                            projection=proj)
                    t0 = time.perf_counter()
                    r = rec.reconstruct(lf, settings)
                    t_rec += time.perf_counter() - t0
                    n_rec += 1
                    k = (m, sg, c)
                    d, _ = aligned_errors(fs, r.vertices, truth, False)
                    ds, ts = aligned_errors(fs, r.vertices, truth, True)
                    dl, _ = aligned_errors(fs, r.landmarks3d, gt_lm, False)
                    err[k][i], err_sim[k][i], scale[k][i] = d, ds, ts.scale
                    lm_err[k][i] = dl.mean()
                    lm_conv[k][i] = bool(r.report["landmarks3d"]["converged"])
                    rec_size[k][i] = rms_size(r.vertices)
                    if m == "meshik":
                        est_lm[(sg, c)][i] = r.landmarks3d
                    if proj is None:
                        dist_ratio[k][i] = r.report["landmarks3d"]["camera_centre_mm"][2] / p["distance_mm"]
                    if sg == 1.0 and c == "camera_known" and m in ("meshik", PARALLEL):
                        keep[(m, i)] = r.vertices
    # Section 6 alone: the surface methods given the true 3D landmarks.
    oracle = {m: np.zeros((n, nv)) for m in METHODS}
    for i in range(n):
        s = held[i]
        settings = _rc.Settings(gender=s["gender"], ethnicity=s["ethnicity"], method="meshik")
        for m in METHODS:
            v, _ = rec.surface(np.ascontiguousarray(truth_all[i][lmv]), m, settings)
            oracle[m][i], _ = aligned_errors(fs, v, truth_all[i], False)

    true_size = np.array([rms_size(v) for v in truth_all[:n]])
    dsg = 1.0 if 1.0 in noises else noises[0]
    decomposition = decompose(rec, held[:n], truth_all[:n], est_lm[(dsg, "camera_known")],
                              {m: err[(m, dsg, "camera_known")] for m in DECOMPOSED},
                              {m: err_sim[(m, dsg, "camera_known")] for m in DECOMPOSED},
                              {m: oracle[m] for m in DECOMPOSED},
                              {m: rec_size[(m, dsg, "camera_known")] for m in DECOMPOSED},
                              true_size)
    decomposition["noise_px"] = dsg
    known = known_size_errors(rec, held[:n], truth_all[:n], [lf_known[(dsg, i)] for i in range(n)])
    known["noise_px"] = dsg

    results: dict = {}
    for (m, sg, c), e in err.items():
        k = (m, sg, c)
        extra = {"landmarks3d_error_mm": _stats(lm_err[k]),
                 "landmarks3d_converged": int(lm_conv[k].sum())}
        if not np.isnan(dist_ratio[k]).all():
            dr = dist_ratio[k]
            sr = 1.0 / scale[k]
            extra["estimated_distance_ratio"] = _stats(dr)
            extra["corr_distance_ratio_vs_size_ratio"] = (
                float(np.corrcoef(dr, sr)[0, 1]) if n > 2 and dr.std() > 0 and sr.std() > 0 else None)
        results.setdefault(m, {}).setdefault(noise_key(sg), {})[c] = _summary(
            e, err_sim[k], scale[k], regions, extra)

    goals = goal_lines(results) if 1.0 in noises else []
    oracle_doc = {
        "note": "surface methods given the TRUE 3D landmarks (section 6 alone, no estimation)",
        **{m: {"mean_mm": float(o.mean()), "std_mm": _stats(o.mean(axis=1))["std"]}
           for m, o in oracle.items()}}
    if heldout == _wide.NAME and 1.0 in noises:
        goals = wide_goal_lines(results, oracle_doc, known)
    elapsed = time.perf_counter() - t_start
    doc = {
        "format": "facesketch.evaluation", "version": 1,
        "model_file": str(rec.model_file),
        "heldout_set": heldout,
        "protocol": {
            "seed": SEED, "subjects": n, "quick": bool(quick), "image_px": [IMAGE_SIDE, IMAGE_SIDE],
            "principal_point_px": list(PRINCIPAL_POINT),
            "camera_distance_mm": list(DISTANCE_MM), "camera_offset_mm": OFFSET_MM,
            "focal_length": f"{FACE_FILL} * {IMAGE_SIDE} * D / {FACE_HEIGHT_MM:g} px",
            "noise_px": list(noises),
            "measured_noise_rms_px": {noise_key(sg): round(math.sqrt(v[0] / max(v[1], 1)), 4)
                                      for sg, v in noise_sq.items()},
            "camera_known": "perspective camera with the true focal length and principal point in the file",
            "camera_unknown": f"no camera in the file: perspective, f = {_lf.DEFAULT_FOCAL_FACTOR:g} x "
                              f"{IMAGE_SIDE} px, principal point = image centre",
            "parallel": "camera-known files reconstructed with projection='parallel' (meshik)",
            "methods": list(METHODS) + [PARALLEL],
            "labels": "gender and ethnicity from dataset/subjects.json (wide set: "
                      "dataset/heldout_wide.json; the largest ethnicity weight)",
            "error": "mean per-vertex Euclidean distance after rigid alignment (Kabsch, no scale) "
                     "of the reconstruction onto the ground truth; std over subjects (ddof=1)",
            "median": "median_mm: of all per-vertex errors pooled over subjects; "
                      "median_subject_mm: of the per-subject means",
            "regions": "each vertex takes the region of its nearest landmark on the mean face "
                       "(left/right merged)",
            "similarity_aligned": "diagnostic: the same after a similarity alignment (with scale); "
                                  "size and camera distance are exactly ambiguous under perspective, "
                                  "so the rigid error includes the prior's size uncertainty. "
                                  "size_ratio = reconstruction size / true size",
            "estimated_distance_ratio": "estimated camera distance / true distance (perspective)",
        },
        "region_vertices": {r: int((regions == k).sum()) for k, r in enumerate(REGIONS)},
        "subjects": subjects_out,
        "results": results,
        "oracle_landmarks": oracle_doc,
        "decomposition": decomposition,
        "known_size": known,
        "goals": goals,
        "timings_s": {"total": round(elapsed, 3), "reconstructions": n_rec,
                      "reconstruct_total": round(t_rec, 3),
                      "per_reconstruction_ms": round(1000 * t_rec / max(n_rec, 1), 3),
                      "model_load": round(rec.load_ms / 1000.0, 3)},
    }
    arrays = {"rec": rec, "truth": truth_all[:n], "err": err, "err_sim": err_sim, "keep": keep, "regions": regions,
              "protocol": protocol, "true_size": true_size,
              "rec_size": rec_size.get(("meshik", dsg, "camera_known"))}
    return doc, arrays


def goal_lines(results: dict) -> list[dict]:
    g = lambda m: results[m]["1px"]["camera_known"]["mean_mm"]  # noqa: E731
    mesh, rbf, mean = g("meshik"), g("rbf"), g("mean")
    rows = [("meshik / rbf", mesh / rbf, GOAL_VS_RBF, "ratio"),
            ("meshik / mean", mesh / mean, GOAL_VS_MEAN, "ratio"),
            ("meshik mean error", mesh, GOAL_MEAN_MM, "mm")]
    out = []
    for name, value, goal, unit in rows:
        ok = value < goal if unit == "mm" else value <= goal
        out.append({"name": name, "value": round(value, 4), "goal": goal, "unit": unit,
                    "pass": bool(ok),
                    "line": f"{'PASS' if ok else 'MISS'}  {name} at 1 px, camera known: "
                            f"{value:.3f}{' mm' if unit == 'mm' else ''} "
                            f"(goal {'<' if unit == 'mm' else '≤'} {goal:g}{' mm' if unit == 'mm' else ''})"})
    return out


def known_size_errors(rec, held: list[dict], truth: np.ndarray, files: list) -> dict:
    """Errors when the user gives the face's size (:mod:`..core.known_size`): per measurement
    (the subject's true interpupillary distance, or true face width) and method, the rigid and
    similarity-aligned mean per-vertex error (mm) of the camera-known reconstructions."""
    from ..core import known_size as _ks

    names = list(rec.model.landmark_names)
    lmv = rec.landmark_vertices
    out: dict = {"note": "the true measurement of each subject given (--ipd-mm / --face-width-mm)"}
    for measure in ("ipd", "face_width"):
        rows = {m: ([], []) for m in DECOMPOSED}
        for i, s in enumerate(held):
            gt = truth[i][lmv]
            value = _ks.ipd(gt, names) if measure == "ipd" else _ks.face_width(gt, names)
            for m in DECOMPOSED:
                settings = _rc.Settings(gender=s["gender"], ethnicity=s["ethnicity"], method=m,
                                        **{f"{measure}_mm": round(value, 3)})
                r = rec.reconstruct(files[i], settings)
                rows[m][0].append(aligned_errors(rec.fs, r.vertices, truth[i], False)[0].mean())
                rows[m][1].append(aligned_errors(rec.fs, r.vertices, truth[i], True)[0].mean())
        out[measure] = {m: {"mean_mm": float(np.mean(a)), "std_mm": _stats(a)["std"],
                            "similarity_mm": float(np.mean(b))} for m, (a, b) in rows.items()}
    return out


def known_size_table(docs: list[dict]) -> str:
    """Markdown: rigid error without / with a known size, per held-out set and method."""
    lines = ["| held-out set | method | size from the prior | known IPD | known face width |",
             "|---|---|---|---|---|"]
    for d in docs:
        k = d["known_size"]
        for m in DECOMPOSED:
            base = d["decomposition"]["methods"][m]["rigid_mm"]
            lines.append(f"| {d['heldout_set']} | {m} | {base:.2f} | {k['ipd'][m]['mean_mm']:.2f} ± "
                         f"{k['ipd'][m]['std_mm']:.2f} | {k['face_width'][m]['mean_mm']:.2f} ± "
                         f"{k['face_width'][m]['std_mm']:.2f} |")
    return "\n".join(lines) + "\n"


def wide_goal_lines(results: dict, oracle: dict, known: dict | None = None) -> list[dict]:
    """Issue 14's goals on the second held-out set (1 px noise, camera known)."""
    best = min((m for m in METHODS if m != "mean"),
               key=lambda m: results[m]["1px"]["camera_known"]["similarity_aligned"]["mean_mm"])
    sim = lambda m: results[m]["1px"]["camera_known"]["similarity_aligned"]["mean_mm"]  # noqa: E731
    main = "auto" if "auto" in results else "meshik"
    rows = [(f"{main} similarity-aligned", sim(main), WIDE_GOAL_SIM_MM, "mm"),
            (f"{main} / rbf similarity-aligned", sim(main) / sim("rbf"), WIDE_GOAL_SIM_VS_RBF, "ratio"),
            (f"{main} given the true 3D landmarks", oracle[main]["mean_mm"], WIDE_GOAL_ORACLE_MM, "mm")]
    if known is not None and main in known["ipd"]:
        rows.append((f"{main} rigid with the known IPD", known["ipd"][main]["mean_mm"],
                     WIDE_GOAL_KNOWN_SIZE_MM, "mm"))
    out = []
    for name, value, goal, unit in rows:
        ok = value <= goal
        mm = " mm" if unit == "mm" else ""
        out.append({"name": name, "value": round(value, 4), "goal": goal, "unit": unit,
                    "pass": bool(ok),
                    "line": f"{'PASS' if ok else 'MISS'}  {name} at 1 px, camera known (wide set): "
                            f"{value:.3f}{mm} (goal ≤ {goal:g}{mm}; best similarity-aligned: {best})"})
    return out


# ---------------------------------------------------------------- tables
def _cell(r: dict | None, key="mean_mm", std="std_mm") -> str:
    return "—" if r is None else f"{r[key]:.2f} ± {r[std]:.2f}"


def markdown_table(doc: dict, similarity: bool = False) -> str:
    res = doc["results"]
    noises = [noise_key(s) for s in doc["protocol"]["noise_px"]]
    head = ["method"] + [f"{nk} {'known' if c == 'camera_known' else 'unknown'}"
                         for nk in noises for c in CAMERAS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m in list(METHODS) + [PARALLEL]:
        cells = []
        for nk in noises:
            for c in CAMERAS:
                r = res.get(m, {}).get(nk, {}).get(c)
                if r is not None and similarity:
                    r = r["similarity_aligned"]
                cells.append(_cell(r))
        name = "meshik (parallel)" if m == PARALLEL else m
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


SET_TITLES = {"heldout": "first held-out set (training generator)",
              _wide.NAME: "second held-out set (wide generator)"}


def decomposition_table(docs: list[dict]) -> str:
    """Markdown: per held-out set and method, the chain of :func:`decompose` (mm)."""
    lines = ["| held-out set | method | rigid | similarity | size | depth | x, y | surface "
             "(true landmarks) | size ratio | corr(size, true size) | landmark RMS x / y / z |",
             "|" + "---|" * 11]
    for d in docs:
        dec = d["decomposition"]
        lr = dec["landmark_rms_mm"]
        for m, r in dec["methods"].items():
            corr = "—" if r["corr_size_vs_true"] is None else f"{r['corr_size_vs_true']:.2f}"
            lines.append(
                f"| {d['heldout_set']} | {m} | {r['rigid_mm']:.2f} | {r['similarity_mm']:.2f} | "
                f"{r['size']:.2f} | {r['depth']:.2f} | {r['xy']:.2f} | {r['surface']:.2f} | "
                f"{r['size_ratio']['mean']:.3f} ± {r['size_ratio']['std']:.3f} | {corr} | "
                f"{lr['x']:.2f} / {lr['y']:.2f} / {lr['z']:.2f} |")
    return "\n".join(lines) + "\n"


def table_markdown_file(doc: dict) -> str:
    p = doc["protocol"]
    out = [f"# FaceSketch reconstruction error on {p['subjects']} held-out faces", "",
           "Mean ± std over subjects of the mean per-vertex error (mm) after **rigid** alignment "
           "(no scale). Columns: pixel noise σ × whether the true camera is in the landmark file.",
           "", markdown_table(doc),
           "meshik (parallel): the camera-known files reconstructed with `projection='parallel'` "
           "(Fig. 2); the override ignores the file's camera, so there is no separate "
           "camera-unknown column.", "",
           "## Diagnostic: after similarity alignment (with scale)", "",
           "Under perspective projection size and distance are exactly ambiguous (scaling the face "
           "about the camera centre leaves every projection unchanged). The rigid error above "
           "therefore contains the prior's size uncertainty; this table removes it.", "",
           markdown_table(doc, similarity=True)]
    if doc["goals"]:
        out += ["## Goals (1 px noise, camera known)", ""]
        out += [f"- {g['line']}" for g in doc["goals"]]
        out.append("")
    wide = doc.get("wide")
    if wide:
        ws = wide["protocol"]["subjects"]
        out += [f"## The second held-out set ({ws} faces, wide generator)", "",
                "Generator: " + ", ".join(f"{k} {v}" for k, v in wide["generator"].items()), "",
                "Rigid alignment:", "", markdown_table(wide),
                "After similarity alignment:", "", markdown_table(wide, similarity=True),
                "Given the true 3D landmarks: " + ", ".join(
                    f"{m} {wide['oracle_landmarks'][m]['mean_mm']:.2f}" for m in METHODS) + " mm", ""]
        if wide["goals"]:
            out += [f"- {g['line']}" for g in wide["goals"]] + [""]
    out += [f"## Where the error comes from ({doc['decomposition']['noise_px']:g} px, camera known)", "",
            "rigid = size + depth + x, y + surface: size = rigid − similarity-aligned error; depth = "
            "similarity-aligned − the error with the estimated landmarks' depth replaced by the "
            "truth's; x, y = that − the error given the true landmarks (surface).", "",
            decomposition_table([doc] + ([wide] if wide else [])),
            "## With a known size (1 px, camera known; rigid alignment, mm)", "",
            known_size_table([doc] + ([wide] if wide else []))]
    out += [f"Run time {doc['timings_s'].get('total_with_figures', doc['timings_s']['total']):.1f} s "
            f"({doc['timings_s']['reconstructions']} reconstructions).", ""]
    return "\n".join(out)


# ---------------------------------------------------------------- figures
def _view(verts: np.ndarray, view: str):
    """Screen x, y and depth (larger = nearer the viewer) for a front view (from +Z) or a side
    view (from -X, the face looking right)."""
    if view == "front":
        return verts[:, 0], verts[:, 1], verts[:, 2], np.array([0.0, 0.0, 1.0])
    return verts[:, 2], verts[:, 1], -verts[:, 0], np.array([-1.0, 0.0, 0.0])


def draw_mesh(ax, verts, tris, view="front", face_values=None, cmap=None, norm=None,
              base=(0.82, 0.80, 0.78)):
    """Painter's-algorithm render into ``ax``: Lambert-shaded, or coloured by ``face_values``."""
    from matplotlib.collections import PolyCollection

    sx, sy, depth, eye = _view(verts, view)
    tri = np.asarray(tris)
    n = np.cross(verts[tri[:, 1]] - verts[tri[:, 0]], verts[tri[:, 2]] - verts[tri[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    # light from the viewer's upper left, plus a weak fill
    if view == "front":
        light = np.array([-0.35, 0.45, 1.0])
    else:
        light = np.array([-1.0, 0.45, 0.35])
    light /= np.linalg.norm(light)
    lam = np.clip(n @ light, 0.0, 1.0)
    facing = n @ eye
    shade = 0.18 + 0.82 * lam
    shade = np.where(facing < 0, 0.18 + 0.25 * np.abs(n @ light), shade)  # inside of the mask
    if face_values is None:
        colors = np.clip(np.outer(shade, base), 0, 1)
        colors = np.column_stack([colors, np.ones(len(colors))])
    else:
        colors = cmap(norm(face_values))
    order = np.argsort(depth[tri].mean(axis=1))
    polys = np.stack([sx[tri], sy[tri]], axis=2)[order]
    pc = PolyCollection(polys, facecolors=colors[order], edgecolors=colors[order],
                        linewidths=0.3, antialiaseds=False)
    ax.add_collection(pc)
    ax.set_xlim(sx.min() - 5, sx.max() + 5)
    ax.set_ylim(sy.min() - 5, sy.max() + 5)
    ax.set_aspect("equal")
    ax.axis("off")


def _save_figure(fig, path: Path, dpi: int, title: str | None = None, title_size: int = 10,
                 tight: bool = False) -> Path:
    """Finish a figure: its title (``title``, at ``title_size`` pt), ``tight_layout`` when
    ``tight``, then saved as PNG at ``dpi`` and closed. Returns ``path``."""
    import matplotlib.pyplot as plt

    if title is not None:
        fig.suptitle(title, fontsize=title_size)
    if tight:
        fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def write_figures(doc: dict, arrays: dict, out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import colors as mcolors

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rec, err, truth = arrays["rec"], arrays["err"], arrays["truth"]
    tris, mean = rec.triangles, rec.mean
    res = doc["results"]
    n = doc["protocol"]["subjects"]
    written = []

    # --- Fig. 8A: per-vertex error heat map, meshik vs rbf (rigid, and with scale)
    err_sim = arrays["err_sim"]
    pv = {(m, a): (err if a == "rigid" else err_sim)[(m, 1.0, "camera_known")].mean(axis=0)
          for a in ("rigid", "similarity") for m in ("meshik", "rbf")}
    vmax = float(np.ceil(np.percentile(np.concatenate(list(pv.values())), 99) * 2) / 2)
    norm = mcolors.Normalize(0.0, vmax)
    cmap = plt.get_cmap("inferno")
    fig, axes = plt.subplots(2, 2, figsize=(7.0, 8.4))
    for row, a in enumerate(("rigid", "similarity")):
        for col, m in enumerate(("meshik", "rbf")):
            ax = axes[row, col]
            fv = pv[(m, a)][tris].mean(axis=1)
            draw_mesh(ax, mean, tris, "front", face_values=fv, cmap=cmap, norm=norm)
            r = res[m]["1px"]["camera_known"]
            if a == "similarity":
                r = r["similarity_aligned"]
            ax.set_title(f"{m}, {'rigid (no scale)' if a == 'rigid' else 'with scale (diagnostic)'}\n"
                         f"mean {r['mean_mm']:.2f} mm, median {r['median_mm']:.2f} mm", fontsize=9)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.subplots_adjust(left=0.01, right=0.84, top=0.9, bottom=0.02, wspace=0.02, hspace=0.12)
    cax = fig.add_axes([0.865, 0.15, 0.03, 0.6])
    cb = fig.colorbar(sm, cax=cax, extend="max")
    cb.set_label("per-vertex error (mm), mean over subjects")
    written.append(_save_figure(
        fig, out_dir / "eval_heatmap.png", 90,
        f"Per-vertex error on the mean face\n({n} held-out faces, 1 px noise, camera known)"))

    # --- Fig. 8B: bar chart per method and noise
    noises = [noise_key(s) for s in doc["protocol"]["noise_px"]]
    rows = list(METHODS) + [PARALLEL]
    labels = {PARALLEL: "meshik (parallel)"}
    # the methods' colours come from the registry (options.METHOD; any method has one)
    palette = {m: _options.METHOD.color(m, j) for j, m in enumerate(rows)} | {PARALLEL: "#9ecae1"}
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    width = 0.8 / len(rows)
    for ax, c in zip(axes, CAMERAS):
        for j, m in enumerate(rows):
            xs, ys, es = [], [], []
            for q, nk in enumerate(noises):
                r = res.get(m, {}).get(nk, {}).get(c)
                if r is None:
                    continue
                xs.append(q + (j - (len(rows) - 1) / 2) * width)
                ys.append(r["mean_mm"])
                es.append(r["std_mm"])
            if xs:
                ax.bar(xs, ys, width * 0.95, yerr=es, capsize=2, color=palette[m],
                       label=labels.get(m, m), error_kw={"elinewidth": 0.8})
                sim = [res[m][nk][c]["similarity_aligned"]["mean_mm"] for nk in noises
                       if c in res.get(m, {}).get(nk, {})]
                ax.plot(xs, sim, "D", ms=3.5, color="k", zorder=5,
                        label="after similarity alignment" if j == 0 else None)
        ax.axhline(GOAL_MEAN_MM, color="k", ls="--", lw=0.8)
        ax.text(-0.45, GOAL_MEAN_MM, "paper: 1.6 mm", va="bottom", ha="left", fontsize=7)
        ax.set_ylim(0, 9.5)
        ax.set_xticks(range(len(noises)))
        ax.set_xticklabels([f"σ = {nk}" for nk in noises])
        ax.set_title("camera in the file" if c == "camera_known" else
                     "no camera in the file (default f, centre)", fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("mean per-vertex error (mm), ± std over subjects")
    axes[0].legend(fontsize=7, loc="upper center", ncol=3, frameon=False)
    written.append(_save_figure(
        fig, out_dir / "eval_methods.png", 100,
        f"Reconstruction error by method and pixel noise ({n} held-out faces, rigid alignment)",
        tight=True))

    # --- Fig. 2: ground truth vs parallel vs perspective
    subj = doc["subjects"]
    dist = np.array([s["camera_distance_mm"] for s in subj])
    picks = [int(np.argmin(dist)), int(np.argmax(dist))] if n > 1 else [0]
    midline = np.where(np.abs(mean[:, 0]) < 0.5)[0]
    midline = midline[np.argsort(mean[midline, 1])]
    fig, axes = plt.subplots(2 * len(picks), 3, figsize=(7.8, 5.0 * len(picks)))
    axes = np.atleast_2d(axes)
    for row, i in enumerate(picks):
        gt = truth[i]
        meshes = [("ground truth", gt, None)]
        for m, name in ((PARALLEL, "parallel"), ("meshik", "perspective")):
            v = arrays["keep"][(m, i)]
            d, t = aligned_errors(rec.fs, v, gt, False)
            ds, ts = aligned_errors(rec.fs, v, gt, True)
            meshes.append((name, np.asarray(t.apply(v)),
                           f"{d.mean():.2f} mm\n(with scale {ds.mean():.2f} mm, size ×{1 / ts.scale:.3f})"))
        for col, (name, v, e) in enumerate(meshes):
            for k, view in enumerate(("front", "side")):
                ax = axes[2 * row + k, col]
                draw_mesh(ax, v, tris, view)
                if view == "side":
                    ax.plot(gt[midline, 2], gt[midline, 1], color="#d62728", lw=0.7,
                            label="true profile")
                    if col == 0 and row == 0:
                        ax.legend(fontsize=7, loc="upper left", frameon=False)
                if view == "front":
                    title = name if e is None else f"{name}: {e}"
                    if col == 0:
                        title = (f"{subj[i]['subject_id']} {subj[i]['gender']} {subj[i]['ethnicity']}"
                                 f"\nD = {dist[i]:.0f} mm, {title}")
                    ax.set_title(title, fontsize=8.5)
    fig.suptitle("Fig. 2: MeshIK from the same landmarks (1 px noise, camera known), parallel vs "
                 "perspective projection;\nerrors after rigid alignment, red: true midline profile",
                 fontsize=9)
    fig.subplots_adjust(left=0.0, right=1.0, top=0.9, bottom=0.0, wspace=0.0, hspace=0.18)
    written.append(_save_figure(fig, out_dir / "eval_projection.png", 95))
    return written


def write_decomposition_figure(runs: list[tuple[dict, dict]], out_dir: Path) -> Path:
    """``docs/eval_decomposition.png``: per held-out set and method the rigid error split into
    size / depth / x, y / surface (stacked bars), the reconstructed vs true face size (meshik),
    and the landmark error per axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    colors = {"surface": "#4c72b0", "xy": "#55a868", "depth": "#c44e52", "size": "#dd8452"}
    labels = {"surface": "surface (given true landmarks)", "xy": "landmark x, y", "depth":
              "landmark depth (z)", "size": "size"}
    fig, axes = plt.subplots(1, 3, figsize=(13.5, 4.6), gridspec_kw={"width_ratios": [2.2, 1.2, 1]})
    ax = axes[0]
    ticks, names = [], []
    y = 0.0
    for d, a in runs:
        auto_target = _surfaces.auto_method(a["rec"])
        for m, r in d["decomposition"]["methods"].items():
            if m == "auto":
                continue  # the same bars as auto_method's, labelled below
            left = 0.0
            for part in ("surface", "xy", "depth", "size"):
                w = max(r[part], 0.0)
                ax.barh(y, w, left=left, color=colors[part],
                        label=labels[part] if y == 0 else None, height=0.75)
                if w > 0.25:
                    ax.text(left + w / 2, y, f"{r[part]:.2f}", ha="center", va="center", fontsize=7,
                            color="white")
                left += w
            ax.text(left + 0.05, y, f"{r['rigid_mm']:.2f} mm", va="center", fontsize=7.5)
            ticks.append(y)
            auto = " (auto)" if m == auto_target and "auto" in d["decomposition"]["methods"] else ""
            names.append(f"{d['heldout_set']}: {m}{auto}")
            y += 1.0
        y += 0.6
    ax.set_yticks(ticks)
    ax.set_yticklabels(names, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("mean per-vertex error (mm), rigid alignment")
    ax.set_xlim(0, max(r["rigid_mm"] for d, _ in runs for r in d["decomposition"]["methods"].values()) * 1.18)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.45, -0.13), ncol=4, frameon=False)
    ax.set_title("Where the error comes from (1 px, camera known)", fontsize=9)
    ax.grid(axis="x", alpha=0.3)

    ax = axes[1]
    for (d, a), mk, col in zip(runs, ("o", "s"), ("#4c72b0", "#c44e52")):
        ts, rs = a["true_size"], a["rec_size"]
        r = d["decomposition"]["methods"]["meshik"]
        corr = r["corr_size_vs_true"]
        ax.scatter(ts, rs, s=14, marker=mk, color=col, alpha=0.8,
                   label=f"{d['heldout_set']}: ratio {r['size_ratio']['mean']:.3f} ± "
                         f"{r['size_ratio']['std']:.3f}, r = {corr if corr is None else round(corr, 2)}")
    lo = min(min(a["true_size"].min(), a["rec_size"].min()) for _, a in runs) - 1
    hi = max(max(a["true_size"].max(), a["rec_size"].max()) for _, a in runs) + 1
    ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
    ax.set_xlabel("true size (mm, RMS radius)")
    ax.set_ylabel("reconstructed size (meshik)")
    ax.set_aspect("equal")
    ax.legend(fontsize=6.5, loc="upper left", frameon=False)
    ax.set_title("Size: reconstructed vs true", fontsize=9)

    ax = axes[2]
    width = 0.38
    for j, ((d, _), col) in enumerate(zip(runs, ("#4c72b0", "#c44e52"))):
        lr = d["decomposition"]["landmark_rms_mm"]
        ax.bar(np.arange(3) + (j - 0.5) * width, [lr[k] for k in "xyz"], width, color=col,
               label=d["heldout_set"])
    ax.set_xticks(range(3))
    ax.set_xticklabels(["x", "y", "z (depth)"])
    ax.set_ylabel("3D landmark RMS error (mm), similarity-aligned")
    ax.legend(fontsize=7, frameon=False)
    ax.set_title("Landmark error per axis", fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    n = [d["protocol"]["subjects"] for d, _ in runs]
    return _save_figure(
        fig, out_dir / "eval_decomposition.png", 95,
        f"Error decomposition on the two held-out sets ({' and '.join(map(str, n))} faces)",
        tight=True)


# ---------------------------------------------------------------- entry point
def uncertainty_protocol():
    """The parts of this protocol evaluation/uncertainty.py's calibration uses (passed in: that
    module does not import this one)."""
    from . import uncertainty as _uncertainty_eval

    return _uncertainty_eval.Protocol(
        heldout_sets=tuple(HELDOUT_SETS), heldout_set=heldout_set, draw_protocol=draw_protocol,
        landmark_doc=landmark_doc, principal_point=PRINCIPAL_POINT, image_side=IMAGE_SIDE,
        draw_mesh=draw_mesh, save_figure=_save_figure)


def evaluate(model=None, out=None, n_subjects=None, quick=False, figures_dir=None,
             progress=print, data=None) -> dict:
    """Run on both held-out sets, write results.json and table.md into ``out``, the figures
    into ``figures_dir`` (None: no figures); returns the results document (the first set's
    results at the top level, the second set's under ``wide``). ``data``: the open data, used
    only when the model directory lacks the second set (it is then made and cached)."""
    t0 = time.perf_counter()
    doc, arrays = run(model, n_subjects, quick, progress)
    wdoc, warrays = run(model, n_subjects, quick, progress, heldout=_wide.NAME, data=data,
                        rec=arrays["rec"])
    doc["wide"] = {k: wdoc[k] for k in ("heldout_set", "subjects", "results", "oracle_landmarks",
                                        "decomposition", "known_size", "goals", "region_vertices")}
    doc["wide"]["protocol"] = {"subjects": wdoc["protocol"]["subjects"],
                               "noise_px": wdoc["protocol"]["noise_px"]}
    doc["wide"]["generator"] = _wide.WideSettings().as_dict()
    doc["timings_s"]["wide_total"] = wdoc["timings_s"]["total"]
    from . import uncertainty as _uncertainty_eval  # issue 14 item 5: is the std calibrated?

    t_unc = time.perf_counter()
    if figures_dir:
        Path(figures_dir).mkdir(parents=True, exist_ok=True)
    doc["uncertainty"] = _uncertainty_eval.run(
        uncertainty_protocol(), rec=arrays["rec"], n_subjects=QUICK_SUBJECTS if quick and n_subjects is None else n_subjects,
        data=data, progress=progress,
        figure=Path(figures_dir) / "uncertainty_heatmap.png" if figures_dir else None)
    doc["timings_s"]["uncertainty"] = round(time.perf_counter() - t_unc, 3)
    out = Path(out) if out else REPO_DIR / "build" / "evaluation"
    out.mkdir(parents=True, exist_ok=True)
    figures = []
    if figures_dir:
        figures = write_figures(doc, arrays, figures_dir)
        figures.append(write_decomposition_figure([(doc, arrays), (doc["wide"], warrays)],
                                                  figures_dir))
        if doc["uncertainty"].get("figure"):
            figures.append(Path(doc["uncertainty"]["figure"]))
    doc["figures"] = [str(p) for p in figures]
    doc["timings_s"]["total_with_figures"] = round(time.perf_counter() - t0, 3)
    (out / "results.json").write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    (out / "table.md").write_text(table_markdown_file(doc), encoding="utf-8")
    if progress:
        progress(markdown_table(doc))
        for g in doc["goals"]:
            progress(g["line"])
        k = doc["results"]["meshik"]["1px" if "1px" in doc["results"]["meshik"] else
                                     next(iter(doc["results"]["meshik"]))]["camera_known"]
        sa = k["similarity_aligned"]
        progress(f"size ambiguity (meshik, camera known): reconstruction/true size "
                 f"{sa['size_ratio']['mean']:.3f} ± {sa['size_ratio']['std']:.3f}, estimated/true "
                 f"camera distance {k['estimated_distance_ratio']['mean']:.3f} ± "
                 f"{k['estimated_distance_ratio']['std']:.3f}; error with scale "
                 f"{sa['mean_mm']:.2f} mm vs rigid {k['mean_mm']:.2f} mm")
        progress("oracle (true 3D landmarks): " + ", ".join(
            f"{m} {doc['oracle_landmarks'][m]['mean_mm']:.2f}" for m in METHODS) + " mm")
        w = doc["wide"]
        progress(f"second held-out set ({w['protocol']['subjects']} faces, wide generator), rigid:")
        progress(markdown_table(w))
        progress("after similarity alignment:")
        progress(markdown_table(w, similarity=True))
        progress("oracle (true 3D landmarks): " + ", ".join(
            f"{m} {w['oracle_landmarks'][m]['mean_mm']:.2f}" for m in METHODS) + " mm")
        for g in w["goals"]:
            progress(g["line"])
        progress("where the error comes from (1 px, camera known; mm):")
        progress(decomposition_table([doc, w]))
        progress("with a known size (rigid, mm):")
        progress(known_size_table([doc, w]))
        for p in figures:
            progress(f"wrote {p}")
        progress(f"wrote {out / 'results.json'} and {out / 'table.md'}")
        progress(f"evaluation time {doc['timings_s']['total_with_figures']:.1f} s "
                 f"({doc['timings_s']['reconstructions']} reconstructions, "
                 f"{doc['timings_s']['per_reconstruction_ms']:.1f} ms each)")
    return doc
