"""Wrap any face or head mesh as a CS-face (issue 17 part 1), bpy-free.

:func:`make_cs_face` takes a character mesh of any topology (:mod:`.meshfile`: OBJ, glTF/GLB;
mm, +Y up, the face toward +Z) and registers the face template onto it:

1. **Clean-up and checks** (:func:`prepare_mesh`): ValueError naming the problem for no faces,
   more than ``MAX_VERTICES`` vertices, non-finite positions, a non-manifold mess (more than
   ``MAX_NONMANIFOLD_FRACTION`` of the edges shared by 3+ triangles) and several disconnected
   parts of comparable size. Parts are the connected components of the triangles; when the
   largest holds at least ``DOMINANT_AREA`` of the surface area it is the character and the
   rest (eyeballs, teeth, lashes, hair cards) is dropped and listed in the report.
2. **83 landmarks on the character** (:func:`detect_landmarks`): the mesh is drawn front-on as a
   line drawing (:mod:`.line_render`), the project's detector finds the 83 points, and each is
   lifted onto the surface under it. ``PASSES`` passes from each of several starts (nose-tip
   candidates from the shape alone, :func:`_nose_candidates`, times ``START_SCALES`` sizes): each
   next pass frames the face found by the one before as the training sketches frame theirs (the
   face's outline width ``FACE_WIDTH_FRACTION`` of a ``RENDER_SIZE`` image) and starts the search
   from its points. A pass counts only when its points are shaped like a face in 3D
   (:func:`_shape_residual` at most ``MAX_SHAPE_RESIDUAL``); the most confident one that counts
   decides, and with ``CONSENSUS`` or more confident ones each point is their median. A best
   confidence below ``MIN_CONFIDENCE`` (or no pass that counts) is "no frontal face found". Or given
   (``--landmarks``, :func:`read_landmarks`): a 3D landmark JSON in the mesh's frame
   (``{"format": "facesketch.landmarks3d", "points": [[x, y, z] | null] * 83}``, as
   ``reconstruct`` writes ``landmarks3d.json``, mm), or the 2D landmark file this module writes
   beside a wrap (``front_landmarks.json``: the project's landmark format plus the
   ``front_view`` pixel <-> mm mapping of ``front.png``; the points the fit did not use are
   null), edited and given back; its points weigh as detected ones (step 4).
3. **Similarity** (Umeyama) of the model's mean face landmarks onto the character's; the
   character is mapped into the model frame with its inverse, so every setting is in template
   millimetres whatever the character's size.
4. **Non-rigid ICP** (:func:`facesketch.core.nonrigid.nonrigid_fit`): smoothness on the
   displacement, landmarks pulled to theirs, the other vertices to their closest points on the
   character. Detected landmarks (a few mm off) weigh ``DETECTED_WEIGHT`` and guide only the
   stiff levels (then ``RELEASED`` of that); mixed with given ones (the artist moved some
   empties) they fade near the given ones (``NEAR_GIVEN_MM``), are let go in the soft levels,
   and the similarity weighs both kinds as the fit does; the outline and, without a texture,
   the brows are not used (the drawing's outline is the mask's border; brows are painted, not
   modelled).
5. **Checks of the fit**: folded or inverted triangles (normal opposite to the mean face's, or
   area below ``DEGENERATE_AREA`` of it) refuse the fit with the reason; surface distances and
   landmark residuals are reported at the character's scale.
6. **Texture**: every texel of the template's UV layout is a point on the wrapped template; its
   closest point on the character gives the character's UV there and the colour is sampled
   (bilinear). Without a texture or UVs, the material colour.

Outputs (written together, :func:`facesketch.core.safeio.write_dir`): ``face.obj`` (the
template's vertex order and triangles, with its UVs; **in the model frame**: the similarity of
step 3 removed, so ``--cartoon DIR/face.obj`` blends it with human faces of the model's size),
``face.mtl``, ``texture.png``, ``fit.json`` (the report, with the similarity that puts
``face.obj`` back onto the character) and ``landmarks3d.json`` (the 83 points used, the mesh's
frame). An automatic detection adds ``front.png`` and ``front_landmarks.json``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from . import landmark_file as _lf
from . import line_render as _lr
from . import meshfile as _mf
from . import nonrigid as _nr

MAX_VERTICES = _mf.MAX_VERTICES
#: The largest part must hold this share of the surface area; smaller parts are dropped.
DOMINANT_AREA = 0.6
#: More edges than this share used by 3+ triangles is a non-manifold mess.
MAX_NONMANIFOLD_FRACTION = 0.01
#: The character's width (x extent, mm) must be in this range (the template's face is about
#: TYPICAL_FACE_WIDTH_MM wide): a model 1000 times too big or small is refused with the fix.
FACE_WIDTH_RANGE_MM = (20.0, 2000.0)
TYPICAL_FACE_WIDTH_MM = 150.0
#: Detection: render side (px), the face outline's share of it, the confidence needed.
RENDER_SIZE = 768
FACE_WIDTH_FRACTION = 0.45
MIN_CONFIDENCE = 0.5
#: Detection passes (each frames and masks the face found by the previous one).
PASSES = 3
#: Detection starts: the geometric guess's size times these (the most confident pass wins).
START_SCALES = (1.0, 0.88, 1.14)
#: A pass counts only when its eye, nose and mouth points are shaped like a face in 3D: their
#: mean distance from the mean face's (similarity fitted) at most this share of the eye
#: distance (faces, also cartoon ones: 0.08-0.16; a sphere or a cube: 0.2-0.3).
MAX_SHAPE_RESIDUAL = 0.18
#: With this many passes or more that count, each landmark is their median (then onto the
#: surface): a steadier estimate than the most confident pass alone.
CONSENSUS = 3
#: Detection stops after the start in which this many passes have counted (each start's
#: passes are finished; 3 starts of 6 when all count; the starts are ordered so every nose
#: candidate is tried first at size 1): the rest rarely change the median.
ENOUGH_PASSES = 9
#: Weight of detected landmarks in the fit, relative to given ones.
DETECTED_WEIGHT = 0.1
#: A detected point counts only with ink this close (px) in the drawing.
INK_SUPPORT_PX = 3
#: Landmark weights in the fit: outline points are contours.
OUTLINE = slice(68, 83)
BROWS = slice(16, 36)
OUTLINE_WEIGHT = 0.5
#: A wrapped triangle whose area falls below this share of the mean face's is degenerate.
DEGENERATE_AREA = 0.02
#: Settings of the non-rigid ICP (template mm).
FIT = _nr.FitSettings(stiffness=(50.0, 20.0, 8.0, 3.0, 1.0, 0.5), iters_per_stiffness=2,
                      landmark_weight=20.0, min_normal_cos=0.5, max_corr_dist=5.0)
#: Detected landmarks: the stiff levels with them, then the soft levels with RELEASED of them.
FIT_GUIDED = _nr.FitSettings(stiffness=FIT.stiffness[:3], iters_per_stiffness=2,
                             landmark_weight=FIT.landmark_weight,
                             min_normal_cos=FIT.min_normal_cos, max_corr_dist=FIT.max_corr_dist)
#: (6 closest-point updates per level: with the landmarks released, the surface term needs
#: more of them to pull the features into place; 2 gave 0.1-0.4 mm worse landmarks)
FIT_RELEASED = _nr.FitSettings(stiffness=FIT.stiffness[3:], iters_per_stiffness=6,
                               landmark_weight=FIT.landmark_weight,
                               min_normal_cos=FIT.min_normal_cos, max_corr_dist=FIT.max_corr_dist)
RELEASED = 0.1
#: With some points given and the others detected, detected ones this close (template mm) to a
#: given one weigh less (quadratically to 0 at it).
NEAR_GIVEN_MM = 40.0
GIVEN_IN_FOLD = 0.25
#: Fold repair: solves with the folded region left to the smoothness term.
REPAIR_ROUNDS = 6
REPAIR = _nr.FitSettings(stiffness=(1.0,), iters_per_stiffness=1,
                         landmark_weight=FIT.landmark_weight,
                         min_normal_cos=FIT.min_normal_cos, max_corr_dist=FIT.max_corr_dist)
TEXTURE_SIZE = 512  # as the bundled CS-faces
LANDMARKS3D_FORMAT = "facesketch.landmarks3d"

Progress = Callable[[str], None]


@dataclass
class WrapModel:
    """What wrapping needs from the model: the mean face (#V by 3 mm), its triangles (#F by 3,
    facing +Z), UVs (#V by 2), the 83 landmark vertices and the detector (or None)."""

    mean: np.ndarray
    triangles: np.ndarray
    uv: np.ndarray
    landmark_vertices: np.ndarray
    detector: object = None
    fs: object = None


def load_model(model=None, detector: bool = True) -> WrapModel:
    """The wrap model from a model bundle (default: as ``reconstruct`` finds it)."""
    from . import bundle as _bundle
    from . import detect as _detect
    from . import native as _native

    fs = _native.load()
    b = _bundle.ModelBundle.open(_bundle.resolve(model))
    m = fs.load_statistical_model(str(b.model_file), groups=[], vertex_pca=False,
                                  detector=detector)
    b.check_model(m)
    mean = np.asarray(m.mean_vertices, np.float64)
    tris = _nr.orient_front(mean, np.asarray(m.triangles, np.int64))
    det = _detect.Detector(statistical_model=m) if detector and m.has_detector else None
    return WrapModel(mean, tris, np.asarray(m.uv, np.float64),
                     np.asarray(m.landmark_vertices, np.int64), det, fs)


# --------------------------------------------------------------------------- mesh checks
def _components(n: int, f: np.ndarray):
    """(count, label per vertex) of the connected components of the triangles (numpy only:
    union by minimum label with pointer jumping)."""
    lab = np.arange(n)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]]])
    while True:
        a, b = lab[e[:, 0]], lab[e[:, 1]]
        if (a == b).all():
            break
        m = np.minimum(a, b)
        np.minimum.at(lab, a, m)
        np.minimum.at(lab, b, m)
        while True:
            nxt = lab[lab]
            if (nxt == lab).all():
                break
            lab = nxt
    _, label = np.unique(lab, return_inverse=True)
    return int(label.max()) + 1, label.ravel()


