"""The full head's assets (model building): the matrices and proxy tables
:class:`facesketch.core.head.HeadModel` reads from the bundle, precomputed from the open data
(:func:`build_assets`, scipy). The method is :mod:`facesketch.core.head`'s module doc (steps 1-4:
the ridge-regularised target fit, the biharmonic extension with its seam term, the helpers);
the run time (numpy only) is there. Not shipped in the Blender extension."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ..core.head import ASSET_VERSION, NECK_CUT_DM, PROXIES
from .template import HM08_TO_MM

#: Ridge weight of the target fit (mm^2 of face misfit per unit target weight; 100..1000 give
#: the smallest error on the rest of the held-out heads, whose true MakeHuman heads are known),
#: and the (almost nil) one of the rigid terms.
RIDGE_MM2 = 300.0
RIDGE_RIGID_MM2 = 1e-6
#: Filter factors s^2 / (s^2 + lambda) below this are dropped from the stored fit.
FILTER_MIN = 1e-4
#: Face rings (from its outer border inward) that hold the biharmonic extension.
EXTENSION_RINGS = 2
#: The Laplacian of the biharmonic extension: "cotan" (reproduces linear fields on the irregular
#: mesh, so the residual's slope carries across the border) or "uniform".
LAPLACIAN = "cotan"
#: Weight of the seam term added to the biharmonic extension (0: the biharmonic alone).
SEAM_WEIGHT = 300.0


def _body_quads(base) -> np.ndarray:
    q = base.quads
    return q[(q < 13380).all(axis=1)], np.flatnonzero((q < 13380).all(axis=1))


def _vertex_groups(data: Path) -> dict:
    return json.loads((data / "makehuman" / "mesh_metadata" / "basemesh_vertex_groups.json")
                      .read_text())


def _group_vertices(groups: dict, name: str) -> np.ndarray:
    return np.concatenate([np.arange(a, b + 1) for a, b in groups[name]])


def _triangulate(quads: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Quads split along the shorter diagonal (as template.build_template does), 2 per quad."""
    d02 = np.linalg.norm(pos[quads[:, 0]] - pos[quads[:, 2]], axis=1)
    d13 = np.linalg.norm(pos[quads[:, 1]] - pos[quads[:, 3]], axis=1)
    split02 = d02 <= d13
    return np.where(split02[:, None, None],
                    np.stack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]], 1),
                    np.stack([quads[:, [0, 1, 3]], quads[:, [1, 2, 3]]], 1)).reshape(-1, 3)


def _read_proxy_obj(path: Path):
    """A proxy OBJ's faces (vertex and UV index lists) and UVs; positions are not needed."""
    uvs, faces, fuv, nv = [], [], [], 0
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("v "):
            nv += 1
        elif line.startswith("vt "):
            uvs.append([float(t) for t in line.split()[1:3]])
        elif line.startswith("f "):
            toks = line.split()[1:]
            faces.append([int(t.split("/")[0]) - 1 for t in toks])
            fuv.append([int(t.split("/")[1]) - 1 if "/" in t and t.split("/")[1] else -1
                        for t in toks])
    sizes = np.array([len(f) for f in faces], np.int64)
    return nv, np.asarray(uvs, np.float64), sizes, np.concatenate(faces), np.concatenate(fuv)


def _uniform_laplacian(n: int, edges: np.ndarray):
    import scipy.sparse as sp

    i, j = edges[:, 0], edges[:, 1]
    a = sp.coo_matrix((np.ones(2 * len(i)), (np.r_[i, j], np.r_[j, i])), shape=(n, n)).tocsr()
    a.data[:] = 1.0
    deg = np.asarray(a.sum(axis=1)).ravel()
    return (sp.diags(deg) - a).tocsr()


