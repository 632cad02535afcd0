"""Accuracy of the landmark detector on the held-out sketches (``tools/facesketch evaluate
--detector``), bpy-free.

Protocol: the 30 held-out subjects (never seen by the shape or the appearance model) are
rendered once each with the ``heldout`` drawing styles of :mod:`.sketches` (line widths, crease
angles and smoothing outside the training ranges; other image sizes), seed 0. On each sketch
the detector runs from the ink alone. Error of a landmark: its distance to the true projection
divided by the inter-ocular distance (between the two eye centres, each the mean of its 8
points); per sketch the mean over the 83 (and per region); a sketch *fails* when its mean error
exceeds 10 %. Goal: mean ≤ 5 %, no failures. The same is measured on the style-shifted held-out
sets of :mod:`.style_shift` (renderer styles and image transforms not used in training; a
failure that is not flagged low-confidence counts as unflagged).

End to end: each sketch's detected and true landmarks are reconstructed (MeshIK, the subject's
gender and ethnicity, the camera that drew the sketch) and compared with the subject's true
surface (mean per-vertex distance after a rigid alignment, as in :mod:`.evaluate`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ..core import detect as _detect
from ..core import landmark_file as _lf
from ..core import reconstruct as _rc
from .evaluate import aligned_errors
from ..core.paths import REPO_DIR
from ..core import images as _images
from ..building import model_folder as _folder

REGIONS = {"eyes": range(0, 16), "brows": range(16, 36), "nose": range(36, 48),
           "mouth": range(48, 68), "outline": range(68, 83)}
FAIL = 0.10
GOAL_MEAN = 0.05


def _stats(v) -> dict:
    v = np.asarray(v, float)
    return {"mean": round(float(v.mean()), 5), "median": round(float(np.median(v)), 5),
            "min": round(float(v.min()), 5),
            "max": round(float(v.max()), 5), "std": round(float(v.std()), 5)}


def _detect_set(rec, det, sketch_dir: Path, manifest: dict, held: list, truth_all,
                end_to_end: bool, progress) -> tuple[list, list]:
    """Rows (per sketch) and (image, truth, found, row) arrays of one sketch set."""
    rows, arrays = [], []
    for item in manifest["items"]:
        true_lf = _lf.read(sketch_dir / item["landmarks"])
        truth = np.asarray(true_lf.points, float)
        t0 = time.perf_counter()
        doc = det.detect(sketch_dir / item["image"])
        ms = 1e3 * (time.perf_counter() - t0)
        found = np.asarray(doc["points"], float)
        e = np.linalg.norm(found - truth, axis=1) / _detect.interocular(truth)
        s = held[item["subject"]]
        row = {"sketch": item["image"], "subject_id": s["subject_id"],
               "style": {k: (round(v, 3) if isinstance(v, float) else v)
                         for k, v in item["style"].items()},
               "mean_error_iod": round(float(e.mean()), 5),
               "regions_iod": {r: round(float(e[list(ix)].mean()), 5)
                               for r, ix in REGIONS.items()},
               "failed": bool(e.mean() > FAIL),
               "confidence": doc["detection"]["confidence"],
               "low_confidence": doc["detection"]["low_confidence"],
               "detect_ms": round(ms, 2)}
        if end_to_end:
            settings = _rc.Settings(gender=s["gender"], ethnicity=s["ethnicity"], method="meshik")
            det_doc = true_lf.to_json()
            det_doc["points"] = [[float(x), float(y)] for x, y in found]
            det_lf = _lf.parse(det_doc, f"{item['image']} (detected)")
            v_true = rec.reconstruct(true_lf, settings).vertices
            v_det = rec.reconstruct(det_lf, settings).vertices
            row["surface_error_mm"] = {
                "from_true_landmarks": round(float(aligned_errors(
                    rec.fs, v_true, truth_all[item["subject"]], False)[0].mean()), 4),
                "from_detected_landmarks": round(float(aligned_errors(
                    rec.fs, v_det, truth_all[item["subject"]], False)[0].mean()), 4)}
        rows.append(row)
        arrays.append((sketch_dir / item["image"], truth, found, row))
        if progress:
            progress(f"  {sketch_dir.name}/{item['image']}: error {100 * e.mean():.1f}% of the "
                     f"inter-ocular distance, confidence {row['confidence']:.2f}")
    return rows, arrays


def _summary(rows: list, end_to_end: bool) -> dict:
    err = [r["mean_error_iod"] for r in rows]
    failed = [r for r in rows if r["failed"]]
    summary = {
        "sketches": len(rows),
        "mean_error_iod": _stats(err),
        "regions_iod": {r: _stats([x["regions_iod"][r] for x in rows]) for r in REGIONS},
        "failures": len(failed),
        "failure_rate": round(len(failed) / len(rows), 4),
        "low_confidence": int(sum(r["low_confidence"] for r in rows)),
        "unflagged_failures": int(sum(not r["low_confidence"] for r in failed)),
        "confidence": _stats([r["confidence"] for r in rows]),
        "detect_ms_median": round(float(np.median([r["detect_ms"] for r in rows])), 2),
        "goal": {"mean_error_iod_max": GOAL_MEAN, "failures_max": 0,
                 "met": bool(np.mean(err) <= GOAL_MEAN and not failed)},
    }
    if end_to_end:
        summary["surface_error_mm"] = {
            k: _stats([r["surface_error_mm"][k] for r in rows])
            for k in ("from_true_landmarks", "from_detected_landmarks")}
    return summary


def run(model=None, sketch_dir=None, blender=None, end_to_end: bool = True,
        progress=print, sets: tuple[str, ...] | None = None) -> tuple[dict, dict]:
    """Detect on every sketch of the held-out sets (``sets``: names of
    style_shift.ALL_SETS, default all; the first is the in-style ``heldout`` set, whose
    summary is the document's ``summary``; ``sketch_dir`` overrides where that one is
    rendered). End to end only on ``heldout``. Returns the results document and, per set, the
    per-sketch arrays."""
    from ..building import sketches as _sk
    from . import style_shift as _ss

    t_start = time.perf_counter()
    rec = _rc.Reconstructor(model)
    det = _detect.Detector(statistical_model=rec.model)
    sets = tuple(sets or _ss.ALL_SETS)
    for name in sets:
        if name not in _ss.ALL_SETS:
            raise ValueError(f"unknown held-out sketch set {name!r} (expected one of "
                             f"{', '.join(_ss.ALL_SETS)})")
    if sketch_dir is not None or sets == ("heldout",):
        d = Path(sketch_dir) if sketch_dir else _folder.of(rec.model_dir).sketches("heldout")
        found = {"heldout": (d, _sk.render_sketch_set(rec.model_dir, "heldout", d, variants=1,
                                                      seed=0, blender=blender, jobs=1,
                                                      progress=progress))}
        sets = ("heldout",)
    else:
        found = _ss.sketch_sets(rec.model_dir, blender=blender, progress=progress)
    folder = _folder.of(rec.model_dir)
    truth_all = np.load(folder.vertices_file("heldout"))
    held = folder.subjects("heldout")
    results, arrays = {}, {}
    for name in sets:
        d, manifest = found[name]
        e2e = end_to_end and name == "heldout"
        rows, arr = _detect_set(rec, det, d, manifest, held, truth_all, e2e, progress)
        results[name] = {"sketch_set": str(d), "sketch_set_key": manifest["key"],
                         "summary": _summary(rows, e2e), "sketches": rows}
        arrays[name] = arr
    first = results[sets[0]]
    doc = {"protocol": __doc__.split("\n\n")[1].replace("\n", " "),
           "sketch_set": first["sketch_set"], "sketch_set_key": first["sketch_set_key"],
           "summary": first["summary"], "sketches": first["sketches"],
           "sets": {k: {kk: v[kk] for kk in ("sketch_set", "sketch_set_key", "summary")}
                    for k, v in results.items()},
           "time_s": round(time.perf_counter() - t_start, 2)}
    doc["sets_sketches"] = {k: v["sketches"] for k, v in results.items() if k != sets[0]}
    return doc, arrays


def markdown(doc: dict) -> str:
    s = doc["summary"]
    lines = ["| region | mean error (% inter-ocular) | median | max |", "|---|---|---|---|"]
    for r, v in s["regions_iod"].items():
        lines.append(f"| {r} | {100 * v['mean']:.2f} | {100 * v['median']:.2f} | "
                     f"{100 * v['max']:.2f} |")
    e = s["mean_error_iod"]
    lines.append(f"| **all 83** | **{100 * e['mean']:.2f}** | {100 * e['median']:.2f} | "
                 f"{100 * e['max']:.2f} |")
    lines.append("")
    lines.append(f"Failures (mean error > {100 * FAIL:.0f} %): {s['failures']} of "
                 f"{s['sketches']}; flagged low-confidence: {s['low_confidence']}; detection "
                 f"median {s['detect_ms_median']:.1f} ms.")
    if "surface_error_mm" in s:
        se = s["surface_error_mm"]
        lines.append(f"End to end (MeshIK, camera known): surface error "
                     f"{se['from_detected_landmarks']['mean']:.2f} mm from detected landmarks vs "
                     f"{se['from_true_landmarks']['mean']:.2f} mm from the true ones.")
    if len(doc.get("sets", {})) > 1:
        lines += ["", "Per held-out set (% inter-ocular; `heldout` is the in-style set, the "
                  "others are style-shifted, see facesketch.evaluation.style_shift):", "",
                  "| set | " + " | ".join(REGIONS) + " | all 83 | median | max | failures | "
                  "flagged | unflagged failures | ms |",
                  "|---" * (len(REGIONS) + 8) + "|"]
        for name, st in doc["sets"].items():
            v = st["summary"]
            e = v["mean_error_iod"]
            lines.append(f"| {name} | " + " | ".join(
                f"{100 * v['regions_iod'][r]['mean']:.2f}" for r in REGIONS)
                + f" | **{100 * e['mean']:.2f}** | {100 * e['median']:.2f} | "
                f"{100 * e['max']:.2f} | {v['failures']} | {v['low_confidence']} | "
                f"{v['unflagged_failures']} | {v['detect_ms_median']:.0f} |")
    return "\n".join(lines) + "\n"


def write_figure(arrays: dict, path: Path, count: int = 4) -> Path:
    """Detected (red) and true (green) landmarks: one row per held-out set (``arrays``: set
    name -> run()'s per-sketch arrays), its best, median-ish and worst sketches."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(arrays)
    fig, axs = plt.subplots(len(names), count, figsize=(3.2 * count, 3.6 * len(names)),
                            squeeze=False)
    for name, axrow in zip(names, axs):
        pick = sorted(arrays[name], key=lambda a: a[3]["mean_error_iod"])
        idx = np.linspace(0, len(pick) - 1, count).round().astype(int)
        _figure_row(name, [pick[k] for k in idx], axrow)
    axs[0][0].legend(loc="lower left", fontsize=7, frameon=False)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def _figure_row(name: str, picks: list, axs) -> None:
    for ax, (img_path, truth, found, row) in zip(axs, picks):
        img = _images.read_image(img_path)
        ax.imshow(img[..., 0], cmap="gray", vmin=0, vmax=1)
        ax.plot(truth[:, 0], truth[:, 1], "o", ms=2.2, color="#1a9850", label="true")
        ax.plot(found[:, 0], found[:, 1], "+", ms=3.5, mew=0.8, color="#d73027", label="detected")
        lo = np.minimum(truth.min(0), found.min(0))
        hi = np.maximum(truth.max(0), found.max(0))
        pad = 0.12 * (hi - lo).max()
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(hi[1] + pad, lo[1] - pad)
        ax.set_title(f"{name}: {row['subject_id']} {100 * row['mean_error_iod']:.1f}% IOD\n"
                     f"confidence {row['confidence']:.2f}"
                     + (" (flagged)" if row["low_confidence"] else ""), fontsize=8)
        ax.axis("off")


def evaluate(model=None, out=None, figures_dir=None, blender=None, end_to_end=True,
             progress=print, sets=None) -> dict:
    doc, arrays = run(model, blender=blender, end_to_end=end_to_end, progress=progress,
                      sets=sets)
    out = Path(out) if out else REPO_DIR / "build" / "evaluation"
    out.mkdir(parents=True, exist_ok=True)
    if figures_dir:
        doc["figure"] = str(write_figure(arrays, Path(figures_dir) / "detect_examples.png"))
    (out / "detection.json").write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    (out / "detection.md").write_text(markdown(doc), encoding="utf-8")
    if progress:
        progress(markdown(doc))
        progress(f"wrote {out / 'detection.json'} and {out / 'detection.md'}"
                 + (f" and {doc['figure']}" if "figure" in doc else ""))
    return doc