def _check_size(v: np.ndarray, where: str, caller: str) -> None:
    """Refuse a character whose width (x extent, mm) is implausible for a face or head:
    outside FACE_WIDTH_RANGE_MM, e.g. a model in millimetres imported into Blender as metres
    (1000 times too big), with the size and the scale that fixes it in the caller's words."""
    w = float(np.ptp(v[:, 0]))
    lo, hi = FACE_WIDTH_RANGE_MM
    if lo <= w <= hi:
        return
    k = 10.0 ** round(np.log10(TYPICAL_FACE_WIDTH_MM / max(w, 1e-30)))
    if caller == "blender":
        unit = {1e-3: "millimetres", 1e-2: "centimetres"}.get(k)
        why = f"if it was modelled in {unit}, " if unit else ""
        raise ValueError(f"{where}: the mesh is {w / 1000:.3g} m wide; a face is about "
                         f"{TYPICAL_FACE_WIDTH_MM / 1000:.2g} m: {why}scale it by {k:g} "
                         "(Object properties > Scale, or S then the factor in the viewport)")
    unit = {1e3: "metres", 1e1: "centimetres"}.get(k)
    why = f"if it was modelled in {unit}, " if unit else ""
    raise ValueError(f"{where}: the mesh is {w:.3g} mm wide; a face is about "
                     f"{TYPICAL_FACE_WIDTH_MM:.0f} mm (the file's units are read as "
                     f"millimetres): {why}scale it by {k:g}")