def _cotan_laplacian(v: np.ndarray, tris: np.ndarray):
    """The cotangent Laplacian (positive semi-definite) and the barycentric vertex areas."""
    import scipy.sparse as sp

    n = len(v)
    rows, cols, vals = [], [], []
    area = np.zeros(n)
    for k in range(3):
        i, j, o = tris[:, k], tris[:, (k + 1) % 3], tris[:, (k + 2) % 3]
        a, b = v[i] - v[o], v[j] - v[o]
        cross = np.linalg.norm(np.cross(a, b), axis=1)
        cot = (a * b).sum(1) / np.maximum(cross, 1e-12)
        cot = np.clip(cot, -10.0, 10.0)
        rows += [i, j]
        cols += [j, i]
        vals += [-0.5 * cot, -0.5 * cot]
        np.add.at(area, i, cross / 6.0)
    W = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n)).tocsr()
    L = W - sp.diags(np.asarray(W.sum(axis=1)).ravel())
    return L.tocsr(), np.maximum(area, 1e-9)


def _seam_operator(v: np.ndarray, tris: np.ndarray, tri_is_face: np.ndarray,
                   is_face: np.ndarray, outer: np.ndarray):
    """Per outer face-border vertex (a face vertex in a triangle with an ``outer`` vertex):
    the area-weighted mean gradient of a scalar field (one per vertex) over its face
    triangles minus that over its other triangles, at positions ``v``; a (3 * #border) by n
    sparse matrix. A displacement whose coordinates have no such gradient jump turns both
    sides of the border alike, so it leaves the jump in normal angle across it unchanged."""
    import scipy.sparse as sp

    n = len(v)
    border = np.zeros(n, bool)
    border[tris[outer[tris].any(axis=1)].ravel()] = True
    border &= is_face
    bidx = np.flatnonzero(border)
    bpos = -np.ones(n, np.int64)
    bpos[bidx] = np.arange(len(bidx))
    p0, p1, p2 = v[tris[:, 0]], v[tris[:, 1]], v[tris[:, 2]]
    cr = np.cross(p1 - p0, p2 - p0)
    area2 = np.linalg.norm(cr, axis=1)
    nhat = cr / np.maximum(area2, 1e-12)[:, None]
    # area * grad(phi_i) = (n x e_i) / 2, e_i the edge opposite corner i (counter-clockwise)
    g = [np.cross(nhat, p2 - p1) / 2, np.cross(nhat, p0 - p2) / 2, np.cross(nhat, p1 - p0) / 2]
    side = (~tri_is_face).astype(np.int64)
    wsum = np.zeros((2, len(bidx)))
    for k in range(3):
        sel = bpos[tris[:, k]] >= 0
        np.add.at(wsum, (side[sel], bpos[tris[sel, k]]), area2[sel] / 2)
    rows, cols, vals = [], [], []
    for k in range(3):                      # the border vertex at corner k
        sel = np.flatnonzero(bpos[tris[:, k]] >= 0)
        b = bpos[tris[sel, k]]
        sgn = np.where(side[sel] == 0, 1.0, -1.0) / np.maximum(wsum[side[sel], b], 1e-12)
        for c in range(3):                  # the field at corner c
            for d in range(3):
                rows.append(3 * b + d)
                cols.append(tris[sel, c])
                vals.append(sgn * g[c][sel, d])
    return sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(3 * len(bidx), n)).tocsr()


