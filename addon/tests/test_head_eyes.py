"""The head's eyeballs against the lids (issue 13): seen from the front (+z), no eyeball
vertex shows outside its eye opening, at neutral and with eyeBlink_L/R at 1, on the held-out
reconstructions, and the eyeballs still fill the openings (HeadModel._seat_eyes)."""

from __future__ import annotations

import copy

import numpy as np


def _hits_along_z(V, pts, tris):
    """Per point: how many of the triangles the ray from it along +z crosses."""
    a, b, c = V[tris[:, 0]], V[tris[:, 1]], V[tris[:, 2]]
    v0, v1 = b[:, :2] - a[:, :2], c[:, :2] - a[:, :2]
    den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
    keep = np.abs(den) > 1e-12
    a, b, c, v0, v1, den = a[keep], b[keep], c[keep], v0[keep], v1[keep], den[keep]
    out = np.zeros(len(pts), int)
    for i, p in enumerate(pts):
        w2 = p[:2] - a[:, :2]
        u = (w2[:, 0] * v1[:, 1] - v1[:, 0] * w2[:, 1]) / den
        w = (v0[:, 0] * w2[:, 1] - w2[:, 0] * v0[:, 1]) / den
        z = a[:, 2] * (1 - u - w) + b[:, 2] * u + c[:, 2] * w
        out[i] = int(((u >= 0) & (w >= 0) & (u + w <= 1) & (z > p[2])).sum())
    return out


def _inside(pts, poly):
    x, y = pts[:, 0][:, None], pts[:, 1][:, None]
    x1, y1 = poly[:, 0][None], poly[:, 1][None]
    x2, y2 = np.roll(poly[:, 0], -1)[None], np.roll(poly[:, 1], -1)[None]
    dy = np.where(y2 == y1, 1e-12, y2 - y1)
    return (((y1 > y) != (y2 > y)) & (x < (x2 - x1) * (y - y1) / dy + x1)).sum(1) % 2 == 1


class Eyes:
    """The eye openings: per side the socket's rim (face vertices joined to the socket) as an
    ordered loop, for the 'inside the opening seen from the front' test."""

    def __init__(self, hm):
        from facesketch.core import head as _head

        nh = hm.n_head
        self.hm = hm
        is_face = np.zeros(nh, bool)
        is_face[hm.face_index] = True
        q = hm.a["quads"]
        e = np.concatenate([q[:, [0, 1]], q[:, [1, 2]], q[:, [2, 3]], q[:, [3, 0]]])
        lab = _head._components(nh, e[(~is_face[e]).all(axis=1)])
        outer = np.bincount(lab[hm.a["neck"]]).argmax()
        x0 = hm.x0[:nh]
        self.loops = {}
        for side in (1, -1):
            sock = ~is_face & (lab != outer) & (np.sign(x0[:, 0]) == side) & (x0[:, 1] > 0)
            rim = np.zeros(nh, bool)
            rim[e[sock[e[:, 0]] & is_face[e[:, 1]], 1]] = True
            rim[e[sock[e[:, 1]] & is_face[e[:, 0]], 0]] = True
            ee = np.unique(np.sort(e[rim[e[:, 0]] & rim[e[:, 1]]], axis=1), axis=0)
            nb: dict = {}
            for a, b in ee:
                nb.setdefault(int(a), []).append(int(b))
                nb.setdefault(int(b), []).append(int(a))
            loop = [int(ee[0, 0])]
            while True:
                nxt = [v for v in nb[loop[-1]] if v not in loop]
                if not nxt:
                    break
                loop.append(nxt[0])
            assert len(loop) == rim.sum() > 10
            self.loops[side] = np.asarray(loop)

    def showing(self, head_v, eyes_v):
        """Per side (+x, -x): the front eyeball vertices seen from the front (no head triangle
        in front of them along +z) outside the opening, and those seen inside it."""
        hm = self.hm
        T = hm.a["triangles"]
        out = {}
        for side in (1, -1):
            E = eyes_v[np.sign(eyes_v[:, 0]) == side]
            c = E.mean(axis=0)
            front = E[E[:, 2] > c[2]]
            near = np.linalg.norm(head_v[T].mean(axis=1) - c, axis=1) < 30
            free = _hits_along_z(head_v, front, T[near]) == 0
            inside = _inside(front[:, :2], head_v[self.loops[side]][:, :2])
            out[side] = (int((free & ~inside).sum()), int((free & inside).sum()))
        return out


def _states(hm, tab, X):
    """(head vertices, eye vertices) at neutral and with eyeBlink_L and eyeBlink_R at 1."""
    from facesketch.core import expressions as ex

    h = hm.solve(X)
    src = {"eyes": "HighPolyEyes"}
    eyes = hm.parts_vertices(h, src)["eyes"]
    D = ex.for_face(tab, None, h.all_vertices)
    pd = hm.parts_deltas(D, src)["eyes"]
    k = [tab.names.index("eyeBlink_L"), tab.names.index("eyeBlink_R")]
    return [(h.vertices, eyes), (h.vertices + D[k].sum(0)[:hm.n_head], eyes + pd[k].sum(0))]


def test_eyeballs_stay_behind_the_lids(rec, hm, heldout_recon):
    """On the 30 held-out reconstructions at most 2 front eyeball vertices per eye show
    outside the opening at neutral (the smooth extension alone: up to 23, on most faces), none
    through the closed lids of eyeBlink_L/R (alone: up to 30), and the eyes still fill their
    openings: as many eyeball vertices show inside them as without the seating (>= 90%)."""
    from facesketch.core import head

    tab = head.expression_table(rec)
    eyes = Eyes(hm)
    off = copy.copy(hm)
    off._eyes = None
    neutral, blink, inside, inside_off, poke_off = [], [], 0, 0, []
    for i, X in enumerate(heldout_recon):
        (hv, ev), (bv, bev) = _states(hm, tab, X)
        s0, s1 = eyes.showing(hv, ev), eyes.showing(bv, bev)
        neutral.append(max(v[0] for v in s0.values()))
        blink.append(max(v[0] for v in s1.values()))
        inside += sum(v[1] for v in s0.values())
        if i % 3 == 0:
            (hv, ev), (bv, bev) = _states(off, tab, X)
            o0, o1 = eyes.showing(hv, ev), eyes.showing(bv, bev)
            inside_off += sum(v[1] for v in o0.values()) * 3
            poke_off.append(max(max(v[0] for v in o0.values()), max(v[0] for v in o1.values())))
    assert len(neutral) == 30 and max(neutral) <= 2, neutral
    assert max(blink) == 0, blink
    assert max(poke_off) >= 10, poke_off
    assert inside >= 0.9 * inside_off, (inside, inside_off)


def test_eyes_move_rigidly_and_not_on_the_neutral_base(hm, heldout_recon):
    """The seating is a translation along z per eye; on the unmorphed head it is under 1 mm."""
    off = copy.copy(hm)
    off._eyes = None
    src = {"eyes": "HighPolyEyes"}
    for X in (hm.x0_face, heldout_recon[4]):
        a = hm.parts_vertices(hm.solve(X), src)["eyes"]
        b = off.parts_vertices(off.solve(X), src)["eyes"]
        d = a - b
        for side in (a[:, 0] > 0, a[:, 0] < 0):
            assert np.abs(d[side][:, :2]).max() < 1e-9
            assert np.ptp(d[side][:, 2]) < 1e-4   # the proxy weights sum to 1 +- 1e-5
        if X is hm.x0_face:
            assert np.abs(d[:, 2]).max() < 1.0