def prepare_mesh(mesh: _mf.CharacterMesh, where: str | None = None, caller: str = "cli"):
    """Check and clean the character (step 1 of the module doc). Returns the mesh reduced to
    its dominant part (unused vertices dropped) and what was done (dict). ``caller``: "cli"
    or "blender", whose units and words a size refusal uses."""
    where = where or mesh.path
    v = np.asarray(mesh.vertices, np.float64)
    f = np.asarray(mesh.triangles, np.int64)
    if len(f) == 0:
        raise ValueError(f"{where}: the mesh has no faces")
    if len(v) > MAX_VERTICES:
        raise ValueError(f"{where}: {len(v)} vertices, at most {MAX_VERTICES} are wrapped "
                         "(decimate the mesh)")
    if not np.isfinite(v).all():
        raise ValueError(f"{where}: vertex positions are not finite")
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    good = area > 1e-12 * max(float(np.ptp(v, axis=0).max()) ** 2, 1e-30)
    if good.sum() < 100:
        raise ValueError(f"{where}: the mesh has too few faces to be a face: "
                         f"{int(good.sum())} triangles (not counting flat ones), at least 100 "
                         "are needed")
    f, area = f[good], area[good]
    keep_f = good.copy()
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), 1)
    _, cnt = np.unique(e, axis=0, return_counts=True)
    nonmanifold = int((cnt > 2).sum())
    if nonmanifold > MAX_NONMANIFOLD_FRACTION * len(cnt):
        raise ValueError(f"{where}: a non-manifold mess: {nonmanifold} of {len(cnt)} edges are "
                         "shared by three or more triangles (duplicated or intersecting "
                         "geometry); clean it up (merge by distance, remove doubles)")
    ncomp, label = _components(len(v), f)
    comp = label[f[:, 0]]
    comp_area = np.bincount(comp, weights=area, minlength=ncomp)
    big = int(np.argmax(comp_area))
    share = comp_area[big] / comp_area.sum()
    parts = int((comp_area > 0).sum())
    if share < DOMINANT_AREA:
        raise ValueError(f"{where}: several disconnected parts ({parts}); the largest holds "
                         f"{100 * share:.0f}% of the surface, at least "
                         f"{100 * DOMINANT_AREA:.0f}% is needed to tell which is the face "
                         "(join the head into one mesh or delete the other parts)")
    sel = comp == big
    fk = f[sel]
    used = np.unique(fk)
    remap = -np.ones(len(v), np.int64)
    remap[used] = np.arange(len(used))
    cuv = mesh.corner_uv
    if cuv is not None:
        cuv = np.asarray(cuv, np.float64)[keep_f][sel]
    out = _mf.CharacterMesh(v[used], remap[fk], cuv, mesh.texture, mesh.color, mesh.path,
                            mesh.texture_path)
    _check_size(out.vertices, where, caller)
    out.triangles = _nr.orient_front(out.vertices, out.triangles)
    # orientation consistency: a manifold, consistently oriented edge appears once each way
    de = np.concatenate([out.triangles[:, [0, 1]], out.triangles[:, [1, 2]],
                         out.triangles[:, [2, 0]]])
    _, dcnt = np.unique(de, axis=0, return_counts=True)
    info = {"vertices_in": int(len(v)), "triangles_in": int(len(mesh.triangles)),
            "vertices": int(len(out.vertices)), "triangles": int(len(out.triangles)),
            "degenerate_triangles_dropped": int((~good).sum()),
            "parts": parts, "dropped_parts": parts - 1,
            "dominant_part_area_share": round(float(share), 4),
            "nonmanifold_edges": nonmanifold,
            "inconsistently_oriented_edges": int((dcnt > 1).sum()),
            "has_uv": out.corner_uv is not None, "has_texture": out.texture is not None,
            "material_color": [round(float(c), 4) for c in out.color]}
    return out, info


# --------------------------------------------------------------------------- landmarks
def _landmark_doc_3d(points: np.ndarray, observed: np.ndarray, names) -> dict:
    return {"format": LANDMARKS3D_FORMAT, "version": 1, "units": "mm",
            "frame": "the character mesh's: +Y up, the face looks toward +Z",
            "names": list(names),
            "placed": [bool(o) for o in observed],
            "points": [[round(float(c), 4) for c in p] if o else None
                       for p, o in zip(points, observed)]}


def read_landmarks(path, mesh: _mf.CharacterMesh | None = None):
    """83 landmarks on the character from a file (see the module doc): (points 83 by 3,
    observed 83 bool, kind). ValueError naming the file and the problem."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such landmark file")
    if path.stat().st_size > 4 * 1024 * 1024:
        raise ValueError(f"{path}: too large for a landmark file")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"{path}: not a JSON landmark file ({exc})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: not a landmark file (expected a JSON object)")
    if doc.get("format") == _lf.FORMAT:
        if not isinstance(doc.get("front_view"), dict) or mesh is None:
            raise ValueError(f"{path}: a 2D landmark file can only be used when it was written "
                             "by make-cs-face beside its front.png (it needs its \"front_view\"); "
                             "give 3D landmarks (facesketch.landmarks3d) instead")
        lf = _lf.parse(doc, str(path))
        fv = doc["front_view"]
        try:
            view = _lr.FrontView(int(fv["size"]), float(fv["pixels_per_mm"]),
                                 float(fv["centre_mm"][0]), float(fv["centre_mm"][1]))
        except (KeyError, TypeError, ValueError, IndexError):
            raise ValueError(f"{path}: malformed \"front_view\"") from None
        if not (view.scale > 0 and np.isfinite([view.scale, view.x0, view.y0]).all()):
            raise ValueError(f"{path}: malformed \"front_view\"")
        pts, ok = _lift(mesh, view, np.nan_to_num(lf.points))
        obs = lf.observed & ok
        return pts, obs, "2d-front"
    _lf.check_format(doc, str(path), LANDMARKS3D_FORMAT, 1, "3D landmark file")
    pts = doc.get("points")
    if not isinstance(pts, list) or len(pts) != 83:
        raise ValueError(f"{path}: expected 83 points, got "
                         f"{len(pts) if isinstance(pts, list) else 'none'}")
    out = np.zeros((83, 3))
    obs = np.zeros(83, bool)
    for i, p in enumerate(pts):
        if p is None:
            continue
        if not isinstance(p, list) or len(p) != 3 or not all(
                isinstance(c, (int, float)) and not isinstance(c, bool) for c in p) \
                or not np.isfinite(p).all():
            raise ValueError(f"{path}: point {i} must be [x, y, z] numbers or null")
        out[i] = p
        obs[i] = True
    placed = doc.get("placed")
    if isinstance(placed, list) and len(placed) == 83:
        obs &= np.asarray([bool(x) for x in placed])
    return out, obs, "3d"


def _check_landmarks(points: np.ndarray, observed: np.ndarray, where: str) -> None:
    core = observed.copy()
    core[OUTLINE] = False
    if core.sum() < 12:
        raise ValueError(f"{where}: {int(core.sum())} landmarks besides the outline are placed; "
                         "at least 12 are needed for the fit")
    p = points[observed]
    if np.linalg.matrix_rank(p - p.mean(0), tol=1e-6 * max(np.ptp(p), 1e-12)) < 2:
        raise ValueError(f"{where}: the landmarks are (nearly) all in one place or on a line")


def _lift(mesh: _mf.CharacterMesh, view: _lr.FrontView, points_px: np.ndarray,
          render: _lr.Render | None = None, surface: _nr.Surface | None = None):
    """Pixels of a front view -> points on the character's surface (83 by 3, ok 83)."""
    r = render or _lr.render_front(mesh.vertices, mesh.triangles, view)
    pts, ok = _lr.lift(r, mesh.vertices, mesh.triangles, points_px,
                       search_px=max(4, int(round(0.05 * view.size))))
    if ok.any():  # onto the exact surface (the depth buffer is per pixel)
        surf = surface or _nr.Surface(mesh.vertices, mesh.triangles, k=16, native=True)
        _, _, q, _, _ = surf.query(pts[ok])
        pts[ok] = q
    return pts, ok


