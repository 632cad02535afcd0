"""Picking the 83 landmarks on the template (model building): :func:`build_landmarks83` places
them on template vertices from MakeHuman's Rigify face points and the mesh's edge rings, and
``tools/make_landmarks.py`` writes the result to ``data/landmarks83.json``. The layout (regions,
order) is :mod:`facesketch.core.landmarks83`'s module doc; reading, writing and validating the
file are there (the run time). Not shipped in the Blender extension."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from ..core.landmarks83 import REGIONS

RIG_POINTS_FILE = Path("makehuman") / "landmarks" / "mh_face_rig_points.json"

# The left eye's lid contour as Rigify lid-bone vertices (hm08): outer corner, upper lid to the
# inner corner, lower lid back.
_EYE_LEFT_HM08 = (6806, 6794, 6787, 6842, 6851, 6833, 6827, 6818)

#: Number of edge rings between the mouth opening and the outer lip contour (vermilion border).
_OUTER_LIP_RING = 6
#: Number of edge rings between the face region's outer boundary and the outline points.
_OUTLINE_RING = 1


# --------------------------------------------------------------------------------------------
# mesh helpers


def _adjacency(triangles: np.ndarray, n: int) -> list[set]:
    adj = [set() for _ in range(n)]
    for a, b, c in triangles:
        adj[a].update((b, c))
        adj[b].update((a, c))
        adj[c].update((a, b))
    return adj


def _boundary_loops(triangles: np.ndarray) -> list[list[int]]:
    """Closed boundary loops (each a cyclic vertex list), deterministic order."""
    count: dict[tuple, int] = defaultdict(int)
    for tri in triangles:
        for u, w in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
            count[(min(u, w), max(u, w))] += 1
    adj = defaultdict(list)
    for (u, w), c in sorted(count.items()):
        if c == 1:
            adj[int(u)].append(int(w))
            adj[int(w)].append(int(u))
    seen, loops = set(), []
    for s in sorted(adj):
        if s in seen:
            continue
        loop, prev, cur = [s], None, s
        seen.add(s)
        while True:
            nxt = [x for x in adj[cur] if x != prev and x not in seen]
            if not nxt:
                break
            prev, cur = cur, min(nxt)
            loop.append(cur)
            seen.add(cur)
        loops.append(loop)
    return loops


def _ring(adj: list[set], seeds: list[int], r: int) -> list[int]:
    """Vertices exactly ``r`` edges away from ``seeds`` (BFS)."""
    dist = {s: 0 for s in seeds}
    front = list(seeds)
    for d in range(1, r + 1):
        nf = []
        for u in front:
            for w in sorted(adj[u]):
                if w not in dist:
                    dist[w] = d
                    nf.append(w)
        front = nf
    return sorted(k for k, d in dist.items() if d == r)


def _cycle(adj: list[set], verts: list[int], centre: np.ndarray, xy: np.ndarray) -> list[int]:
    """Order a ring of vertices into a cycle (counter-clockwise in the front view).

    Walks the ring's own edges when every vertex has two ring neighbours; otherwise falls back
    to sorting by angle about ``centre``.
    """
    vs = set(verts)
    nb = {v: sorted(w for w in adj[v] if w in vs) for v in verts}
    ang = {v: float(np.arctan2(xy[v, 1] - centre[1], xy[v, 0] - centre[0])) for v in verts}
    if all(len(n) == 2 for n in nb.values()):
        start = min(verts, key=lambda v: (abs(ang[v]), v))
        cyc, prev, cur = [start], None, start
        while True:
            nxt = [w for w in nb[cur] if w != prev]
            if prev is None:  # choose the counter-clockwise direction
                nxt = sorted(nxt, key=lambda w: -np.sin(ang[w] - ang[start]))
            w = nxt[0]
            if w == start:
                break
            cyc.append(w)
            prev, cur = cur, w
        if len(cyc) == len(verts):
            return cyc
    return sorted(verts, key=lambda v: (ang[v], v))


def _arc_pick(chain: list[int], xy: np.ndarray, fractions) -> list[int]:
    """Vertices of ``chain`` nearest the given fractions of its front-view arc length."""
    p = xy[chain]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    s /= s[-1]
    return [chain[int(np.argmin(np.abs(s - f)))] for f in fractions]


def _even_subset(chain: list[int], xy: np.ndarray, m: int) -> list[int]:
    """``m`` vertices of ``chain`` after its first, the last one included, whose front-view
    gaps (from ``chain[0]``) are as even as possible (least squares, dynamic programming)."""
    p = xy[chain]
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n, target = len(chain), s[-1] / m
    inf = float("inf")
    cost = np.full((m + 1, n), inf)
    back = np.zeros((m + 1, n), np.int64)
    cost[0, 0] = 0.0
    for j in range(1, m + 1):
        for i in range(j, n):
            c = cost[j - 1, :i] + (s[i] - s[:i] - target) ** 2
            b = int(np.argmin(c))
            cost[j, i], back[j, i] = c[b], b
    out, i = [], n - 1
    for j in range(m, 0, -1):
        out.append(chain[i])
        i = back[j, i]
    return out[::-1]


class _Picker:
    def __init__(self, template, base_vertices_mm: np.ndarray, rig: dict):
        self.t = template
        self.v = np.asarray(template.vertices, np.float64)
        self.base = base_vertices_mm
        self.rig = rig
        self.inv = {int(h): k for k, h in enumerate(template.hm08_vertices)}
        mirror = np.asarray(template.mirror)
        self.midline = mirror == np.arange(len(mirror))
        self.left = (self.v[:, 0] > 0) & ~self.midline

    def rig_point(self, name: str) -> np.ndarray:
        """A rig point (mean of its hm08 vertices), model frame mm."""
        return self.base[self.rig[name]].mean(axis=0)

    def hm08(self, h: int) -> np.ndarray:
        return self.base[h]

    def nearest(self, p: np.ndarray, where: str) -> int:
        """Nearest template vertex to ``p`` among left-side (``"left"``) or midline vertices."""
        mask = self.left if where == "left" else self.midline
        idx = np.nonzero(mask)[0]
        d = np.linalg.norm(self.v[idx] - p, axis=1)
        return int(idx[int(np.argmin(d))])

    def vertex(self, h: int) -> int:
        return self.inv[int(h)]


def _lerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    return (1.0 - s) * a + s * b


# --------------------------------------------------------------------------------------------
# regions (left side / midline; template vertex indices)


def _eye_left(pk: _Picker) -> list[int]:
    return [pk.vertex(h) for h in _EYE_LEFT_HM08]


def _brow_left(pk: _Picker) -> list[int]:
    rp = pk.rig_point
    t_outer = rp("brow.T.L@tail")        # brow tail (7023)
    t_peak = rp("brow.T.L.001@tail")     # 6981
    t_inner = rp("brow.T.L.002@tail")    # 6983
    nose_root = rp("brow.T.L.003@tail")  # 132 (midline)
    b_inner = rp("brow.B.L.002@tail")    # 6950
    b_mid = rp("brow.B.L.001@tail")      # 6948
    b_outer = rp("brow.B.L@tail")        # 6938
    b_end = rp("brow.B.L.003@tail")      # 6897 (beside the nose root)
    upper = [t_outer, t_peak, _lerp(t_peak, t_inner, 0.5), t_inner,
             _lerp(t_inner, nose_root, 0.25)]
    lower = [_lerp(b_inner, b_end, 0.5), b_inner, _lerp(b_inner, b_mid, 0.5), b_mid, b_outer]
    return [pk.nearest(p, "left") for p in upper + lower]


def _nose(pk: _Picker) -> tuple[list[int], list[int]]:
    """(left pairs [upper bridge, lower bridge, alar top, alar wing, nostril base], [subnasale, tip])."""
    rp = pk.rig_point
    root_side = rp("nose.L@head")        # 11715, side of the nose root
    bridge = rp("nose@tail")             # 164, midline bridge
    ala = rp("nose.L@tail")              # 7099, alar wing
    lip_top = rp("lip.T.L@tail")         # upper lip, left of the philtrum
    upper = _lerp(bridge, root_side, 0.55)
    alar_top = _lerp(root_side, ala, 0.55)
    # the crease at the top of the ala, a little medial of the nasofacial line
    alar_top = _lerp(alar_top, _lerp(bridge, rp("nose.001@tail"), 0.55), 0.2)
    lower = _lerp(upper, alar_top, 0.5)
    base = _lerp(ala, lip_top, 0.3)
    pairs = [pk.nearest(p, "left") for p in (upper, lower, alar_top, ala, base)]
    tip = pk.vertex(pk.rig["nose.002@head"][0])          # 297, pronasale
    subnasale = pk.vertex(pk.rig["nose.003@tail"][0])    # 343
    return pairs, [subnasale, tip]


def _lip_contour(pk: _Picker, cyc: list[int]) -> tuple[int, int, int, list[int], list[int]]:
    """Split a cyclic mouth contour: (left corner, top midline, bottom midline,
    upper chain top->corner, lower chain bottom->corner)."""
    v = pk.v
    mid = [k for k in cyc if pk.midline[k]]
    top = max(mid, key=lambda k: v[k, 1])
    bottom = min(mid, key=lambda k: v[k, 1])
    corner = max((k for k in cyc if pk.left[k]), key=lambda k: (v[k, 0], -k))
    n = len(cyc)

    def chain(a, b):
        i = cyc.index(a)
        out = [a]
        while out[-1] != b:
            i = (i + 1) % n
            out.append(cyc[i])
        return out

    c1, c2 = chain(top, corner), chain(corner, top)
    upper = c1 if all(v[k, 0] >= 0 for k in c1) else c2[::-1]
    c1, c2 = chain(bottom, corner), chain(corner, bottom)
    lower = c1 if all(v[k, 0] >= 0 for k in c1) else c2[::-1]
    return corner, top, bottom, upper, lower


def _mouth(pk: _Picker, adj, loops) -> dict:
    v = pk.v
    xy = v[:, :2]
    # The mouth opening: the boundary loop around the rig's lip midline.
    lip_mid = 0.5 * (pk.rig_point("lip.T.L@head") + pk.rig_point("lip.B.L@head"))
    mouth = min(loops, key=lambda L: np.linalg.norm(v[L].mean(axis=0) - lip_mid))
    centre = v[mouth, :2].mean(axis=0)
    inner = _cycle(adj, mouth, centre, xy)
    outer = _cycle(adj, _ring(adj, mouth, _OUTER_LIP_RING), centre, xy)
    oc, otop, obot, oup, olo = _lip_contour(pk, outer)
    # Upper outer lip: the Cupid's-bow peak (highest point of the left half) and the point halfway
    # (arc length) between it and the corner; lower: at 1/3 and 2/3 from the midline.
    peak = max(oup[1:-1], key=lambda k: (v[k, 1], -k))
    up_chain = oup[oup.index(peak):]
    up_mid = _arc_pick(up_chain, xy, [0.5])[0]
    lo = _arc_pick(olo, xy, [1 / 3, 2 / 3])
    ic, itop, ibot, iup, ilo = _lip_contour(pk, inner)
    return {"outer_corner": oc, "outer_top": otop, "outer_bottom": obot,
            "outer_upper": [peak, up_mid],          # midline -> corner
            "outer_lower": lo,                       # midline -> corner
            "inner_corner": ic, "inner_top": itop, "inner_bottom": ibot,
            "inner_upper": _arc_pick(iup, xy, [0.5]),
            "inner_lower": _arc_pick(ilo, xy, [0.5])}


def _outline(pk: _Picker, adj, loops, eye_outer: int) -> tuple[list[int], int]:
    """(left points from the chin side up to the temple, chin)."""
    v = pk.v
    xy = v[:, :2]
    outer = max(loops, key=len)
    ring = _ring(adj, outer, _OUTLINE_RING)
    cyc = _cycle(adj, ring, xy[ring].mean(axis=0), xy)
    chin = min((k for k in cyc if pk.midline[k]), key=lambda k: v[k, 1])
    # The left half from the chin up to eye height.
    i = cyc.index(chin)
    n = len(cyc)
    step = 1 if v[cyc[(i + 1) % n], 0] > 0 else -1
    chain = [chin]
    y_top = v[eye_outer, 1]
    while True:
        i = (i + step) % n
        k = cyc[i]
        if v[k, 1] >= y_top or pk.midline[k]:
            # stop at eye height: keep whichever of the two is nearer to it
            if abs(v[k, 1] - y_top) < abs(v[chain[-1], 1] - y_top) and not pk.midline[k]:
                chain.append(k)
            break
        chain.append(k)
    return _even_subset(chain, xy, 7), chin


# --------------------------------------------------------------------------------------------
# public API


def build_landmarks83(template, data_dir) -> list[dict]:
    """The 83 landmarks on ``template`` (a ``template.Template``), read from the open data."""
    from .template import hm08_to_model, read_base_mesh

    data_dir = Path(data_dir)
    rig_path = data_dir / RIG_POINTS_FILE
    if not rig_path.is_file():
        raise FileNotFoundError(f"{rig_path}: Rigify face points not found")
    rig = json.loads(rig_path.read_text())["points"]
    base = read_base_mesh(data_dir)
    base_mm = hm08_to_model(base.vertices, np.asarray(template.origin_hm08_mm))
    pk = _Picker(template, base_mm, rig)
    mirror = np.asarray(template.mirror)
    m = lambda ks: [int(mirror[k]) for k in ks]  # noqa: E731

    adj = _adjacency(np.asarray(template.triangles), len(pk.v))
    loops = _boundary_loops(np.asarray(template.triangles))

    eye_l = _eye_left(pk)
    brow_l = _brow_left(pk)
    npairs, (subnasale, tip) = _nose(pk)
    nose = m(npairs) + [subnasale] + npairs[::-1] + [tip]
    mo = _mouth(pk, adj, loops)
    oul = mo["outer_upper"][::-1]   # corner side -> midline (left)
    oll = mo["outer_lower"]         # midline -> corner (left)
    outer = ([int(mirror[mo["outer_corner"]])] + m(oul) + [mo["outer_top"]] + oul[::-1]
             + [mo["outer_corner"]] + oll[::-1] + [mo["outer_bottom"]] + m(oll))
    inner = ([int(mirror[mo["inner_corner"]])] + m(mo["inner_upper"]) + [mo["inner_top"]]
             + mo["inner_upper"] + [mo["inner_corner"]] + mo["inner_lower"]
             + [mo["inner_bottom"]] + m(mo["inner_lower"]))
    out_l, chin = _outline(pk, adj, loops, eye_l[0])   # chin side -> temple
    outline = m(out_l[::-1]) + [chin] + out_l

    per_region = {"eye_left": eye_l, "eye_right": m(eye_l), "brow_left": brow_l,
                  "brow_right": m(brow_l), "nose": nose, "mouth": outer + inner,
                  "outline": outline}
    entries = []
    hm = np.asarray(template.hm08_vertices)
    for region, n in REGIONS:
        ks = per_region[region]
        if len(ks) != n:
            raise AssertionError(f"{region}: {len(ks)} landmarks, expected {n}")
        for j, k in enumerate(ks):
            entries.append({"name": f"{region}_{j}", "region": region,
                            "template_vertex": int(k), "hm08_vertex": int(hm[k])})
    ks = [e["template_vertex"] for e in entries]
    if len(set(ks)) != len(ks):
        dup = sorted({k for k in ks if ks.count(k) > 1})
        raise AssertionError(f"landmarks share template vertices {dup}")
    return entries

