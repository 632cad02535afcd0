"""ICT-FaceKit's 57 expression blendshapes as the model bundle's expression table (model
building, numpy + scipy): :func:`build_expression_table`. The method (steps 1-5: the face
through the ICT registration, the lid contact, the head, the parts, the symmetry) is
:mod:`facesketch.core.expressions`' module doc; the table's format, its reading and
:func:`~facesketch.core.expressions.for_face` (the run time, numpy only) are there. Not shipped in
the Blender extension."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core.expressions import (EYE_REGIONS, HM08_BODY_VERTICES, N_EXPRESSIONS, ExpressionTable,
                                LidOperator, mirror_name)

# Build parameters (see the module doc).
LOWER_LID_SHARE = 0.2
LID_RADIUS_MM = 10.0
HEAD_FADE_START_MM = 30.0
HEAD_RADIUS_MM = 60.0
HELPER_NEIGHBOURS = 4

#: ICT vertex ranges (ICT-FaceKit README): face + head/neck skin, scleras, teeth.
ICT_SKIN_POLYGONS = 13226
ICT_SKIN_VERTICES = 13294
ICT_SCLERA = {"l": (21451, 22221), "r": (23021, 23791)}
ICT_TEETH_UPPER = (17039, 19247)
ICT_TEETH_LOWER = (19247, 21451)


def _ict_expressions(data_dir):
    from ..core.paths import data_dir as _dd

    root = Path(_dd(data_dir)) / "ict_facekit"
    names_path, deltas_path = root / "expression_names.json", root / "expression_deltas_f32.npy"
    for p in (names_path, deltas_path):
        if not p.is_file():
            raise FileNotFoundError(f"{p}: ICT-FaceKit expression data not found")
    names = json.loads(names_path.read_text())["order"]
    deltas = np.load(deltas_path, mmap_mode="r")
    if deltas.shape[0] != len(names) or deltas.shape[2] != 3 or len(names) != N_EXPRESSIONS:
        raise ValueError(f"{deltas_path}: shape {deltas.shape} does not match {names_path}")
    return [str(n) for n in names], deltas


def _vertex_groups(data_dir) -> dict:
    from ..core.paths import data_dir as _dd

    path = Path(_dd(data_dir)) / "makehuman" / "mesh_metadata" / "basemesh_vertex_groups.json"
    raw = json.loads(path.read_text())
    return {k: np.concatenate([np.arange(a, b + 1) for a, b in v]).astype(np.int64)
            for k, v in raw.items()}


def _edge_graph(n, tris, x):
    import scipy.sparse as sp

    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    e = np.unique(np.sort(e, 1), axis=0)
    ln = np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1)
    g = sp.coo_matrix((ln, (e[:, 0], e[:, 1])), shape=(n, n))
    return (g + g.T).tocsr(), e


def _harmonic(lap, known_idx, known_val, unknown_idx):
    """Solve L_UU u = -L_UK k (values [K, C]) for the unknown rows."""
    from scipy.sparse.linalg import splu
    import scipy.sparse as sp

    if len(unknown_idx) == 0:
        return np.zeros((0,) + known_val.shape[1:])
    l_uu = lap[unknown_idx][:, unknown_idx] + sp.identity(len(unknown_idx)) * 1e-9
    rhs = -(lap[unknown_idx][:, known_idx] @ known_val)
    return splu(l_uu.tocsc()).solve(np.asarray(rhs))


def _laplacian_from_graph(g):
    import scipy.sparse as sp

    adj = (g > 0).astype(np.float64)
    deg = np.asarray(adj.sum(1)).ravel()
    return (sp.diags(deg) - adj).tocsr()


def _smoothstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _lid_operator(template, eye_landmarks: list[int], lap, graph):
    """The lid-contact operator of one eye in template vertex indices (see LidOperator)."""
    from scipy.sparse.csgraph import dijkstra

    x = np.asarray(template.vertices, np.float64)
    # margin: shortest edge paths between consecutive lid landmarks, closed
    path = []
    for a, b in zip(eye_landmarks, eye_landmarks[1:] + eye_landmarks[:1]):
        _, pred = dijkstra(graph, indices=a, return_predecessors=True)
        seg, v = [b], b
        while v != a:
            v = int(pred[v])
            if v < 0:
                raise ValueError("lid landmarks are not connected")
            seg.append(v)
        path.extend(seg[::-1][:-1])
    if len(set(path)) != len(path):
        raise ValueError("lid margin path is not a simple loop")
    i4 = path.index(eye_landmarks[4])
    upper = path[:i4 + 1]  # outer corner -> inner corner over the upper lid
    lower = path[i4:] + path[:1]  # inner corner -> outer corner over the lower lid
    lower = lower[::-1]  # outer -> inner

    def fractions(chain):
        d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(x[chain], axis=0), axis=1))])
        return d / d[-1]

    fu, fl = fractions(upper), fractions(lower)

    def partner_on(chain, fr, t):
        j = int(np.clip(np.searchsorted(fr, t, side="right") - 1, 0, len(chain) - 2))
        w = (t - fr[j]) / max(fr[j + 1] - fr[j], 1e-12)
        return (chain[j], chain[j + 1]), 1.0 - float(np.clip(w, 0.0, 1.0))

    margin, partner, pw, share = [], [], [], []
    for chain, fr, other, ofr, s in ((upper, fu, lower, fl, 1.0 - LOWER_LID_SHARE),
                                     (lower, fl, upper, fu, LOWER_LID_SHARE)):
        for v, t in zip(chain, fr):
            if v in margin:
                continue  # the corners: on both chains, gap 0
            (a, b), w = partner_on(other, ofr, t)
            margin.append(v)
            partner.append((a, b))
            pw.append(w)
            share.append(s)
    margin = np.asarray(margin, np.int64)
    dist = dijkstra(graph, indices=margin, min_only=True)
    rows = np.flatnonzero(dist <= LID_RADIUS_MM)
    unknown = np.setdiff1d(rows, margin)
    zero = np.flatnonzero((dist > LID_RADIUS_MM) & (dist <= LID_RADIUS_MM + 10.0))
    known = np.concatenate([margin, zero])
    kv = np.zeros((len(known), len(margin)))
    kv[np.arange(len(margin)), np.arange(len(margin))] = 1.0
    ext_u = _harmonic(lap, known, kv, unknown)
    ext = np.zeros((len(x), len(margin)))
    ext[margin, np.arange(len(margin))] = 1.0
    ext[unknown] = ext_u
    rows = np.concatenate([margin, unknown])
    return LidOperator(rows=rows, margin=margin, partner=np.asarray(partner, np.int64),
                       partner_w=np.asarray(pw, np.float64), share=np.asarray(share, np.float64),
                       ext=ext[rows])


def _fit_affine(points: np.ndarray, deltas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares affine fields d(p) = A p + b for deltas [K, N, 3] at points [N, 3]:
    returns A [K, 3, 3], b [K, 3]."""
    h = np.concatenate([points, np.ones((len(points), 1))], 1)
    sol, *_ = np.linalg.lstsq(h, deltas.transpose(1, 0, 2).reshape(len(points), -1), rcond=None)
    sol = sol.reshape(4, len(deltas), 3).transpose(1, 0, 2)  # K, 4, 3
    return sol[:, :3].transpose(0, 2, 1), sol[:, 3]