def _similarity_from(model: WrapModel, pts3: np.ndarray, ok: np.ndarray):
    lm = model.mean[model.landmark_vertices]
    w = np.where(np.arange(83) >= OUTLINE.start, OUTLINE_WEIGHT, 1.0)
    return _nr.umeyama(lm[ok], pts3[ok], w[ok])


def _shape_residual(model: WrapModel, pts3: np.ndarray, ok: np.ndarray, sim) -> float:
    """How far (mean, over the eye distance) the eye, nose and mouth points ``pts3`` (83 by 3,
    ``ok`` 83) are from the mean face's placed on them by ``sim``."""
    s, rot, t = sim
    lm = model.mean[model.landmark_vertices]
    inner = ok.copy()
    inner[OUTLINE] = False
    inner[BROWS] = False
    if inner.sum() < 6:
        return np.inf
    iod = np.linalg.norm(lm[0:8].mean(0) - lm[8:16].mean(0))
    d = np.linalg.norm(lm[inner] * s @ rot.T + t - pts3[inner], axis=1)
    return float(d.mean() / max(s * iod, 1e-9))


def _face_view(model: WrapModel, sim) -> _lr.FrontView:
    """A view framing the mean face placed by ``sim`` like the training sketches frame faces."""
    s, rot, t = sim
    tmpl = model.mean * s @ rot.T + t
    width = float(np.ptp(tmpl[model.landmark_vertices[OUTLINE], 0]))
    centre = tmpl.min(0) * 0.5 + tmpl.max(0) * 0.5
    scale = FACE_WIDTH_FRACTION * RENDER_SIZE / max(width, 1e-9)
    return _lr.FrontView(RENDER_SIZE, scale, float(centre[0]), float(centre[1]))


