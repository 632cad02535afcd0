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

from . import landmark_file as _lf
from . import reconstruct as _rc
from .paths import REPO_DIR, project_data_dir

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
def run(model=None, n_subjects: int | None = None, quick: bool = False, progress=print) -> dict:
    """Run the protocol; returns the results document and the arrays the figures need."""
    t_start = time.perf_counter()
    rec = _rc.Reconstructor(model)
    fs = rec.fs
    dset = rec.model_dir / "dataset"
    truth_all = np.load(dset / "heldout_vertices.npy")
    held = [s for s in json.loads((dset / "subjects.json").read_text())["subjects"]
            if s["split"] == "heldout"]
    if len(held) != len(truth_all):
        raise ValueError(f"{dset}: {len(held)} held-out subjects but {len(truth_all)} vertex sets")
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
    elapsed = time.perf_counter() - t_start
    doc = {
        "format": "facesketch.evaluation", "version": 1,
        "model_file": str(rec.model_file),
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
            "labels": "gender and ethnicity from dataset/subjects.json",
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
        "oracle_landmarks": {
            "note": "surface methods given the TRUE 3D landmarks (section 6 alone, no estimation)",
            **{m: {"mean_mm": float(o.mean()), "std_mm": _stats(o.mean(axis=1))["std"]}
               for m, o in oracle.items()}},
        "goals": goals,
        "timings_s": {"total": round(elapsed, 3), "reconstructions": n_rec,
                      "reconstruct_total": round(t_rec, 3),
                      "per_reconstruction_ms": round(1000 * t_rec / max(n_rec, 1), 3),
                      "model_load": round(rec.load_ms / 1000.0, 3)},
    }
    arrays = {"rec": rec, "truth": truth_all[:n], "err": err, "err_sim": err_sim, "keep": keep, "regions": regions,
              "protocol": protocol}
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
    fig.suptitle(f"Per-vertex error on the mean face\n({n} held-out faces, 1 px noise, camera known)",
                 fontsize=10)
    p = out_dir / "eval_heatmap.png"
    fig.savefig(p, dpi=90)
    plt.close(fig)
    written.append(p)

    # --- Fig. 8B: bar chart per method and noise
    noises = [noise_key(s) for s in doc["protocol"]["noise_px"]]
    rows = list(METHODS) + [PARALLEL]
    labels = {PARALLEL: "meshik (parallel)"}
    palette = {"meshik": "#1f77b4", "rbf": "#ff7f0e", "linear": "#2ca02c", "mean": "#7f7f7f",
               PARALLEL: "#9ecae1"}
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
    fig.suptitle(f"Reconstruction error by method and pixel noise ({n} held-out faces, rigid alignment)",
                 fontsize=10)
    fig.tight_layout()
    p = out_dir / "eval_methods.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    written.append(p)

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
    p = out_dir / "eval_projection.png"
    fig.savefig(p, dpi=95)
    plt.close(fig)
    written.append(p)
    return written


# ---------------------------------------------------------------- entry point
def evaluate(model=None, out=None, n_subjects=None, quick=False, figures_dir=None,
             progress=print) -> dict:
    """Run, write results.json and table.md into ``out``, the figures into ``figures_dir``
    (None: no figures); returns the results document."""
    t0 = time.perf_counter()
    doc, arrays = run(model, n_subjects, quick, progress)
    out = Path(out) if out else REPO_DIR / "build" / "evaluation"
    out.mkdir(parents=True, exist_ok=True)
    figures = write_figures(doc, arrays, figures_dir) if figures_dir else []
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
        for p in figures:
            progress(f"wrote {p}")
        progress(f"wrote {out / 'results.json'} and {out / 'table.md'}")
        progress(f"evaluation time {doc['timings_s']['total_with_figures']:.1f} s "
                 f"({doc['timings_s']['reconstructions']} reconstructions, "
                 f"{doc['timings_s']['per_reconstruction_ms']:.1f} ms each)")
    return doc