def _sphere_centre(p: np.ndarray) -> np.ndarray:
    a = np.concatenate([2.0 * p, np.ones((len(p), 1))], 1)
    sol, *_ = np.linalg.lstsq(a, (p ** 2).sum(1), rcond=None)
    return sol[:3]


def _lid_landmarks(template) -> dict:
    from ..core import landmarks83 as _lm
    from ..core.paths import project_data_dir

    entries = _lm.load_landmarks83_json(project_data_dir() / "landmarks83.json")
    out = {}
    for side, region in EYE_REGIONS.items():
        out[side] = [int(e["template_vertex"]) for e in entries if e["region"] == region]
    return out


def _extend_head(out, x_all, base, tv, in_tmpl, transfer, ict_d, neutral_ict, s_rot, data_dir,
                 timings) -> dict:
    """Step 3 of the module doc: fills ``out``'s hm08 body rows outside the template (in place)
    and returns statistics."""
    import time

    from scipy.sparse.csgraph import dijkstra

    from . import ict as _ict

    n_all, k_expr = len(x_all), out.shape[0]
    t0 = time.perf_counter()
    quads = base.quads[(base.quads < HM08_BODY_VERTICES).all(1)]
    btris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    bg, _ = _edge_graph(n_all, btris, x_all)
    dist = dijkstra(bg, indices=tv, min_only=True)
    region = np.flatnonzero(dist < HEAD_RADIUS_MM)
    remap = -np.ones(n_all, np.int64)
    remap[region] = np.arange(len(region))
    rq = remap[btris]
    rtris = rq[(rq >= 0).all(1)]
    xr = x_all[region]
    rtris = _ict._orient_front(xr, rtris)
    skin_tris = _ict.read_ict_triangles(data_dir, ICT_SKIN_POLYGONS)
    skin = transfer.ict_to_template(neutral_ict[:ICT_SKIN_VERTICES])
    skin_tris = _ict._orient_front(skin, skin_tris)
    surf = _ict._Surface(skin, skin_tris)
    lm_v = remap[tv]
    rlap, _, _ = _ict._laplacian(len(xr), rtris)
    fitted = _ict._nonrigid_fit(xr, rtris, surf, lm_v, transfer.fitted_vertices,
                                np.ones(len(lm_v)), rlap)
    tri, bary, _, cdist, boundary = surf.query(fitted)
    vn = _ict._vertex_normals(fitted, rtris)
    covered = (~boundary) & ((vn * surf.normals[tri]).sum(1) > _ict.MIN_NORMAL_COS)
    covered &= cdist < _ict.MAX_CORR_DIST_MM
    covered[lm_v] = False  # the template rows keep their own values
    cov_r = np.flatnonzero(covered)
    corner = skin_tris[tri[cov_r]]  # n by 3 ICT vertices
    cov_vals = np.einsum("vj,kvjc->kvc", bary[cov_r], np.asarray(ict_d[:, :ICT_SKIN_VERTICES])[
        :, corner]) @ s_rot.T
    out[:, region[cov_r]] = cov_vals
    timings["head_fit_ms"] = (time.perf_counter() - t0) * 1e3
    t0 = time.perf_counter()
    # harmonic extension over the whole body graph: known = template, covered, far (0)
    blap = _laplacian_from_graph(bg)
    known = np.zeros(n_all, bool)
    known[tv] = True
    known[region[cov_r]] = True
    body = np.zeros(n_all, bool)
    body[:HM08_BODY_VERTICES] = True
    known |= body & ~(dist < HEAD_RADIUS_MM)
    unknown = np.flatnonzero(body & ~known)
    kidx = np.flatnonzero(body & known)
    kval = out[:, kidx].transpose(1, 0, 2).reshape(len(kidx), -1)
    uval = _harmonic(blap, kidx, kval, unknown)
    out[:, unknown] = uval.reshape(len(unknown), k_expr, 3).transpose(1, 0, 2)
    fade = np.where(in_tmpl, 1.0, _smoothstep(
        (HEAD_RADIUS_MM - np.where(np.isfinite(dist), dist, 1e9))
        / (HEAD_RADIUS_MM - HEAD_FADE_START_MM)))
    fade[HM08_BODY_VERTICES:] = 0.0
    out[:, :HM08_BODY_VERTICES] *= fade[None, :HM08_BODY_VERTICES, None]
    timings["head_extension_ms"] = (time.perf_counter() - t0) * 1e3

    return {"head_region_vertices": int(len(region)),
            "head_covered_vertices": int(len(cov_r)),
            "head_fit_landmark_rms_mm": float(np.sqrt(
                ((fitted[lm_v] - transfer.fitted_vertices) ** 2).sum(1).mean())),
            "head_corr_distance_median_mm": float(np.median(cdist[cov_r])) if len(cov_r)
            else 0.0}