def _nose_candidates(p: np.ndarray) -> list:
    """Where the nose tip may be (vertex positions, best first): the most forward point, and
    the most prominent point of the midline (ahead of its surroundings 8-16% of the head's
    width away: a nose is a narrow bump, a bulging forehead or a cartoon's big cranium is a
    broad one) when it is elsewhere."""
    out = [p[np.argmax(p[:, 2])]]
    w = float(np.ptp(p[:, 0]))
    cx = 0.5 * (p[:, 0].min() + p[:, 0].max())
    front = p[:, 2] > np.percentile(p[:, 2], 50)
    mid = np.flatnonzero(front & (np.abs(p[:, 0] - cx) < 0.03 * w))
    if len(mid) == 0:
        return out
    mid = mid[:: max(1, len(mid) // 1500)]
    sub = p[front][:: max(1, int(front.sum()) // 4000)]
    best, best_prom = None, -np.inf
    for a in range(0, len(mid), 256):
        q = p[mid[a:a + 256]]
        d = np.linalg.norm(q[:, None, :2] - sub[None, :, :2], axis=-1)
        ring = (d > 0.08 * w) & (d < 0.16 * w)
        z = np.where(ring, sub[None, :, 2], np.nan)
        cnt = ring.sum(1)
        with np.errstate(invalid="ignore"):
            prom = q[:, 2] - np.nanmean(np.where(cnt[:, None] > 0, z, 0.0), axis=1)
        prom = np.where(cnt > 8, prom, -np.inf)
        k = int(np.argmax(prom))
        if prom[k] > best_prom:
            best, best_prom = q[k], prom[k]
    h = float(np.ptp(p[:, 1]))
    if best is not None and np.linalg.norm(best - out[0]) > 0.05 * h:
        out.append(best)
    return out


def _geometric_guesses(model: WrapModel, v: np.ndarray) -> list:
    """First placements of the mean face on the character from its shape alone, one per nose
    candidate (:func:`_nose_candidates`); the size is the width of the head's front half at the
    nose tip's height against the mean face's. Returns similarities (s, R = I, t)."""
    def width_at(p, tip):
        h = np.ptp(p[:, 1])
        band = np.abs(p[:, 1] - tip[1]) < 0.04 * h
        wb = np.ptp(p[band, 0]) if band.sum() > 2 else np.ptp(p[:, 0])
        front = band & (p[:, 2] > tip[2] - 0.45 * wb)
        return np.ptp(p[front, 0]) if front.sum() > 2 else wb

    tip_m = model.mean[np.argmax(model.mean[:, 2])]
    w_m = width_at(model.mean, tip_m)
    out = []
    for tip_c in _nose_candidates(v):
        s = float(width_at(v, tip_c) / max(w_m, 1e-9))
        out.append((s, np.eye(3), tip_c - s * tip_m))
    return out


def _keep_near(model: WrapModel, sim, v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """The triangles (#F bool) of the character near the face region of the mean face placed
    by ``sim``: all three corners within 15% of the face width of it, and not beyond its
    border."""
    s, rot, t = sim
    tmpl = model.mean * s @ rot.T + t
    surf = _nr.Surface(tmpl, model.triangles, k=8, native=True)
    width = float(np.ptp(tmpl[model.landmark_vertices[OUTLINE], 0]))
    _, _, _, d, boundary = surf.query(v)
    near = (d < 0.15 * width) & (~boundary | (d < 0.02 * width))
    return near[f].all(1)


#: How to help a fit that folds, by caller.
FOLD_HINT = {"cli": "check the landmarks there (--landmarks) or smooth the mesh",
             "blender": "move the landmark empties there (Place CS-Face Landmarks) or smooth "
                        "the mesh"}
#: How to help a refused detection, by caller: the CLI's frame and option, Blender's view.
ORIENTATION_HINT = {
    "cli": "is the face toward +Z and +Y up? else place the landmarks: --landmarks FILE",
    "blender": "face the mesh toward \u2212Y (Blender's front view) with Z up, or place the 83 "
               "landmark empties yourself"}


def detect_landmarks(model: WrapModel, mesh: _mf.CharacterMesh, progress: Progress | None = None,
                     where: str = "<mesh>", caller: str = "cli"):
    """83 landmarks on the character from its front drawing (step 2 of the module doc):
    (points 83 by 3, observed 83, info dict with the detection, the render and its view).
    ``caller``: "cli" or "blender", whose wording a refusal's hint uses (ORIENTATION_HINT)."""
    hint = ORIENTATION_HINT[caller]
    if model.detector is None:
        raise ValueError(f"{where}: the model has no landmark detector; give the landmarks with "
                         "--landmarks (or rebuild the model with Blender available)")
    say = progress or (lambda m: None)
    v, f = mesh.vertices, mesh.triangles
    surface = _nr.Surface(v, f, k=16, native=True)
    best = None
    # the geometric guesses at a few sizes: the detector's search range is limited
    tip = model.mean[np.argmax(model.mean[:, 2])]
    # interleaved (every nose candidate at size 1 first), so an early stop has tried each
    guesses = _geometric_guesses(model, v)
    starts = [(g[0] * k, g[1], g[2] + (1.0 - k) * g[0] * tip)
              for k in START_SCALES for g in guesses]
    passes = PASSES
    shaky = None  # the most confident pass not shaped like a face
    good = []
    for j, sim in enumerate(starts):
        for k in range(passes):
            view = _face_view(model, sim)
            r = _lr.render_front(v, f, view, mesh.corner_uv, mesh.texture,
                                 keep=_keep_near(model, sim, v, f))
            s, rot, t = sim
            init = view.to_pixels(model.mean[model.landmark_vertices] * s @ rot.T + t)
            doc = model.detector.detect_pixels(r.image, "front.png", initial=init)
            conf = float(doc["detection"]["confidence"])
            pts, ok = _lift(mesh, view, np.asarray(doc["points"], float), r, surface)
            say(f"  landmarks: start {j + 1}/{len(starts)}, pass {k + 1}/{passes}, detector "
                f"confidence {conf:.2f}")
            if ok.sum() < 12:
                break
            sim_k = _similarity_from(model, pts, ok)
            res = _shape_residual(model, pts, ok, sim_k)
            # the most confident pass whose points, in 3D, are shaped like a face
            if res <= MAX_SHAPE_RESIDUAL and conf >= MIN_CONFIDENCE:
                good.append((pts, ok))
            if res <= MAX_SHAPE_RESIDUAL and (best is None or conf > best[0]):
                best = (conf, doc, r, view, pts, ok)
            elif best is None and (shaky is None or conf > shaky[0]):
                shaky = (conf, res)
            if k + 1 < passes:
                sim = sim_k
        if len(good) >= ENOUGH_PASSES:  # enough consistent confident passes: stop early
            break
    if best is None:
        if shaky is None:
            raise ValueError(f"{where}: no frontal face found (the detected points miss the "
                             f"mesh; {hint})")
        raise ValueError(f"{where}: no frontal face found (the detected points are not shaped "
                         f"like a face: {shaky[1]:.2f} of the eye distance off the mean face's "
                         f"on average, at most {MAX_SHAPE_RESIDUAL}; {hint})")
    conf, doc, r, view, pts, ok = best
    single = None
    if len(good) >= CONSENSUS:  # the median of the passes that count, each point
        many = np.stack([g[0] for g in good])
        seen = np.stack([g[1] for g in good])
        placed = seen.sum(0) * 2 > len(good)  # by most of them
        med = np.zeros((83, 3))
        for i in np.flatnonzero(placed):
            med[i] = np.median(many[seen[:, i], i], axis=0)
        single = (pts.copy(), ok.copy())
        pts = np.where(placed[:, None], med, pts)
        ok = ok & placed
        if ok.any():
            _, _, q, _, _ = surface.query(pts[ok])
            pts[ok] = q
        # the landmark file (front_landmarks.json) holds the points used, in the best view
        px2 = np.asarray(doc["points"], float)
        px2[ok] = view.to_pixels(pts[ok])
        single_px = np.asarray(doc["points"], float)
        doc["points"] = [[round(float(x), 3), round(float(y), 3)] for x, y in px2]
    # only points the drawing supports (ink within INK_SUPPORT_PX): brows and lip borders a
    # mesh has no geometry for are left to the surface term of the fit
    px = np.asarray(doc["points"], float)
    ink = r.image < 0.5
    near = np.zeros_like(ink)
    rad = INK_SUPPORT_PX
    for dy in range(-rad, rad + 1):
        for dx in range(-rad, rad + 1):
            near |= np.roll(np.roll(ink, dy, 0), dx, 1)
    def usable(px, ok):
        ix = np.clip(px.astype(np.int64), 0, view.size - 1)
        ok = ok & near[ix[:, 1], ix[:, 0]]
        if mesh.texture is None or mesh.corner_uv is None:  # brows are painted, not modelled
            ok[BROWS] = False
        ok[OUTLINE] = False  # the drawing's outline is the mask's border: the surface fits it
        return ok

    lifted = ok.copy()
    ok = usable(px, ok)
    if single is not None:
        single = (single[0], usable(single_px, single[1]))
    if conf < MIN_CONFIDENCE:
        raise ValueError(f"{where}: no frontal face found (landmark detector confidence "
                         f"{conf:.2f} < {MIN_CONFIDENCE} on the front drawing; {hint})")
    if ok.sum() < 12:  # as _check_landmarks would refuse the fit later
        raise ValueError(f"{where}: no frontal face found (only {int(ok.sum())} of the 83 "
                         f"landmarks are on the drawing's features, at least 12 are needed; "
                         f"{hint})")
    # every one of the 83 on the surface, for the add-on's empties: the unsure ones (not used
    # by the fit) where the detector put them, or where the mean face placed on the sure ones
    # has them when the drawing had nothing under them
    everywhere = pts.copy()
    miss = ~lifted
    if miss.any():
        s_, rot_, t_ = _similarity_from(model, pts, ok)
        everywhere[miss] = model.mean[model.landmark_vertices[miss]] * s_ @ rot_.T + t_
        _, _, q, _, _ = surface.query(everywhere[miss])
        everywhere[miss] = q
    doc["front_view"] = view.to_json()
    return pts, ok, {"detection": doc, "render": r, "single": single, "all_points": everywhere}


# --------------------------------------------------------------------------- fit
@dataclass
class Fit:
    """A wrap: ``vertices`` (#V by 3, model frame), ``character_vertices`` (#V by 3, the
    character's frame: ``s R x + t``), the similarity and the report."""

    vertices: np.ndarray
    character_vertices: np.ndarray
    scale: float
    rotation: np.ndarray
    translation: np.ndarray
    report: dict = field(default_factory=dict)
    surface: object = None  # the character's Surface in the model frame
    mesh: object = None     # the character in the model frame


def _stats(d: np.ndarray) -> dict:
    if len(d) == 0:
        return {"n": 0}
    return {"n": int(len(d)), "mean": round(float(d.mean()), 4),
            "p95": round(float(np.percentile(d, 95)), 4), "max": round(float(d.max()), 4)}


def fit_template(model: WrapModel, mesh: _mf.CharacterMesh, landmarks: np.ndarray,
                 observed: np.ndarray, progress: Progress | None = None,
                 where: str = "<mesh>", weight=1.0, caller: str = "cli") -> Fit:
    """Steps 3-5 of the module doc; ``weight`` scales the landmark term (detected landmarks,
    a few mm off, take ``DETECTED_WEIGHT``): one number, or 83 (one per landmark: given
    points 1, detected ones ``DETECTED_WEIGHT``, e.g. the artist moved some empties only).
    Points weighing 1 pull at every level; lighter ones guide the stiff levels and are then
    released (``RELEASED``). Raises ValueError when the fit folds."""
    say = progress or (lambda m: None)
    lm_v_all = model.landmark_vertices
    obs = np.asarray(observed, bool)
    _check_landmarks(landmarks, obs, where)
    w_all = np.ones(83)
    lm_v, lm_c, lm_w = lm_v_all[obs], np.asarray(landmarks, np.float64)[obs], w_all[obs]
    x0 = model.mean
    weight = np.broadcast_to(np.asarray(weight, np.float64), (83,))[obs]
    full = weight >= 1.0  # given: pulls at every level
    mixed = full.any() and not full.all()
    # the similarity weighs the points as the fit does (given ones over detected ones)
    s, rot, t = _nr.umeyama(x0[lm_v], lm_c, lm_w * weight if mixed else lm_w)
    if not (np.isfinite(s) and s > 0):
        raise ValueError(f"{where}: the landmarks give no usable similarity")
    # the character in the model frame
    cv = (mesh.vertices - t) @ rot / s
    lm_m = (lm_c - t) @ rot / s
    sim_res = np.linalg.norm((x0[lm_v] * s) @ rot.T + t - lm_c, axis=1)
    surf = _nr.Surface(cv, mesh.triangles, native=True)
    lap, _, _ = _nr.laplacian(len(x0), model.triangles)
    lm_w = lm_w * weight
    def report_progress(i, n):
        if i in (1, n // 2, n):
            say(f"  fit: solve {i}/{n}")

    released = RELEASED
    if mixed:
        # some points given (edited), the others detected: near an edited point the artist's
        # point governs, so detected ones within NEAR_GIVEN_MM of one (on the mean face) fade
        d = np.linalg.norm(x0[lm_v][:, None] - x0[lm_v[full]][None], axis=2).min(1)
        lm_w = np.where(full, lm_w, lm_w * np.clip(d / NEAR_GIVEN_MM, 0.0, 1.0) ** 2)
    if full.all():
        x = _nr.nonrigid_fit(x0, model.triangles, surf, lm_v, lm_m, lm_w, lap, FIT,
                             progress=report_progress)
    else:  # detected landmarks guide the stiff levels only; the surface finishes the fit
        x = _nr.nonrigid_fit(x0, model.triangles, surf, lm_v, lm_m, lm_w, lap, FIT_GUIDED,
                             progress=report_progress)
        # with some points given (edited), the detected ones are let go entirely in the soft
        # levels: where they disagree with the edited ones, the artist's points win
        released = RELEASED if not full.any() else 0.0
        x = _nr.nonrigid_fit(x0, model.triangles, surf, lm_v, lm_m,
                             np.where(full, lm_w, lm_w * released), lap,
                             FIT_RELEASED, progress=report_progress, start=x)
    # folds: triangles turned over or collapsed; their vertices (and a ring around them) lose
    # the closest-point term and follow their neighbours (REPAIR_ROUNDS solves at the last
    # stiffness), what still folds refuses the fit
    f = model.triangles
    n0 = _nr.tri_normals(x0, f)
    a0 = _areas(x0, f)
    adj = (abs(lap) > 0).astype(np.float64)
    repaired = 0
    mark = np.zeros(len(x0), bool)
    for k in range(REPAIR_ROUNDS + 1):
        flipped = (n0 * _nr.tri_normals(x, f)).sum(1) < 0
        degenerate = _areas(x, f) < DEGENERATE_AREA * a0
        bad = flipped | degenerate
        say(f"  fit: {int(bad.sum())} folded triangles" + (" after repair" if k else ""))
        if not bad.any() or k == REPAIR_ROUNDS:
            break
        mark[f[bad].ravel()] = True  # grows: what was released stays released
        for _ring in range(2):
            mark = (adj @ mark.astype(np.float64)) > 0
        repaired = max(repaired, int(bad.sum()))
        # detected landmarks in the released region are released too (they caused the fold)
        # (given ones are softened there: GIVEN_IN_FOLD)
        w_rep = np.where(full, np.where(mark[lm_v], lm_w * GIVEN_IN_FOLD, lm_w),
                         np.where(mark[lm_v], 0.0, lm_w * released))
        x = _nr.nonrigid_fit(x0, f, surf, lm_v, lm_m, w_rep, lap, REPAIR, start=x, exclude=mark)
    # distances (character units)
    tri, _, _, d_tc, boundary = surf.query(x)
    vn = _nr.vertex_normals(x, model.triangles)
    covered = (~boundary) & ((vn * surf.normals[tri]).sum(1) > FIT.min_normal_cos)
    tsurf = _nr.Surface(x, model.triangles, native=True)
    _, _, _, d_ct, tb = tsurf.query(cv)
    res = np.linalg.norm(x[lm_v] - lm_m, axis=1) * s
    names = _landmark_names()
    region = [n.rsplit("_", 1)[0] for n in names]
    by_region = {}
    for reg in dict.fromkeys(region):
        idx = [k for k, i in enumerate(np.flatnonzero(obs)) if region[i] == reg]
        if idx:
            by_region[reg] = round(float(res[idx].max()), 4)
    report = {
        "similarity": {"scale": round(float(s), 6), "rotation": [[round(float(c), 8) for c in r]
                                                                 for r in rot],
                       "translation_mm": [round(float(c), 5) for c in t],
                       "note": "character = scale * rotation @ face.obj + translation"},
        "landmarks_used": int(obs.sum()),
        "landmark_residual_similarity_mm": _stats(sim_res),
        "landmark_residual_mm": _stats(res),
        "landmark_residual_max_by_region_mm": by_region,
        "landmark_residual_per_point_mm": [round(float(r), 3) for r in res],
        "surface_distance_template_to_character_mm": {
            "all": _stats(d_tc * s), "covered": _stats(d_tc[covered] * s),
            "covered_share": round(float(covered.mean()), 4)},
        "surface_distance_character_to_template_mm": {
            "inside_face": _stats(d_ct[~tb] * s),
            "note": "character vertices whose closest template point is not on the "
                    "template's border"},
        "folded_triangles": int(flipped.sum()),
        "folds_repaired": repaired,
        "degenerate_triangles": int((degenerate & ~flipped).sum()),
        "fit_displacement_rms_mm": round(float(np.sqrt(((x - x0) ** 2).sum(1).mean()) * s), 4),
    }
    if bad.any():
        where_bad = x[f[bad]].mean(1)
        near = model.landmark_vertices[np.argmin(
            np.linalg.norm(x[model.landmark_vertices][None] - where_bad[:, None], axis=2), axis=1)]
        lm_names = sorted({names[int(np.flatnonzero(model.landmark_vertices == k)[0])]
                           for k in near})[:4]
        raise ValueError(f"{where}: the wrap folds: {int(flipped.sum())} template triangles turn "
                         f"over and {int((degenerate & ~flipped).sum())} collapse (near "
                         f"{', '.join(lm_names)}); {FOLD_HINT[caller]}")
    mesh_m = _mf.CharacterMesh(cv, mesh.triangles, mesh.corner_uv, mesh.texture, mesh.color,
                               mesh.path, mesh.texture_path)
    return Fit(x, (x * s) @ rot.T + t, float(s), rot, t, report, surf, mesh_m)


def _areas(p: np.ndarray, f: np.ndarray) -> np.ndarray:
    return 0.5 * np.linalg.norm(np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]]), axis=1)


def _landmark_names() -> list[str]:
    from . import landmarks83 as _l83
    from .paths import project_data_dir

    try:
        return [e["name"] for e in _l83.load_landmarks83_json(
            project_data_dir() / "landmarks83.json")]
    except (OSError, ValueError):
        return [f"{r}_{i}" for r, n in _l83.REGIONS for i in range(n)]


# --------------------------------------------------------------------------- texture
def _bilinear(img: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Sample an H by W by 3 image at UVs (N by 2, v up, wrapped) bilinearly."""
    h, w = img.shape[:2]
    x = (uv[:, 0] % 1.0) * w - 0.5
    y = (1.0 - uv[:, 1] % 1.0) * h - 0.5
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    x0c, x1c = np.clip(x0, 0, w - 1), np.clip(x0 + 1, 0, w - 1)
    y0c, y1c = np.clip(y0, 0, h - 1), np.clip(y0 + 1, 0, h - 1)
    return ((img[y0c, x0c] * (1 - fx) + img[y0c, x1c] * fx) * (1 - fy)
            + (img[y1c, x0c] * (1 - fx) + img[y1c, x1c] * fx) * fy)


def _fill(img: np.ndarray, known: np.ndarray, axis: int = 1) -> np.ndarray:
    """Unknown texels take the nearest known one along ``axis`` (rows: 1); lines without any
    known texel are left as they are."""
    if axis == 0:
        return np.swapaxes(_fill(np.swapaxes(img, 0, 1), np.swapaxes(known, 0, 1), 1), 0, 1)
    h, w = known.shape
    known = np.broadcast_to(known, (h, w))
    idx = np.where(known, np.arange(w)[None, :], -1)
    left = np.maximum.accumulate(idx, axis=1)
    ridx = np.where(known, np.arange(w)[None, :], w)
    right = np.minimum.accumulate(ridx[:, ::-1], axis=1)[:, ::-1]
    col = np.arange(w)[None, :]
    use_left = (left >= 0) & ((right >= w) | (col - left <= right - col))
    src = np.where(use_left, left, np.where(right < w, right, col))
    return img[np.arange(h)[:, None], src]


def transfer_texture(model: WrapModel, fit: Fit,
                     size: int = TEXTURE_SIZE) -> tuple[np.ndarray, dict]:
    """The character's colour in the template's UV layout (size by size by 3, float32), step 6
    of the module doc, and what was done."""
    mesh = fit.mesh
    raster = model.fs.UvRaster(np.ascontiguousarray(model.uv),
                               np.ascontiguousarray(model.triangles, np.int32), size, size, 4)
    tri = np.asarray(raster.triangle)
    bary = np.asarray(raster.barycentric, np.float64)
    cov = tri >= 0
    ti = tri[cov]
    p = np.einsum("nj,njc->nc", bary[cov], fit.vertices[model.triangles[ti]])
    color = np.asarray(mesh.color, np.float32)
    if mesh.texture is not None and mesh.corner_uv is not None:
        surf = _nr.Surface(mesh.vertices, mesh.triangles, k=8, native=True)
        ctri, cb, _, _, _ = surf.query(p)
        uv = np.einsum("nj,njc->nc", cb, mesh.corner_uv[ctri])
        vals = _bilinear(np.asarray(mesh.texture, np.float32), uv)
        source = "texture"
    else:
        vals = np.broadcast_to(color, (len(p), 3))
        source = "material colour"
    out = np.zeros((size, size, 3), np.float32)
    out[cov] = vals
    if (~cov).any():  # outside the layout: the nearest covered texel along the row, else column
        out = _fill(_fill(out, cov), cov.any(1, keepdims=True) | cov, axis=0)
    return np.clip(out, 0.0, 1.0), {"source": source, "size": size,
                                    "texture": mesh.texture_path}


# --------------------------------------------------------------------------- all of it
@dataclass
class CsFaceWrap:
    fit: Fit
    texture: np.ndarray
    report: dict
    files: dict


def wrap_mesh(mesh: _mf.CharacterMesh, model: WrapModel, landmarks=None,
              texture_size: int = TEXTURE_SIZE, progress: Progress | None = None,
              where: str | None = None, detected=False,
              caller: str = "cli") -> CsFaceWrap:
    """Wrap an already read mesh. ``landmarks``: None (detect), a path (:func:`read_landmarks`)
    or (points 83 by 3, observed 83) in the mesh's frame. ``detected``: True when they are
    :func:`detect_landmarks`' points, unedited, and weigh as such; or 83 bools, per point (the
    add-on's empties: the ones the artist did not move stay detected, only the moved ones are
    given and pull at full weight). Returns the fit, the
    texture, the report and the output files (name -> text, bytes) for
    :func:`facesketch.core.safeio.write_dir`."""
    from . import obj as _obj
    from . import png as _png
    from . import native as _native

    where = where or mesh.path
    say = progress or (lambda m: None)
    if isinstance(texture_size, bool) or not isinstance(texture_size, int) \
            or not 16 <= texture_size <= 4096:
        raise ValueError(f"texture size must be an integer 16..4096, got {texture_size!r}")
    t0 = time.perf_counter()
    timings = {}
    mesh, mesh_info = prepare_mesh(mesh, where, caller)
    timings["prepare"] = time.perf_counter() - t0
    say(f"  mesh: {mesh_info['vertices']} vertices, {mesh_info['triangles']} triangles, "
        f"{mesh_info['dropped_parts']} small parts dropped")
    t1 = time.perf_counter()
    files: dict = {}
    det_info = None
    if landmarks is None:
        pts, obs, info = detect_landmarks(model, mesh, say, where, caller)
        kind = "detected"
        det_info = info["detection"]
        files["front.png"] = _png.encode_png(info["render"].image[..., None], native=_native.load())
        doc = dict(det_info)
        doc["image"] = dict(doc["image"], path="front.png")
        # the points the fit used; the others (brows, outline, points without ink) are null
        doc["points"] = [p if o else None for p, o in zip(doc["points"], obs)]
        files["front_landmarks.json"] = _lf.dumps(doc)
    elif isinstance(landmarks, (str, Path)):
        pts, obs, kind = read_landmarks(landmarks, mesh)
        kind = f"file ({kind})"
    else:
        pts, obs = (np.asarray(a) for a in landmarks)
        pts = pts.astype(np.float64).reshape(83, 3)
        obs = obs.astype(bool).reshape(83)
        det = np.broadcast_to(np.asarray(detected, bool), (83,))
        n_given = int((obs & ~det).sum())
        kind = ("detected" if n_given == 0 else "given" if not (obs & det).any()
                else f"given ({n_given} edited) + detected")
    timings["landmarks"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    # detected points, also when given back as a wrap's 2D file, weigh less than 3D ones
    if kind in ("detected", "file (2d-front)"):
        weight = DETECTED_WEIGHT
    elif kind.startswith("given ("):
        weight = np.where(det, DETECTED_WEIGHT, 1.0)
    else:
        weight = 1.0
    try:
        fit = fit_template(model, mesh, pts, obs, say, where, weight, caller)
    except ValueError:
        if det_info is None or info.get("single") is None:
            raise
        # the consensus of the passes folds the fit: the most confident pass alone
        say("  fit: folds with the consensus of the detection passes; the most confident pass")
        pts, obs = info["single"]
        fit = fit_template(model, mesh, pts, obs, say, where, weight, caller)
    timings["fit"] = time.perf_counter() - t1
    sd = fit.report["surface_distance_template_to_character_mm"]["covered"]
    say(f"  fit: landmark residual mean {fit.report['landmark_residual_mm']['mean']:.2f} mm, "
        f"surface distance p95 {sd.get('p95', 0):.2f} mm")
    t1 = time.perf_counter()
    tex, tex_info = transfer_texture(model, fit, texture_size)
    timings["texture"] = time.perf_counter() - t1
    say(f"  texture: {tex_info['source']}, {texture_size} px")
    t1 = time.perf_counter()
    names = _landmark_names()
    files["face.obj"] = _obj.obj_text(fit.vertices, model.triangles, model.uv, "face.mtl",
                                      where="face.obj")
    files["face.mtl"] = _obj.mtl_text("texture.png")
    files["texture.png"] = _png.encode_png(tex, native=_native.load())
    files["landmarks3d.json"] = json.dumps(_landmark_doc_3d(pts, obs, names), indent=1) + "\n"
    timings["encode"] = time.perf_counter() - t1
    timings["total"] = time.perf_counter() - t0
    report = {"format": "facesketch.cs_face_fit", "version": 1, "mesh": str(where),
              "mesh_check": mesh_info, "landmarks": {"source": kind}, **fit.report,
              "texture": tex_info,
              "timings_ms": {k: round(v * 1e3, 1) for k, v in timings.items()}}
    if det_info is not None:
        report["landmarks"]["detection"] = {
            k: det_info["detection"][k] for k in ("confidence", "low_confidence")}
        report["landmarks"]["front_view"] = det_info["front_view"]
    files["fit.json"] = json.dumps(report, indent=1) + "\n"
    return CsFaceWrap(fit, tex, report, files)


def make_cs_face(mesh_path, out, landmarks=None, model=None, texture_size: int = TEXTURE_SIZE,
                 progress: Progress | None = None, wrap_model: WrapModel | None = None) -> dict:
    """Read ``mesh_path``, wrap it and write the CS-face into the folder ``out`` (all files or
    none). Returns the fit report."""
    from . import safeio

    say = progress or (lambda m: None)
    say(f"make-cs-face: reading {mesh_path}")
    mesh = _mf.load_mesh(mesh_path)
    wm = wrap_model or load_model(model, detector=landmarks is None)
    w = wrap_mesh(mesh, wm, landmarks, texture_size, say, str(mesh_path))
    inputs = [mesh_path] + ([landmarks] if isinstance(landmarks, (str, Path)) else [])
    safeio.write_dir(out, w.files, inputs=inputs)
    say(f"make-cs-face: wrote {Path(out) / 'face.obj'}")
    return w.report


def cli(args) -> int:
    """``tools/facesketch make-cs-face`` (INTERFACE.md): progress on stderr, ValueError -> the
    command line's one-line message and exit status 2."""
    import sys

    say = None if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    r = make_cs_face(args.mesh, args.out, args.landmarks, args.model, args.texture_size, say)
    if not args.quiet:
        lr = r["landmark_residual_mm"]
        sd = r["surface_distance_template_to_character_mm"]["covered"]
        print(f"{Path(args.out) / 'face.obj'}: landmark residual mean {lr['mean']:.2f} mm "
              f"(max {lr['max']:.2f}), surface distance mean {sd.get('mean', 0):.2f} mm "
              f"(p95 {sd.get('p95', 0):.2f}), {r['timings_ms']['total'] / 1e3:.1f} s",
              file=sys.stderr)
    return 0
