"""Is the predicted uncertainty calibrated? (issue 14 item 5), bpy-free.

On each held-out set (evaluate.HELDOUT_SETS) every face is reconstructed from its evaluate
protocol landmarks (1 px noise, camera known, the subject's labels) and its predicted per-vertex
standard deviations (core/uncertainty.py) are compared with the true error after the evaluate
rigid alignment (Kabsch, no scale):

* ``within_1sigma`` / ``within_2sigma``: the fraction of vertex coordinates whose error |e_a| is
  within 1 and 2 predicted per-axis standard deviations (calibrated Gaussian: 0.683 and 0.954);
* ``z_rms``: sqrt(mean (e_a / sigma_a)^2) (calibrated: 1; > 1 overconfident);
* ``ratio_rms``: the RMS error over the RMS predicted std, per face, averaged;
* ``corr_face``: the correlation over faces of the predicted RMS std with the actual RMS error;
* ``corr_vertex``: the correlation over vertices of the mean predicted std with the mean
  absolute error (where on the face the error is).

Nothing is fitted on the held-out sets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..core import landmark_file as _lf
from ..core import reconstruct as _rc
from ..core import uncertainty as _unc

# The evaluate protocol (held-out sets, cameras, noise, drawing) is evaluation/evaluate.py's;
# it calls this module with the few parts of it this module needs as a Protocol ``ev`` (this
# module does not import evaluate: no import cycle, and no hidden dependence on the rest of it).


@dataclass(frozen=True)
class Protocol:
    """What this calibration takes from evaluate.py (evaluate builds it: evaluate.uncertainty_protocol())."""

    heldout_sets: tuple           # the held-out set names
    heldout_set: Callable         # (rec, name, data, progress) -> (subjects, truth vertices)
    draw_protocol: Callable       # (n) -> per-face camera and noise draws
    landmark_doc: Callable        # (points, camera) -> a landmark-file document
    principal_point: tuple        # (cx, cy) px
    image_side: int               # px
    draw_mesh: Callable           # the figures' mesh drawing
    save_figure: Callable         # (fig, path, dpi, title, fontsize) -> Path

NOISE_PX = 1.0
METHODS = ("meshik", "linear")
GAUSS_1 = 0.6827
GAUSS_2 = 0.9545


def calibration(ev, rec, heldout: str, methods=METHODS, n_subjects: int | None = None,
                data=None, progress=None, known_size: bool = False, maps: dict | None = None) -> dict:
    """The calibration numbers of one held-out set, per method. With ``known_size`` the true
    interpupillary distance is given (the scale is known). ``ev``: evaluate's Protocol. ``maps``: a dict receiving per
    (set, method) the mean predicted std and mean actual error per vertex (the figure's)."""
    fs = rec.fs
    held, truth_all = ev.heldout_set(rec, heldout, data, progress)
    n = len(held) if n_subjects is None else int(n_subjects)
    if not 1 <= n <= len(held):
        raise ValueError(f"subjects must be 1..{len(held)}, got {n}")
    protocol = ev.draw_protocol(len(held))[:n]
    lmv = rec.landmark_vertices
    names = list(rec.model.landmark_names)
    out = {}
    for m in methods:
        z_all, err_face, std_face, abs_err, pred = [], [], [], [], []
        lm_z = []
        for i in range(n):
            s, p = held[i], protocol[i]
            truth = truth_all[i]
            gt_lm = np.ascontiguousarray(truth[lmv])
            cam = fs.Camera(fs.Projection.PERSPECTIVE, p["focal_length_px"], ev.principal_point,
                            ev.image_side, ev.image_side)
            uv = np.asarray(fs.LandmarkEstimator.project(gt_lm, cam, np.array(p["centre_mm"]), 0.0))
            pts = uv + NOISE_PX * p["unit_noise"]
            camera = {"model": "perspective", "focal_length_px": p["focal_length_px"],
                      "principal_point": list(ev.principal_point)}
            lf = _lf.parse(ev.landmark_doc(pts, camera), f"{s['subject_id']} {heldout}")
            ipd = None
            if known_size:
                from ..core import known_size as _ks
                ipd = _ks.ipd(gt_lm, names)
            settings = _rc.Settings(gender=s["gender"], ethnicity=s["ethnicity"], method=m,
                                    ipd_mm=ipd)
            est, lm3, _c, k, info = rec.sized_landmarks3d(lf, settings)
            verts, _ = rec.surface(lm3, m, settings)
            unc = _unc.compute(rec, lf, settings, est, lm3, verts, size_scale=k,
                               known_size=info is not None)
            t = fs.similarity_transform(np.ascontiguousarray(verts), truth, False)
            e = np.asarray(t.apply(np.ascontiguousarray(verts))) - truth        # #V by 3
            z_all.append((e / unc.vertex_axis_std_mm).ravel())
            err_face.append(math.sqrt((e ** 2).sum(axis=1).mean() / 3))
            std_face.append(math.sqrt((unc.vertex_std_mm ** 2).mean()))
            abs_err.append(np.sqrt((e ** 2).sum(axis=1) / 3))
            pred.append(unc.vertex_std_mm)
            tl = fs.similarity_transform(np.ascontiguousarray(lm3), gt_lm, False)
            el = np.asarray(tl.apply(np.ascontiguousarray(lm3))) - gt_lm
            lm_z.append((el / np.maximum(unc.landmark_std_mm, 1e-9)).ravel())
        z = np.concatenate(z_all)
        zl = np.concatenate(lm_z)
        err_face, std_face = np.array(err_face), np.array(std_face)
        abs_err, pred = np.array(abs_err), np.array(pred)
        out[m] = {
            "subjects": n,
            "within_1sigma": round(float((np.abs(z) <= 1).mean()), 4),
            "within_2sigma": round(float((np.abs(z) <= 2).mean()), 4),
            "z_rms": round(float(np.sqrt((z ** 2).mean())), 4),
            "landmarks_within_1sigma": round(float((np.abs(zl) <= 1).mean()), 4),
            "landmarks_within_2sigma": round(float((np.abs(zl) <= 2).mean()), 4),
            "ratio_rms": round(float((err_face / std_face).mean()), 4),
            "predicted_std_mm": round(float(std_face.mean()), 4),
            "actual_rms_error_mm": round(float(err_face.mean()), 4),
            "corr_face": round(float(np.corrcoef(std_face, err_face)[0, 1]), 4) if n > 2 else None,
            "corr_vertex": round(float(np.corrcoef(pred.mean(axis=0), abs_err.mean(axis=0))[0, 1]), 4),
        }
        if maps is not None:
            maps[(heldout, m)] = (pred.mean(axis=0), abs_err.mean(axis=0))
    return out


def write_figure(ev, rec, maps: dict, path) -> "Path":
    """The heat map: per held-out set (rows), the mean predicted per-vertex std and the mean
    actual per-axis RMS error (meshik, 1 px, camera known) on the mean face, one colour scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import colors as mcolors

    keys = [k for k in maps if k[1] == "meshik"] or list(maps)
    top = max(float(np.percentile(np.concatenate(maps[k]), 99)) for k in keys)
    norm = mcolors.Normalize(0.0, top)
    cmap = plt.get_cmap("inferno")
    tris = np.asarray(rec.triangles)
    fig, axes = plt.subplots(len(keys), 2, figsize=(7.2, 3.6 * len(keys)), squeeze=False)
    for row, k in enumerate(keys):
        for col, (vals, label) in enumerate(zip(maps[k], ("predicted std", "actual error"))):
            ax = axes[row][col]
            ev.draw_mesh(ax, rec.mean, tris, "front", face_values=vals[tris].mean(axis=1),
                          cmap=cmap, norm=norm)
            ax.set_title(f"{k[0]}, {k[1]}: {label}\nmean {vals.mean():.2f} mm", fontsize=9)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=axes, shrink=0.6, label="mm (per-axis RMS, mean over faces)")
    return ev.save_figure(fig, path, 110, "Uncertainty: predicted per-vertex std vs actual error "
                            "(1 px, camera known, rigid alignment)", 10)


def run(ev, model=None, n_subjects: int | None = None, data=None, progress=print, rec=None,
        methods=METHODS, figure=None) -> dict:
    """Calibration on both held-out sets (and with a known size); ``ev``: evaluate's Protocol;
    ``figure``: a PNG path for the heat map (:func:`write_figure`)."""
    rec = rec if rec is not None else _rc.Reconstructor(model)
    maps: dict = {}
    doc = {"noise_px": NOISE_PX, "camera": "known", "ideal": {"within_1sigma": GAUSS_1,
                                                             "within_2sigma": GAUSS_2, "z_rms": 1.0},
           "sets": {}}
    for name in ev.heldout_sets:
        doc["sets"][name] = calibration(ev, rec, name, methods, n_subjects, data, progress, maps=maps)
        doc["sets"][name + "_known_ipd"] = calibration(ev, rec, name, methods, n_subjects, data,
                                                       progress, known_size=True)
        if progress:
            for m, r in doc["sets"][name].items():
                progress(f"uncertainty {name} {m}: within 1σ {r['within_1sigma']:.3f}, 2σ "
                         f"{r['within_2sigma']:.3f}, z_rms {r['z_rms']:.2f}, face corr "
                         f"{r['corr_face']}, predicted {r['predicted_std_mm']:.2f} mm vs actual "
                         f"{r['actual_rms_error_mm']:.2f} mm")
    if figure is not None:
        doc["figure"] = str(write_figure(ev, rec, maps, figure))
    return doc
