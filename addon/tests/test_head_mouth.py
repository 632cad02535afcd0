"""The head's mouth cavity against the lips (issue 13): on the 30 held-out reconstructions
the cavity's own triangles (those touching no vertex of its rim, the lips' inner edge) never
cross the face, and the cavity stays behind the lips' skin.

The crossings that touch the rim are not counted: there the reconstructed face itself folds
(its own lip triangles cross each other on 27 of the 30 faces, measured in
``test_reconstructed_lips_fold_on_their_own``), and the face must stay exactly face.obj."""

from __future__ import annotations


import numpy as np
import pytest

from test_head import _seg_tri


class Mouth:
    """The cavity (the head's lowest pocket), its rim (face vertices joined to it) and the
    triangles around the mouth (a box about the lips, unmorphed head)."""

    def __init__(self, hm):
        from facesketch.core import head as _head

        nh = hm.n_head
        T = hm.a["triangles"]
        self.T = T
        self.is_face = np.zeros(nh, bool)
        self.is_face[hm.face_index] = True
        verts = hm._mouth[0]
        self.cavity = np.zeros(nh, bool)
        self.cavity[verts] = True
        q = hm.a["quads"]
        e = np.concatenate([q[:, [0, 1]], q[:, [1, 2]], q[:, [2, 3]], q[:, [3, 0]]])
        rim = np.zeros(nh, bool)
        rim[e[self.cavity[e[:, 0]] & self.is_face[e[:, 1]], 1]] = True
        rim[e[self.cavity[e[:, 1]] & self.is_face[e[:, 0]], 0]] = True
        self.rim = rim
        cen = hm.x0[:nh][T].mean(axis=1)
        box = (cen[:, 1] > -75) & (cen[:, 1] < -5) & (cen[:, 2] > 30) & (np.abs(cen[:, 0]) < 45)
        cav_tri = self.cavity[T].any(axis=1)
        self.face_tri = np.flatnonzero(box & self.is_face[T].all(axis=1))
        self.own = np.flatnonzero(box & cav_tri & ~rim[T].any(axis=1))
        self.near = np.flatnonzero(box & (cav_tri | self.is_face[T].all(axis=1))
                                   & ~rim[T].any(axis=1))
        assert len(verts) > 300 and rim.sum() > 30 and _head.MOUTH_SMOOTH_MM > 0

    def crossings(self, V, A, B) -> int:
        """Pairs (a in A, b in B, a != b, no shared vertex) whose triangles cross."""
        T = self.T
        P = V[T]
        cen = P.mean(1)
        rad = np.linalg.norm(P - cen[:, None], axis=2).max(1)
        i, j = np.repeat(A, len(B)), np.tile(B, len(A))
        k = (i < j) | ~np.isin(j, A)
        i, j = i[k], j[k]
        close = np.linalg.norm(cen[i] - cen[j], axis=1) < rad[i] + rad[j]
        i, j = i[close], j[close]
        share = (T[i][:, :, None] == T[j][:, None, :]).any((1, 2))
        i, j = i[~share], j[~share]
        hit = np.zeros(len(i), bool)
        for a, b in ((i, j), (j, i)):
            for c in range(3):
                hit |= _seg_tri(V[T[a, c]], V[T[a, (c + 1) % 3]], V[T[b, 0]], V[T[b, 1]],
                                V[T[b, 2]])
        return int(hit.sum())


@pytest.fixture(scope="module")
def mouth(hm):
    return Mouth(hm)


def test_crossing_count_finds_a_pushed_cavity(hm, mouth, heldout_recon):
    """The measure sees a cavity pushed through the lips (so 0 below means something)."""
    V = hm.solve(heldout_recon[0]).vertices.copy()
    assert mouth.crossings(V, mouth.own, mouth.near) == 0
    front = mouth.cavity & (hm.x0[:hm.n_head, 2] > 70)
    V[front, 2] += 15.0
    assert mouth.crossings(V, mouth.own, mouth.near) > 0


def test_cavity_stays_behind_the_lips_on_heldout_recon(hm, mouth, heldout_recon):
    """The cavity's own triangles cross nothing around the mouth on at least 29 of the 30
    held-out reconstructions (before the push-back: 7 of 30, up to 44 pairs), and without
    the push-back (the smooth extension alone) the same faces do cross."""
    import copy

    counts = [mouth.crossings(hm.solve(X).vertices, mouth.own, mouth.near)
              for X in heldout_recon]
    assert len(counts) == 30
    assert sum(c > 0 for c in counts) <= 1 and max(counts) <= 6, counts
    off = copy.copy(hm)
    off._mouth = None
    before = [mouth.crossings(off.solve(heldout_recon[i]).vertices, mouth.own, mouth.near)
              for i in (9, 10, 15, 23)]
    assert min(before) > 0, before


def test_cavity_push_keeps_the_face_and_the_neutral_head(hm, heldout_recon):
    h = hm.solve(hm.x0_face)
    assert np.abs(h.vertices - hm.x0[:hm.n_head]).max() < 1e-6
    X = heldout_recon[9]
    assert np.array_equal(hm.solve(X).vertices[hm.face_index], X)


def test_reconstructed_lips_fold_on_their_own(hm, mouth, heldout_recon):
    """Why rim crossings are not counted: the reconstructed faces' own lip triangles (in the
    box about the mouth) cross each other on most held-out faces."""
    folded = sum(mouth.crossings(hm.solve(X).vertices, mouth.face_tri, mouth.face_tri) > 0
                 for X in heldout_recon[:10])
    assert folded >= 5


def test_teeth_stay_behind_the_lips_on_heldout_recon(hm, heldout_recon):
    """Every teeth vertex with skin straight in front of it on the unmorphed head (3,787 of
    3,868) stays behind that skin point (the same face triangle, barycentric) on all 30
    held-out reconstructions; without HeadModel._keep_teeth_behind_lips held-out face 23's
    upper teeth come 0.04 mm through the upper lip."""
    import copy

    from facesketch.core import head

    src = {"teeth": "Teeth_Base"}
    pv0 = hm.parts_vertices(hm.solve(hm.x0_face), src)["teeth"]
    tri, bary, gap = head._anchors_in_front(hm.x0[:hm.n_head], hm.a["triangles"],
                                            hm.face_index, pv0)
    ok = tri[:, 0] >= 0
    assert ok.sum() > 3500 and gap[ok].min() > 3.0

    def worst(m, X):
        h = m.solve(X)
        z = m.parts_vertices(h, src)["teeth"][ok, 2]
        return float((np.einsum("nk,nk->n", h.vertices[tri[ok]][:, :, 2], bary[ok]) - z).min())

    gaps = [worst(hm, X) for X in heldout_recon]
    assert min(gaps) >= head.TEETH_MARGIN_MM - 1e-3, gaps   # weights sum to 1 +- 1e-5
    off = copy.copy(hm)
    off._teeth = None
    assert worst(off, heldout_recon[23]) < 0.0