def build_expression_table(template, hm08_vertices, data_dir=None,
                           transfer=None) -> ExpressionTable:
    """The 57 ICT expressions on the given hm08 vertices (see the module doc). ``template`` is
    :func:`facesketch.building.template.build_template`'s; ``transfer`` the ``IctTransfer`` of
    :func:`facesketch.building.ict.register_ict` (recomputed when None)."""
    import time

    from scipy.spatial import cKDTree

    from . import ict as _ict
    from . import template as _template

    t_start = time.perf_counter()
    req = np.asarray(hm08_vertices)
    if req.ndim != 1 or len(req) == 0 or not np.issubdtype(req.dtype, np.integer):
        raise ValueError("hm08_vertices must be a non-empty 1-D list of integer vertex indices")
    req = req.astype(np.int64)
    base = _template.read_base_mesh(data_dir)
    n_all = len(base.vertices)
    if req.min() < 0 or req.max() >= n_all:
        raise ValueError(f"hm08_vertices out of range 0..{n_all - 1}")
    if len(np.unique(req)) != len(req):
        raise ValueError("hm08_vertices has duplicates")
    if transfer is None:
        transfer = _ict.register_ict(template, data_dir)
    names, ict_d = _ict_expressions(data_dir)
    neutral_ict = np.load(Path(_ict_root(data_dir)) / "neutral_vertices_f32.npy").astype(
        np.float64)
    k_expr = len(names)
    s_rot = transfer.scale * transfer.rotation  # ICT cm delta -> mm, template frame: d @ s_rot.T
    x_all = _template.hm08_to_model(base.vertices, np.asarray(template.origin_hm08_mm))
    tv = np.asarray(template.hm08_vertices, np.int64)
    out = np.zeros((k_expr, n_all, 3))
    timings = {}

    # 1. face
    t0 = time.perf_counter()
    face = transfer.transfer_delta(ict_d[:, :_ict.ICT_FACE_VERTICES])
    timings["face_ms"] = (time.perf_counter() - t0) * 1e3

    # 2. lid contact on the template
    t0 = time.perf_counter()
    xt = np.asarray(template.vertices, np.float64)
    tg, _ = _edge_graph(len(xt), np.asarray(template.triangles, np.int64), xt)
    tlap = _laplacian_from_graph(tg)
    lids_t = {side: _lid_operator(template, lms, tlap, tg)
              for side, lms in _lid_landmarks(template).items()}
    for side, op in lids_t.items():
        k = names.index(f"eyeBlink_{side}")
        face[k, op.rows] += op.correction(xt + face[k])
    out[:, tv] = face
    timings["lids_ms"] = (time.perf_counter() - t0) * 1e3

    # 3. head: body vertices near the template (only when some requested row needs them)
    groups = _vertex_groups(data_dir)
    in_tmpl = np.zeros(n_all, bool)
    in_tmpl[tv] = True
    done = np.zeros(n_all, bool)
    done[:HM08_BODY_VERTICES] = True
    for name in ("helper-l-eye", "helper-r-eye", "joint-l-eye", "joint-r-eye",
                 "helper-upper-teeth", "helper-lower-teeth", "helper-tongue"):
        done[groups[name]] = True
    joints = np.concatenate([v for k, v in groups.items() if k.startswith("joint-")])
    rest = np.setdiff1d(np.flatnonzero(~done), joints)  # helpers that follow the body
    wanted = np.zeros(n_all, bool)
    wanted[req] = True
    head_stats = {}
    if (wanted[:HM08_BODY_VERTICES] & ~in_tmpl[:HM08_BODY_VERTICES]).any() or wanted[rest].any():
        head_stats = _extend_head(out, x_all, base, tv, in_tmpl, transfer, ict_d, neutral_ict,
                                  s_rot, data_dir, timings)

    # 4. parts
    t0 = time.perf_counter()
    ict_pts = transfer.ict_to_template(neutral_ict)

    def part(target_idx, ict_range, centre_of, centre_idx=None):
        a, b = ict_range
        pts = ict_pts[a:b]
        dlt = np.asarray(ict_d[:, a:b], np.float64) @ s_rot.T
        amat, bvec = _fit_affine(pts, dlt)
        c_ict = centre_of(pts)
        c_h = centre_of(x_all[target_idx if centre_idx is None else centre_idx])
        at_c = np.einsum("kij,j->ki", amat, c_ict) + bvec  # the motion of ICT's centre
        rel = x_all[target_idx] - c_h
        out[:, target_idx] = at_c[:, None, :] + np.einsum("kij,nj->kni", amat, rel)

    mean = lambda p: p.mean(0)  # noqa: E731
    for side in ("l", "r"):
        eye = np.concatenate([groups[f"helper-{side}-eye"], groups[f"joint-{side}-eye"]])
        part(eye, ICT_SCLERA[side], _sphere_centre)
    part(groups["helper-upper-teeth"], ICT_TEETH_UPPER, mean)
    lower = np.concatenate([groups["helper-lower-teeth"], groups["helper-tongue"]])
    part(lower, ICT_TEETH_LOWER, mean, groups["helper-lower-teeth"])
    # other helpers: the nearest body vertices
    tree = cKDTree(x_all[:HM08_BODY_VERTICES])
    dd, nn = tree.query(x_all[rest], k=HELPER_NEIGHBOURS)
    w = 1.0 / np.maximum(dd, 1e-3)
    w /= w.sum(1, keepdims=True)
    out[:, rest] = np.einsum("nk,enkc->enc", w, out[:, nn])
    timings["parts_ms"] = (time.perf_counter() - t0) * 1e3

    # 5. the rows outside the template made exactly mirror-symmetric (hm08 is; what is not
    # there is registration noise, not ICT's sculpting, which the face rows keep)
    mirror = _template.read_mirror(data_dir)
    if len(mirror) == n_all:
        outside = np.flatnonzero(~in_tmpl)
        partner = [names.index(mirror_name(n)) for n in names]
        flipped = out[partner][:, mirror[outside]] * np.array([-1.0, 1.0, 1.0])
        out[:, outside] = 0.5 * (out[:, outside] + flipped)

    # the requested rows
    rows_of = -np.ones(n_all, np.int64)
    rows_of[req] = np.arange(len(req))
    face_rows = rows_of[tv]
    lids = {}
    if (face_rows >= 0).all():
        for side, op in lids_t.items():
            lids[side] = LidOperator(rows=face_rows[op.rows], margin=face_rows[op.margin],
                                     partner=face_rows[op.partner], partner_w=op.partner_w,
                                     share=op.share, ext=op.ext)
    deltas = out[:, req].astype(np.float32)
    timings["total_ms"] = (time.perf_counter() - t_start) * 1e3
    stats = {"timings_ms": {k: round(v, 1) for k, v in timings.items()}, **head_stats}
    return ExpressionTable(names=list(names), deltas=deltas, hm08_vertices=req,
                           neutral=x_all[req].astype(np.float32),
                           face_rows=np.flatnonzero(in_tmpl[req]), lids=lids, stats=stats)


def _ict_root(data_dir):
    from ..core.paths import data_dir as _dd

    return Path(_dd(data_dir)) / "ict_facekit"