def _quad_edges(quads: np.ndarray) -> np.ndarray:
    e = np.concatenate([quads[:, [0, 1]], quads[:, [1, 2]], quads[:, [2, 3]], quads[:, [3, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


def build_assets(data: Path | str | None = None, tmpl=None, progress=None) -> dict:
    """Everything the run time needs for heads, from the open data: ``{"head": arrays,
    "parts": {proxy name: arrays}, "textures": {bundle name: source path},
    "skins": {bundle name: source path}, "info": {...}}`` (see building.bundle_writer.write)."""
    import scipy.linalg as sla
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from ..core.paths import data_dir as _data_dir
    from . import makehuman as _mh
    from . import template as _template

    t0 = time.perf_counter()
    data = Path(_data_dir(data))
    tmpl = tmpl or _mh.get_template(data)
    base = _template.read_base_mesh(data)
    groups = _vertex_groups(data)
    nbody = int(groups["body"][0][1]) + 1
    q = base.quads
    body_sel = (q < nbody).all(axis=1)
    above = base.vertices[:, 1] > NECK_CUT_DM
    head_q_ids = np.flatnonzero(body_sel & above[q].all(axis=1))
    head_quads_hm = q[head_q_ids]
    # The connected part holding the face (the cut leaves one piece, checked).
    H = np.unique(head_quads_hm.ravel())
    if not np.isin(tmpl.hm08_vertices, H).all():
        raise ValueError("the neck cut removes face vertices")
    pos_of = -np.ones(len(base.vertices), np.int64)
    pos_of[H] = np.arange(len(H))
    hq = pos_of[head_quads_hm]
    face_index = pos_of[tmpl.hm08_vertices]            # template vertex k -> head vertex
    is_face = np.zeros(len(H), bool)
    is_face[face_index] = True
    rest = np.flatnonzero(~is_face)

    # Triangles: the face's quads as the template splits them (so the face is face.obj's
    # triangulation), the others along their shorter diagonal.
    t_head = face_index[tmpl.triangles]
    face_quad = is_face[hq].all(axis=1)
    tri_rest = _triangulate(hq[~face_quad], base.vertices[H])
    triangles = np.concatenate([t_head, tri_rest]).astype(np.int64)
    tri_is_face = np.r_[np.ones(len(t_head), bool), np.zeros(len(tri_rest), bool)]
    # Check: the face quads' triangles are the template's.
    if face_quad.sum() * 2 != len(t_head):
        raise ValueError("the template's triangles are not the face quads of the head")

    # UVs (hm08 body layout, per corner).
    quv_hm = base.quad_uv[head_q_ids]
    uv_ids = np.unique(quv_hm.ravel())
    uv_pos = -np.ones(len(base.uv), np.int64)
    uv_pos[uv_ids] = np.arange(len(uv_ids))
    head_uv = base.uv[uv_ids]
    quad_uv = uv_pos[quv_hm]
    # Triangles with the UV of each corner (for the head texture's raster): per triangle
    # corner the uv index of that vertex within its quad.
    tri_uv = np.zeros_like(triangles)
    corner_uv = {}
    for qi in range(len(hq)):
        for k in range(4):
            corner_uv[(qi, int(hq[qi, k]))] = int(quad_uv[qi, k])
    # map triangles back to quads: face triangles come from template quads, rest from ~face_quad
    quad_of_tri = np.empty(len(triangles), np.int64)
    fq = np.flatnonzero(face_quad)
    # template triangles are 2 per face polygon in sorted polygon order; head face quads are
    # in base-mesh order too, and both are sorted by quad index -> same order.
    quad_of_tri[:len(t_head)] = np.repeat(fq, 2)
    quad_of_tri[len(t_head):] = np.repeat(np.flatnonzero(~face_quad), 2)
    for ti, (qi, tri) in enumerate(zip(quad_of_tri, triangles)):
        tri_uv[ti] = [corner_uv[(int(qi), int(v))] for v in tri]

    # Helper vertices the proxies hang on, and the proxies.
    proxy_dir = data / "makehuman" / "proxies"
    parts, textures = {}, {}
    helper_needed = set()
    for kind, names in PROXIES.items():
        for name in names:
            folder = proxy_dir / kind / name
            fit = json.loads((folder / f"{name}.fit.json").read_text())
            ref = np.asarray(fit["ref_vertices"], np.int64)
            w = np.asarray(fit["weights"], np.float64)
            off = np.asarray(fit["offsets"], np.float64)
            ref = np.where(w == 0.0, ref[:, :1], ref)  # unused refs: any vertex, weight 0
            nv, uvs, sizes, fidx, fuv = _read_proxy_obj(folder / f"{name}.obj")
            if nv != len(ref):
                raise ValueError(f"{folder}: OBJ and fit.json disagree on the vertex count")
            helper_needed.update(int(i) for i in np.unique(ref) if pos_of[i] < 0)
            mats = fit.get("materials") or []
            pngs = sorted(p.name for p in folder.glob("*.png"))
            parts[name] = {"kind": kind, "ref_hm08": ref, "weights": w, "offsets_mm": off * HM08_TO_MM,
                           "uv": uvs, "face_sizes": sizes, "face_vertices": fidx, "face_uv": fuv,
                           "textures": pngs, "materials": mats}
            for p in pngs:
                textures[f"head/parts/{name}/{p}"] = folder / p
    P = np.asarray(sorted(helper_needed), np.int64)
    if len(P) and (P < nbody).any():
        raise ValueError("a proxy hangs on body vertices outside the head")
    allv = np.r_[H, P]
    all_pos = -np.ones(len(base.vertices), np.int64)
    all_pos[allv] = np.arange(len(allv))
    for name, p in parts.items():
        p["ref"] = all_pos[p.pop("ref_hm08")]
        if (p["ref"] < 0).any():
            raise ValueError(f"{name}: references vertices outside the head and its helpers")
    x0 = _template.hm08_to_model(base.vertices[allv], tmpl.origin_hm08_mm)
    if not np.allclose(x0[face_index], tmpl.vertices, atol=1e-6):
        raise ValueError("head and template disagree on the neutral face")

    # ---- the target basis on all vertices (mm), plus translation, scale, rotation
    tdir = _mh.targets_dir(data)
    cols, names = [], []
    for path in sorted((tdir / "macrodetails").glob("*.target")):
        d = _mh.load_target(path, allv)
        if np.abs(d).max() > 0:
            cols.append(d.ravel())
            names.append(f"macrodetails/{path.stem}")
    for m in _mh.face_modifiers(data):
        if m.name in _mh.POSE_MODIFIERS:
            continue
        for side, path in (("decr", m.decr), ("incr", m.incr)):
            if path is None:
                continue
            d = _mh.load_target(path, allv)
            if np.abs(d).max() > 0:
                cols.append(d.ravel())
                names.append(f"{m.name}:{side}")
    centre = tmpl.vertices.mean(axis=0)
    rel = x0 - centre
    n_targets = len(cols)
    for k in range(3):
        e = np.zeros((len(allv), 3))
        e[:, k] = 1.0
        cols.append(e.ravel())
        names.append(f"translate:{'xyz'[k]}")
    cols.append(rel.ravel())
    names.append("scale")
    for k in range(3):
        axis = np.zeros(3)
        axis[k] = 1.0
        cols.append(np.cross(axis, rel).ravel())
        names.append(f"rotate:{'xyz'[k]}")
    B = np.stack(cols, axis=1)                        # 3N x K
    rows_face = (3 * face_index[:, None] + np.arange(3)).ravel()
    BF = B[rows_face]                                 # 3F x K (template order)
    # Ridge on the target weights (RIDGE_MM2 per unit weight), almost none on the rigid terms:
    # scaled columns B~ = B Lambda^-1/2 make it a unit ridge, c = Lambda^-1/2 V f(s) U^T d.
    lam = np.full(B.shape[1], RIDGE_MM2)
    lam[n_targets:] = RIDGE_RIGID_MM2
    scale = 1.0 / np.sqrt(lam)
    U, s, Vt = sla.svd(BF * scale, full_matrices=False)
    filt = s ** 2 / (s ** 2 + 1.0)
    r = int((filt > FILTER_MIN).sum())
    U, s, Vt = U[:, :r], s[:r], Vt[:r]
    fit_q_all = (B * scale) @ (Vt.T * (s / (s ** 2 + 1.0)))   # 3N x r
    fit_p = U.T                                                # r x 3F

    # ---- biharmonic extension of the face residual over the rest of the head
    nh = len(H)
    edges = _quad_edges(hq)
    L = _uniform_laplacian(nh, edges)
    if LAPLACIAN == "cotan":
        Lc, mass = _cotan_laplacian(x0[:nh], triangles)
        L2 = (Lc @ sp.diags(1.0 / mass) @ Lc).tocsr()
    else:
        L2 = (L @ L).tocsr()
    # neck boundary (boundary edges of the head surface): fixed at zero residual
    e_all = np.concatenate([hq[:, [0, 1]], hq[:, [1, 2]], hq[:, [2, 3]], hq[:, [3, 0]]])
    es, cnt = np.unique(np.sort(e_all, axis=1), axis=0, return_counts=True)
    neck = np.unique(es[cnt == 1].ravel())
    if is_face[neck].any():
        raise ValueError("the neck cut touches the face")
    # face rings from the border inward
    adj = L.copy()
    adj.setdiag(0)
    adj.eliminate_zeros()
    adj.data[:] = 1.0
    ring = np.zeros(nh, bool)
    frontier = ~is_face
    rings = []
    for _ in range(EXTENSION_RINGS):
        nb = (adj @ frontier.astype(float)) > 0
        new = nb & is_face & ~ring
        rings.append(np.flatnonzero(new))
        ring |= new
        frontier = new
    ring_face = np.flatnonzero(ring)                  # head indices of the ring vertices
    free = rest[~np.isin(rest, neck)]
    fixed_face = np.flatnonzero(is_face)
    # The rest of the head falls apart into the outer part (skull, ears, neck) and the pockets
    # behind the face's openings (eye sockets, mouth cavity), joined to the face only at its
    # rims. The outer part gets the biharmonic extension (smooth across the border); the
    # pockets the harmonic one (no overshoot: they follow their rim without folding into it).
    import scipy.sparse.csgraph as csg

    ee = edges[(~is_face[edges]).all(axis=1)]
    g = sp.coo_matrix((np.ones(len(ee)), (ee[:, 0], ee[:, 1])), shape=(nh, nh))
    _, comp = csg.connected_components(g, directed=False)
    outer_comp = np.bincount(comp[neck]).argmax()
    pocket = ~is_face & (comp != outer_comp)
    Lh = _cotan_laplacian(x0[:nh], triangles)[0] if LAPLACIAN == "cotan" else L
    M = sp.diags((~pocket).astype(float)) @ L2 + sp.diags(pocket.astype(float)) @ Lh
    if SEAM_WEIGHT > 0:
        # C1 across the outer face border: the residual turns the normals of the face side and
        # of the head side of every outer border vertex alike (linearised at the unmorphed
        # head), added to the biharmonic energy with SEAM_WEIGHT (per mm^-2, as L M^-1 L)
        C = _seam_operator(x0[:nh], triangles, tri_is_face, is_face, ~is_face & ~pocket)
        M = M + SEAM_WEIGHT * sp.diags((~pocket).astype(float)) @ (C.T @ C)
    M = M.tocsr()
    A = M[free][:, free].tocsc()
    rhs = -M[free][:, fixed_face]                      # times the face residual
    solve = spla.factorized(A)
    rhs_d = rhs.toarray()
    E_free = np.column_stack([solve(rhs_d[:, j]) for j in range(rhs_d.shape[1])]) \
        if rhs_d.shape[1] else np.zeros((len(free), 0))
    # columns of fixed_face that matter (non-zero)
    used = np.flatnonzero((np.abs(E_free).max(axis=0) > 0) | np.isin(fixed_face, ring_face))
    # rest vertices: neck rows are zero
    E_rest = np.zeros((len(rest), len(used)))
    rest_pos = -np.ones(nh, np.int64)
    rest_pos[rest] = np.arange(len(rest))
    E_rest[rest_pos[free]] = E_free[:, used]
    # in terms of template vertices
    tmpl_of_head = -np.ones(nh, np.int64)
    tmpl_of_head[face_index] = np.arange(len(face_index))
    ext_cols = tmpl_of_head[fixed_face[used]]

    # residual over the whole head, as a linear map of the used face residuals:
    # head vertex h: face -> its own residual (a unit row), rest -> E_rest row
    def head_residual_rows(hidx: np.ndarray) -> np.ndarray:
        out = np.zeros((len(hidx), len(used)))
        col_of_tmpl = {int(t): j for j, t in enumerate(ext_cols)}
        for i, h in enumerate(hidx):
            if is_face[h]:
                j = col_of_tmpl.get(int(tmpl_of_head[h]))
                if j is None:
                    raise ValueError("helper weights on a face vertex outside the rings")
                out[i, j] = 1.0
            else:
                out[i] = E_rest[rest_pos[h]]
        return out

    # helpers: rigid groups follow the mean residual of their nearest head vertices; the
    # eyelashes follow their nearest head vertices (inverse-distance weights)
    rigid = {"helper-l-eye": 40, "helper-r-eye": 40, "helper-upper-teeth": 40,
             "helper-lower-teeth": 40, "helper-tongue": 40}
    headx = x0[:nh]
    E_help = np.zeros((len(P), len(used)))
    ring_or_rest = np.r_[ring_face, rest]             # head vertices with a known residual row
    assigned = np.zeros(len(P), bool)
    for gname, k in rigid.items():
        members = np.intersect1d(_group_vertices(groups, gname), P)
        if not len(members):
            continue
        c = x0[nh + np.searchsorted(P, members)].mean(axis=0)
        d = np.linalg.norm(headx[ring_or_rest] - c, axis=1)
        near = ring_or_rest[np.argsort(d)[:k]]
        row = head_residual_rows(near).mean(axis=0)
        E_help[np.searchsorted(P, members)] = row
        assigned[np.searchsorted(P, members)] = True
    for i in np.flatnonzero(~assigned):
        d = np.linalg.norm(headx[ring_or_rest] - x0[nh + i], axis=1)
        o = np.argsort(d)[:4]
        w = 1.0 / np.maximum(d[o], 1e-3)
        E_help[i] = (w[:, None] * head_residual_rows(ring_or_rest[o])).sum(axis=0) / w.sum()
    ext = np.concatenate([E_rest, E_help])            # (R + P) x used

    # seam: the face-border vertices (face vertices in a non-face triangle) and their incident
    # triangles, tagged by side, for the seam metric; the outer border is the largest loop
    tri_face = tri_is_face
    in_rest_tri = np.zeros(nh, bool)
    in_rest_tri[triangles[~tri_face].ravel()] = True
    border = np.flatnonzero(is_face & in_rest_tri)
    bpos = -np.ones(nh, np.int64)
    bpos[border] = np.arange(len(border))
    t_rep = np.repeat(np.arange(len(triangles)), 3)
    v_rep = triangles.ravel()
    sel = bpos[v_rep] >= 0
    seam_inc = np.column_stack([bpos[v_rep[sel]], t_rep[sel], tri_face[t_rep[sel]]]).astype(np.int64)
    # loops: connected components of the border vertices along triangle edges
    import scipy.sparse.csgraph as csg

    te = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    te = te[(bpos[te] >= 0).all(axis=1)]
    g = sp.coo_matrix((np.ones(len(te)), (bpos[te[:, 0]], bpos[te[:, 1]])),
                      shape=(len(border), len(border)))
    _, lab = csg.connected_components(g, directed=False)
    outer_label = np.bincount(lab).argmax()
    seam_outer = (lab == outer_label).astype(np.int64)

    other = np.r_[rest, np.arange(nh, len(allv))]
    rows_other = (3 * other[:, None] + np.arange(3)).ravel()
    rows_ring = (3 * face_index[ext_cols][:, None] + np.arange(3)).ravel()
    head = {
        "format_version": np.array([ASSET_VERSION], np.int64),
        "hm08": allv.astype(np.int64), "n_head": np.array([nh], np.int64),
        "face_index": face_index.astype(np.int64), "rest_index": rest.astype(np.int64),
        "x0": x0.astype(np.float64),
        "fit_p": fit_p.astype(np.float32), "fit_q_other": fit_q_all[rows_other].astype(np.float32),
        "fit_q_ring": fit_q_all[rows_ring].astype(np.float32),
        "ext": ext.astype(np.float32), "ext_cols": ext_cols.astype(np.int64),
        "quads": hq.astype(np.int64), "quad_uv": quad_uv.astype(np.int64),
        "uv": head_uv.astype(np.float64), "triangles": triangles, "triangle_uv": tri_uv,
        "fit_filter": filt[:r].astype(np.float64), "seam_vertices": border.astype(np.int64),
        "seam_incidence": seam_inc, "seam_outer": seam_outer, "neck": neck.astype(np.int64),
    }
    info = {"vertices": int(nh), "helpers": int(len(P)), "quads": int(len(hq)),
            "targets": n_targets, "fit_rank": r, "ridge_mm2": RIDGE_MM2,
            "extension_columns": int(len(used)), "pocket_vertices": int(pocket.sum()), "neck_cut_dm": NECK_CUT_DM,
            "seconds": round(time.perf_counter() - t0, 2)}
    if progress:
        progress(f"  head: {nh} vertices + {len(P)} helpers, {n_targets} targets (rank {r}), "
                 f"extension {len(used)} columns, {info['seconds']:.1f} s")
    return {"head": head, "parts": parts, "textures": textures, "info": info}

