"""The full head (issue 13): the reconstructed face stitched into MakeHuman's hm08 head and
neck, with its parts (eyes, eyebrows, eyelashes, teeth, tongue) and the head texture. bpy-free.

Geometry (:class:`HeadModel`). The head is the hm08 ``body`` group cut at a neck line (the plane
y = :data:`NECK_CUT_DM`, every quad with all four corners above it), in ascending hm08 vertex
order, so MakeHuman / MPFB2 rigs and weights apply. It is closed but for the neck: hm08's own
eye sockets and mouth cavity lie behind the face's eye and mouth openings, and the eyes and
teeth/tongue proxies sit in them. Given the reconstructed face X (template order, mm):

1. the MakeHuman macro and face-modifier targets (plus translation, a uniform scale and a
   linearised rotation) are fitted to X - X0 on the face by ridge-regularised least squares;
2. every head and helper vertex gets the fitted targets' shape;
3. the face keeps X exactly, and the residual X - fit on the face's outer rings is carried over
   the rest of the head by a biharmonic extension (zero at the neck cut) with a C1 term at the
   border (:data:`facesketch.building.head_assets.SEAM_WEIGHT`), so the seam is smooth;
4. the helper geometry the proxies hang on (helper-l/r-eye, eyelashes, teeth, tongue) follows
   rigidly (eyes, teeth, tongue: the mean residual around them) or locally (eyelashes);
5. three clamps keep what lies behind the face's openings behind it (on reconstructions whose
   lips or lids moved more than their rims): the mouth cavity keeps its depth behind the skin
   in front of it (:meth:`HeadModel._keep_cavity_behind_lips`), each eyeball moves straight
   back until the skin around its opening is outside it (:meth:`HeadModel._seat_eyes`), and
   the teeth stay behind the lips (:meth:`HeadModel._keep_teeth_behind_lips`). Their tables
   are made from the unmorphed head when the model loads (about 0.1 s); together they add
   about 0.3 ms to a solve.

Steps 1-4 are linear in X and are precomputed at build time
(:func:`facesketch.building.head_assets.build_assets`, scipy) as a few
dense matrices in the model bundle; at run time a head is three matrix products (numpy only).

Parts. MakeHuman's proxy rule (``<name>.fit.json``): vertex[i] = sum_k w[i][k] *
base[ref[i][k]] + offsets[i] on the morphed hm08 mesh. Eyes: HighPolyEyes with one of the nine
iris textures (:data:`IRISES`). Eyebrows: 001, 006 or 010, alpha cards whose colour is the
skin tone darkened (:func:`brow_tint`) and whose alpha is boosted (:func:`brow_texture`).
Eyelashes 01, teeth, tongue. :func:`part_sources` names the proxies and textures for a choice
of iris and brows; :meth:`HeadModel.parts_vertices` fits several parts in one go.

Texture (:class:`HeadTexturer`). The MakeHuman skin of the face texture's base subject (the
same skins, age blend and tone the face texture comes from), in hm08's body UV layout at the
output size, tinted so its mean colour around the face matches the face texture's, and the
face texture Poisson-blended into it over the face region (no seam).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import options as _options

#: The neck line: hm08 body quads with every corner above this height (decimetres) are kept.
NECK_CUT_DM = 5.9
#: The proxies (kind -> MakeHuman proxy name(s)); eyebrows has a choice of three.
PROXIES = {"eyes": ("HighPolyEyes",), "eyebrows": ("eyebrow001", "eyebrow006", "eyebrow010"),
           "eyelashes": ("Eyelashes01",), "teeth": ("Teeth_Base",), "tongue": ("tongue01",)}
PARTS = ("eyes", "eyebrows", "eyelashes", "teeth", "tongue")
IRISES = _options.IRIS.words              # the option words: registered in options.py
DEFAULT_IRIS = _options.IRIS.default
EYEBROW_STYLES = _options.EYEBROWS.words
DEFAULT_EYEBROWS = _options.EYEBROWS.default
OUTPUTS = _options.OUTPUT.words
#: Format version of the head assets in the bundle (head/head.npz, head/parts/*.npz).
ASSET_VERSION = 1
#: Eyebrow colour: the skin tone's colour times this (a darker brow of the same hue).
BROW_DARKEN = 0.25
#: Head vertices (nearest on the unmorphed head) each eyelash helper follows in an expression.
LASH_NEIGHBOURS = 4
#: The eyebrow card's alpha is multiplied by this (clipped at 1) in the written texture.
BROW_ALPHA_GAIN = 2.5
#: ... and its hairs thickened (a 3x3 maximum filter, at most BROW_MAX_GROW times) until its
#: mean alpha over the card's UV box reaches this: style 006's sparse hairs gave 0.058 there
#: (001: 0.19, 010: 0.18), so it rendered faint; three passes give it 0.115.
BROW_MIN_ALPHA = 0.1
BROW_MAX_GROW = 3
#: Hue rotation (degrees, about RGB's grey axis) of an iris texture's iris, weighted by its
#: saturation so the white sclera keeps its colour: MakeHuman's brown_eye.png is a red brown
#: (mean iris hue 12 degrees, its dark ring 9), a brown iris is 25-35 degrees.
IRIS_HUE_SHIFT = {"brown": 20.0}


from .bundle import BundleError


class HeadAssetsMissing(BundleError):
    """The bundle has no (complete) head assets; the message names the file."""


# ============================================================================================
# Run time (numpy only)
# ============================================================================================

#: head.npz arrays: name -> (dtype kind, ndim); shapes are cross-checked in _validate_head.
_HEAD_ARRAYS = {"format_version": ("i", 1), "hm08": ("i", 1), "n_head": ("i", 1),
                "face_index": ("i", 1), "rest_index": ("i", 1), "x0": ("f", 2),
                "fit_p": ("f", 2), "fit_q_other": ("f", 2), "fit_q_ring": ("f", 2), "ext": ("f", 2), "ext_cols": ("i", 1),
                "quads": ("i", 2), "quad_uv": ("i", 2), "uv": ("f", 2), "triangles": ("i", 2),
                "triangle_uv": ("i", 2), "fit_filter": ("f", 1), "seam_vertices": ("i", 1),
                "seam_incidence": ("i", 2), "seam_outer": ("i", 1), "neck": ("i", 1)}
_PART_ARRAYS = {"format_version": ("i", 1), "ref": ("i", 2), "weights": ("f", 2),
                "offsets_mm": ("f", 2), "uv": ("f", 2), "face_sizes": ("i", 1),
                "face_vertices": ("i", 1), "face_uv": ("i", 1)}


def _load_npz(path: Path, spec: dict) -> dict:
    """An npz of plain arrays (no pickles), every listed array present with its kind and rank,
    finite; BundleError-style ValueError naming the file otherwise."""
    if not path.is_file():
        raise HeadAssetsMissing(f"{path}: missing from the model bundle (head output needs it; "
                                "rebuild with tools/facesketch build-model)")
    try:
        with np.load(path, allow_pickle=False) as z:
            out = {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001 - zip/format errors of a crafted file
        raise BundleError(f"{path}: not a readable head asset file ({type(exc).__name__}: "
                         f"{exc})") from None
    for name, (kind, ndim) in spec.items():
        a = out.get(name)
        if a is None:
            raise BundleError(f"{path}: lacks the array {name!r}")
        if a.dtype.kind not in (("i", "u") if kind == "i" else ("f",)) or a.ndim != ndim:
            raise BundleError(f"{path}: array {name!r} is {a.dtype} with {a.ndim} dimensions")
        if kind == "f" and not np.isfinite(a).all():
            raise BundleError(f"{path}: array {name!r} has non-finite values")
    v = out["format_version"]
    if v.shape != (1,) or int(v[0]) != ASSET_VERSION:
        raise BundleError(f"{path}: head asset format version {v.tolist()}, this FaceSketch "
                         f"reads version {ASSET_VERSION}; rebuild the model bundle")
    return out


def _check(cond: bool, path: Path, what: str) -> None:
    if not cond:
        raise BundleError(f"{path}: {what}")


def _in_range(a: np.ndarray, n: int) -> bool:
    return a.size == 0 or (int(a.min()) >= 0 and int(a.max()) < n)


@dataclass
class Part:
    """A fitted proxy: vertices (mm, model frame), polygon faces (sizes + flat vertex / uv
    indices), UVs, its texture file in the bundle and the material's settings."""

    kind: str
    name: str
    vertices: np.ndarray
    uv: np.ndarray
    face_sizes: np.ndarray
    face_vertices: np.ndarray
    face_uv: np.ndarray
    texture: Path
    alpha: bool = False
    tint: tuple | None = None


@dataclass
class Head:
    """A head: hm08 vertices (ascending hm08 order, mm), its quads/triangles and UVs, the
    helper vertices the parts hang on, and what was done."""

    vertices: np.ndarray          # #H by 3
    hm08_vertices: np.ndarray     # #H
    quads: np.ndarray             # #Q by 4 (into vertices)
    quad_uv: np.ndarray           # #Q by 4 (into uv)
    uv: np.ndarray                # #U by 2 (hm08 body UV layout)
    triangles: np.ndarray         # #T by 3
    face_index: np.ndarray        # template vertex k is vertices[face_index[k]]
    all_vertices: np.ndarray      # head + helpers (the proxies' reference vertices)
    info: dict


class HeadModel:
    """The head assets of a model bundle, validated when loaded; ``solve`` makes a head from a
    face in a few milliseconds (matrix products)."""

    def __init__(self, bundle, template_vertices: int):
        self.bundle = bundle
        files = bundle.head_files()          # BundleError / HeadAssetsMissing naming the file
        path = files["head"]
        a = _load_npz(path, _HEAD_ARRAYS)
        nh = int(a["n_head"][0]) if a["n_head"].shape == (1,) else -1
        n_all = len(a["hm08"])
        nf = template_vertices
        _check(0 < nh <= n_all and a["x0"].shape == (n_all, 3), path, "vertex counts disagree")
        _check(a["face_index"].shape == (nf,) and _in_range(a["face_index"], nh)
               and len(np.unique(a["face_index"])) == nf, path,
               f"face_index is not {nf} distinct head vertices")
        rest = a["rest_index"]
        _check(rest.shape == (nh - nf,) and _in_range(rest, nh)
               and not np.isin(rest, a["face_index"]).any(), path,
               "rest_index is not the head vertices outside the face")
        _check(np.all(np.diff(a["hm08"][:nh]) > 0) and _in_range(a["hm08"], 1 << 20), path,
               "the head's hm08 indices are not ascending")
        r = a["fit_p"].shape[0]
        nu = len(a["ext_cols"])
        _check(a["fit_p"].shape == (r, 3 * nf) and a["fit_q_other"].shape == (3 * (n_all - nf), r)
               and a["fit_q_ring"].shape == (3 * nu, r), path, "fit matrices have the wrong shapes")
        _check(a["ext"].shape == (n_all - nf, nu) and _in_range(a["ext_cols"], nf), path,
               "extension matrix has the wrong shape")
        _check(a["quads"].shape[1:] == (4,) and _in_range(a["quads"], nh)
               and a["quad_uv"].shape == a["quads"].shape and a["uv"].shape[1:] == (2,)
               and _in_range(a["quad_uv"], len(a["uv"])), path, "bad head quads or UVs")
        _check(a["triangles"].shape[1:] == (3,) and _in_range(a["triangles"], nh)
               and a["triangle_uv"].shape == a["triangles"].shape
               and _in_range(a["triangle_uv"], len(a["uv"])), path, "bad head triangles")
        nb = len(a["seam_vertices"])
        inc = a["seam_incidence"]
        _check(a["fit_filter"].shape == (r,) and _in_range(a["seam_vertices"], nh)
               and a["seam_outer"].shape == (nb,) and inc.shape[1:] == (3,)
               and _in_range(inc[:, 0], nb) and _in_range(inc[:, 1], len(a["triangles"]))
               and _in_range(inc[:, 2], 2), path, "bad seam tables")
        self.a = a
        self.path = path
        self.n_head = nh
        self.n_face = nf
        self.x0 = a["x0"]
        self.face_index = a["face_index"]
        self.rest_index = a["rest_index"]
        self.other = np.r_[rest, np.arange(nh, n_all)]       # rows of ext, in order
        # float32 products: ~2x faster, errors far below 0.01 mm on these magnitudes
        self.fit_p = np.ascontiguousarray(a["fit_p"], np.float32)
        self.fit_q_other = np.ascontiguousarray(a["fit_q_other"], np.float32)
        self.fit_q_ring = np.ascontiguousarray(a["fit_q_ring"], np.float32)
        self.ext = np.ascontiguousarray(a["ext"], np.float32)
        # the fitted targets' shape on the other vertices minus the extension of their ring
        # residual (solve's Q), in float64 then float32
        r3 = a["fit_q_ring"].astype(np.float64).reshape(nu, 3, r)
        self.fit_q_fold = np.ascontiguousarray(
            (a["fit_q_other"].astype(np.float64).reshape(-1, 3, r)
             - np.einsum("ij,jkr->ikr", a["ext"].astype(np.float64), r3)).reshape(-1, r),
            np.float32)
        self.ext_cols = a["ext_cols"]
        self.x0_face = self.x0[self.face_index]
        self.x0_ring = self.x0_face[self.ext_cols]
        self.x0_other = self.x0[self.other]
        self._parts: dict[str, dict] = {}
        self._mouth = _mouth_rule(self.x0[:nh], a["quads"], a["triangles"], self.face_index,
                                  a["neck"])

    # ---- geometry
    def solve(self, face_vertices: np.ndarray, info: bool = True) -> Head:
        """The head for a face (template order, mm). The face region equals it exactly.
        ``info=False`` (live re-solves) skips the residual RMS and the timing in ``Head.info``.

        The rest is x0 + Q z + E (X_ring - x0_ring) with z = fit_p (X - x0_face): Q is
        ``fit_q_other`` minus the extension of the fitted targets' ring residual (``ext`` times
        ``fit_q_ring``), folded in when loaded, so a solve is three float32 products; then the
        cavity, eye and teeth clamps (module doc, step 5)."""
        t = time.perf_counter()
        X = np.asarray(face_vertices, np.float64)
        if X.shape != (self.n_face, 3) or not np.isfinite(X).all():
            raise ValueError(f"face vertices must be a finite {self.n_face} by 3 array")
        z = self.fit_p @ (X - self.x0_face).ravel().astype(np.float32)
        d = (X[self.ext_cols] - self.x0_ring).astype(np.float32)
        ext = self.ext
        other = (self.fit_q_fold @ z).reshape(-1, 3).astype(np.float64)
        other += self.x0_other
        for k in range(3):           # three mat-vecs: ~2x faster than one product with 3 columns
            other[:, k] += ext @ np.ascontiguousarray(d[:, k])
        allv = np.empty_like(self.x0)
        allv[self.face_index] = X
        allv[self.other] = other
        self._keep_cavity_behind_lips(allv)
        self._seat_eyes(allv)
        self._keep_teeth_behind_lips(allv)
        a = self.a
        meta = {}
        if info:
            resid = d - (self.fit_q_ring @ z).reshape(-1, 3)
            meta = {"border_residual_rms_mm":
                    round(float(np.sqrt((resid.astype(np.float64) ** 2).sum(1).mean())), 4),
                    "solve_ms": round((time.perf_counter() - t) * 1000.0, 3)}
        return Head(vertices=allv[:self.n_head], hm08_vertices=a["hm08"][:self.n_head],
                    quads=a["quads"], quad_uv=a["quad_uv"], uv=a["uv"],
                    triangles=a["triangles"], face_index=self.face_index, all_vertices=allv,
                    info=meta)

    def _keep_cavity_behind_lips(self, allv: np.ndarray) -> None:
        """The mouth cavity kept behind the lips (in place on ``allv``; :func:`_mouth_rule`).

        Each cavity vertex v has an anchor: the point of the face surface straight in front of
        it (+z) on the unmorphed head, at depth g0 (barycentric on one face triangle). The
        smooth extension carries the cavity by its rim (the lips' inner edge), which moves far
        less than the lips' front on thin-lipped faces, so the cavity came through the lips.
        Here v's depth is kept: dz = min(0, z_anchor(X) - g0 - z_v), then dz = min(dz, K dz)
        with K a normalised Gaussian (:data:`MOUTH_SMOOTH_MM`) over the cavity, so the
        vertices next to a pushed one go back with it (no crease). Only z changes; the rim
        (face) does not move. About 0.05 ms."""
        m = self._mouth
        if m is None:
            return
        verts, tri, bary, g0, anchored, K = m
        za = np.einsum("ak,ak->a", allv[tri, 2], bary)
        dz = np.zeros(len(verts))
        dz[anchored] = np.minimum(0.0, za - g0 - allv[verts[anchored], 2])
        nz = np.flatnonzero(dz)
        if len(nz):
            np.minimum(dz, K[:, nz] @ dz[nz], out=dz)
            allv[verts, 2] += dz

    def _eye_rule(self):
        """Per eye (+x, -x): the helper rows (into ``all_vertices``) the eyeball hangs on, the
        eyeball's rows in the eyes proxy, and the skin vertices around its opening (face
        vertices :data:`EYE_SKIN_RINGS` rings out from the socket's rim). None when the
        bundle has no eyes proxy or no sockets (the eyes are then left where they hang)."""
        if "_eyes" not in self.__dict__:
            self._eyes = None
            try:
                ref = self.part_assets(PROXIES["eyes"][0])["ref"]
            except (HeadAssetsMissing, BundleError):
                return None
            nh = self.n_head
            q = self.a["quads"]
            e = np.concatenate([q[:, [0, 1]], q[:, [1, 2]], q[:, [2, 3]], q[:, [3, 0]]])
            is_face = np.zeros(nh, bool)
            is_face[self.face_index] = True
            lab = _components(nh, e[(~is_face[e]).all(axis=1)])
            outer = np.bincount(lab[self.a["neck"]]).argmax()
            x0 = self.x0[:nh]
            side_of_vertex = np.sign(self.x0[ref[:, 0], 0])
            pa = self.part_assets(PROXIES["eyes"][0])
            wts, off = pa["weights"], pa["offsets_mm"]
            ev0 = np.einsum("nk,nkd->nd", wts, self.x0[ref]) + off
            rules = []
            for side in (1.0, -1.0):
                socket = ~is_face & (lab != outer) & (np.sign(x0[:, 0]) == side) & (x0[:, 1] > 0)
                if not socket.any():
                    return None
                ring = socket.copy()
                dist = np.full(nh, -1)
                for k in range(max(EYE_SKIN_RINGS) + 1):
                    grow = np.zeros(nh, bool)
                    grow[e[ring[e[:, 0]], 1]] = True
                    grow[e[ring[e[:, 1]], 0]] = True
                    new = grow & is_face & ~ring
                    dist[new] = k
                    ring |= new
                rows = np.flatnonzero(side_of_vertex == side)
                helpers = np.unique(ref[rows])
                skin = np.flatnonzero(np.isin(dist, EYE_SKIN_RINGS))
                # the eyeball's support along the skin's directions is reached on a few of its
                # vertices: those among the EYE_SUPPORT_K furthest along each direction (from
                # the helpers' centroid, on the unmorphed head) are the ones checked
                e0 = ev0[rows]
                c0 = 0.5 * (e0.min(axis=0) + e0.max(axis=0))     # the eyeball's box centre
                u0 = x0[skin] - c0
                u0 /= np.linalg.norm(u0, axis=1, keepdims=True)
                proj = (ev0[rows] - c0) @ u0.T
                top = np.argsort(-proj, axis=0, kind="stable")[:EYE_SUPPORT_K].ravel()
                cand = np.unique(top)                            # into rows
                flat = (3 * ref[rows][:, :, None] + np.arange(3)).reshape(len(rows), -1)
                rules.append((helpers, flat, wts[rows], off[rows], skin, cand))
            sl, n = [], np.zeros(3, int)
            for r in rules:               # both eyes' arrays stacked, with each one's slices
                m = (len(r[0]), len(r[1]), len(r[4]))
                sl.append(tuple(slice(n[k], n[k] + m[k]) for k in range(3)))
                n += m
            self._eyes = tuple(np.concatenate([r[k] for r in rules]) for k in (0, 1, 2, 3, 4)) \
                + (sl, [r[5] for r in rules], _eye_batch(rules, sl))
        return self._eyes

    def _seat_eyes(self, allv: np.ndarray) -> None:
        """Each eyeball moved straight back (-z, rigidly) just far enough that the skin around
        its opening stays outside it (in place on ``allv``'s eye helpers).

        The eyeballs hang on helpers that follow the mean residual around them, while the
        lids follow the face: on reconstructions the eyeballs came through the skin at the
        eye corners (and through the closed lid of eyeBlink). For skin vertex s (the
        :data:`EYE_SKIN_RINGS` rings around the opening; the lid margin itself rests on the
        eye) at w = s - c from the eyeball's centre c (its bounding box's), u = w / |w|,
        the eyeball's extent along u is its support h(u) = max_i (e_i - c) . u (over the
        vertices :meth:`_eye_rule` keeps, those that reach it); s is outside the
        (convex) eyeball once |w + t e_z| >= h(u) + :data:`EYE_MARGIN_MM`, i.e. for t at
        least -w_z + sqrt(w_z^2 - |w|^2 + R^2). The eye moves by the largest of these (a
        negative one brings it forward, so it stays against the lids and fills the
        opening). About 0.05 ms for both eyes."""
        rules = self._eye_rule()
        if rules is None:
            return
        helpers, flat, wts, off, skin, sl, cands, batch = rules
        E = np.einsum("nk,nkd->nd", wts, np.take(allv.reshape(-1), flat).reshape(-1, 3, 3))
        E += off
        if batch is not None:  # both eyes in one pass (same counts): ~3x fewer numpy calls
            ne, cand_rows, skin2, h_eye = batch
            Et = np.ascontiguousarray(E.T).reshape(3, 2, ne)  # contiguous: 20x faster min
            c = 0.5 * (Et.min(axis=2) + Et.max(axis=2)).T                 # 2 x 3
            w = allv[skin2] - c[:, None, :]                               # 2 x S x 3
            d2 = np.einsum("eij,eij->ei", w, w)
            u = w / np.sqrt(np.maximum(d2, 1e-18))[:, :, None]
            ec = E[cand_rows] - c[:, None, :]                             # 2 x C x 3
            R = np.matmul(ec, u.transpose(0, 2, 1)).max(axis=1) + EYE_MARGIN_MM
            disc = w[:, :, 2] ** 2 - d2 + R * R
            ok = disc >= 0.0
            t = np.where(ok, np.sqrt(np.where(ok, disc, 0.0)) - w[:, :, 2], -np.inf).max(axis=1)
            t[~ok.any(axis=1)] = 0.0
            allv[helpers, 2] -= t[h_eye]
            return
        for (hs, es, ss), cand in zip(sl, cands):  # per eye: its helpers', vertices', skin's
            Ee = E[es]
            c = 0.5 * (Ee.min(axis=0) + Ee.max(axis=0))
            w = allv[skin[ss]] - c
            d2 = np.einsum("ij,ij->i", w, w)
            u = w / np.sqrt(np.maximum(d2, 1e-18))[:, None]
            R = ((Ee[cand] - c) @ u.T).max(axis=0) + EYE_MARGIN_MM
            disc = w[:, 2] ** 2 - d2 + R * R
            ok = disc >= 0.0
            if ok.any():
                allv[helpers[hs], 2] -= float((np.sqrt(disc[ok]) - w[ok, 2]).max())

    def _teeth_rule(self):
        """Per rigid piece of the teeth proxy (upper, lower: the helper groups its vertices
        hang on): the helper rows, and for the :data:`TEETH_ANCHORS` teeth vertices with
        the least skin in front of them on the unmorphed head, their flat reference indices
        and weights (the proxy rule), the face triangle straight in front (+z) and the
        barycentrics there. None without a teeth proxy."""
        if "_teeth" not in self.__dict__:
            self._teeth = None
            try:
                a = self.part_assets(PROXIES["teeth"][0])
            except (HeadAssetsMissing, BundleError):
                return None
            ref, w = a["ref"], a["weights"]
            used = np.unique(ref[w != 0])
            edges = np.concatenate([ref[:, [0, 1]], ref[:, [1, 2]]])
            lab = _components(len(self.x0), edges)
            v = np.einsum("nk,nkd->nd", w, self.x0[ref]) + a["offsets_mm"]
            tri, bary, gap = _anchors_in_front(self.x0[:self.n_head], self.a["triangles"],
                                               self.face_index, v)
            pieces = []
            for c in np.unique(lab[used]):
                helpers = used[lab[used] == c]
                rows = np.flatnonzero((lab[ref[:, 0]] == c) & (tri[:, 0] >= 0))
                rows = rows[np.argsort(gap[rows], kind="stable")[:TEETH_ANCHORS]]
                flat = (3 * ref[rows][:, :, None] + np.arange(3)).reshape(len(rows), -1)
                pieces.append((helpers, flat, w[rows], a["offsets_mm"][rows], tri[rows],
                               bary[rows]))
            self._teeth = pieces
            self._teeth_batch = _teeth_batch(pieces) if pieces else None
        return self._teeth

    def _keep_teeth_behind_lips(self, allv: np.ndarray) -> None:
        """Each rigid piece of the teeth moved straight back (-z) just far enough that its
        anchored vertices stay :data:`TEETH_MARGIN_MM` behind the face surface in front of
        them (in place on ``allv``'s teeth helpers; a piece already behind is not moved)."""
        pieces = self._teeth_rule()
        if not pieces:
            return
        b = self.__dict__.get("_teeth_batch")
        if b is not None and b[0] is pieces:  # all the pieces in one pass
            _p, flat_z, w, off_z, tri_z, bary, starts, helpers, piece = b
            av = allv.reshape(-1)
            z = np.einsum("nk,nk->n", w, np.take(av, flat_z)) + off_z
            za = np.einsum("nk,nk->n", np.take(av, tri_z), bary)
            t = np.maximum.reduceat(z - za, starts) + TEETH_MARGIN_MM
            np.maximum(t, 0.0, out=t)
            allv[helpers, 2] -= t[piece]
            return
        for helpers, flat, w, off, tri, bary in pieces:
            z = np.einsum("nk,nk->n", w, np.take(allv.reshape(-1), flat)[:, 2::3]) + off[:, 2]
            za = np.einsum("nk,nk->n", allv[tri, 2], bary)
            t = float((z - za).max()) + TEETH_MARGIN_MM
            if t > 0.0:
                allv[helpers, 2] -= t

    # ---- parts
    def part_assets(self, name: str) -> dict:
        if name not in self._parts:
            files = self.bundle.head_files()
            path = files["parts"].get(name)
            if path is None:
                raise HeadAssetsMissing(f"{self.bundle.manifest_path}: lists no proxy {name!r}")
            a = _load_npz(path, _PART_ARRAYS)
            n = a["ref"].shape[0]
            _check(a["ref"].shape == (n, 3) and _in_range(a["ref"], len(self.x0))
                   and a["weights"].shape == (n, 3) and a["offsets_mm"].shape == (n, 3), path,
                   "bad proxy fitting arrays")
            fs_, fv, fu = a["face_sizes"], a["face_vertices"], a["face_uv"]
            _check(fs_.size > 0 and int(fs_.min()) >= 3 and int(fs_.sum()) == len(fv) == len(fu)
                   and _in_range(fv, n) and a["uv"].shape[1:] == (2,)
                   and _in_range(fu, len(a["uv"])), path, "bad proxy faces")
            self._parts[name] = a
        return self._parts[name]

    def part(self, head: Head, kind: str, name: str, texture: str, alpha: bool = False,
             tint=None) -> Part:
        a = self.part_assets(name)
        tex = self.bundle.head_files()["textures"].get(f"{name}/{texture}")
        if tex is None or not tex.is_file():
            raise HeadAssetsMissing(f"{self.bundle.root / 'head' / 'parts' / name / texture}: "
                                    "missing from the model bundle")
        v = np.einsum("nk,nkd->nd", a["weights"], head.all_vertices[a["ref"]]) + a["offsets_mm"]
        return Part(kind, name, v, a["uv"], a["face_sizes"], a["face_vertices"], a["face_uv"],
                    tex, alpha, tint)

    def _parts_rule(self, names: tuple) -> tuple:
        """The proxy rules of these proxies stacked (cached per tuple of proxy names): the
        flat indices of every reference coordinate into ``all_vertices.ravel()`` (#V*9), the
        weights as #V x 1 x 3, the offsets and each proxy's row slice."""
        cache = self.__dict__.setdefault("_rules", {})
        if names not in cache:
            refs, ws, offs, slices, n = [], [], [], [], 0
            for name in names:
                a = self.part_assets(name)
                refs.append(a["ref"])
                ws.append(a["weights"])
                offs.append(a["offsets_mm"])
                slices.append(slice(n, n + len(a["ref"])))
                n += len(a["ref"])
            ref = np.concatenate(refs).astype(np.intp)
            flat = np.ascontiguousarray((3 * ref[:, :, None] + np.arange(3)).reshape(-1))
            w = np.ascontiguousarray(np.concatenate(ws)[:, None, :], np.float64)
            cache[names] = (flat, w, np.concatenate(offs), slices)
        return cache[names]

    def parts_vertices(self, head: Head, kinds) -> dict:
        """The fitted vertices (mm) of several parts at once: ``kinds`` maps a part kind to its
        proxy name, or to ``(proxy name, texture)`` as :func:`part_sources` gives; returns
        kind -> #V by 3 array (views into one array). Same values as ``part(...).vertices``,
        without the texture checks and Part objects: for live re-solves (one gather and one
        einsum for all the parts' vertices: 0.13 ms for the five parts, a batched 1x3 by 3x3
        matmul took 0.22)."""
        items = list(kinds.items())
        names = tuple(v if isinstance(v, str) else v[0] for _, v in items)
        flat, w, off, slices = self._parts_rule(names)
        g = np.take(np.asarray(head.all_vertices, np.float64).reshape(-1), flat)
        v = np.einsum("vk,vkd->vd", w[:, 0, :], g.reshape(-1, 3, 3))
        v += off
        return {kind: v[sl] for (kind, _), sl in zip(items, slices)}

    # ---- the parts' expressions
    def _lash_followers(self) -> tuple:
        """The helper vertices the eyelashes hang on and, for each, its
        :data:`LASH_NEIGHBOURS` nearest head vertices (on the unmorphed head, x0) with
        inverse-distance weights: the rule the expression table's build gives those helpers
        (``building.expression_table.HELPER_NEIGHBOURS``), replayed on the run-time deltas so
        the lashes take the lid closing that ``expressions.for_face`` adds for each face.
        (#L, (#L by k), (#L by k))"""
        cache = self.__dict__.get("_lash_rule")
        if cache is None:
            refs = np.unique(self.part_assets(PROXIES["eyelashes"][0])["ref"])
            helpers = refs[refs >= self.n_head]
            head = self.x0[:self.n_head]
            d = np.linalg.norm(self.x0[helpers][:, None, :] - head[None], axis=2)
            nn = np.argsort(d, axis=1, kind="stable")[:, :LASH_NEIGHBOURS]
            w = 1.0 / np.maximum(np.take_along_axis(d, nn, axis=1), 1e-3)
            cache = self._lash_rule = (helpers, nn, w / w.sum(axis=1, keepdims=True))
        return cache

    def parts_deltas(self, deltas: np.ndarray, kinds) -> dict:
        """The parts' expression deltas: MakeHuman's proxy rule (linear: the offsets cancel)
        applied to the head's deltas, so a part follows its expression as it follows the head:
        part(head + delta) - part(head) = sum_k w[i][k] * delta[ref[i][k]].

        ``deltas``: float [E, #all, 3] mm on ``Head.all_vertices`` (head + helpers), as
        ``expressions.for_face`` gives them; ``kinds`` as for :meth:`parts_vertices` (any
        keys: they are passed through). The
        eyelash helpers first take their nearest head vertices' deltas (:meth:`_lash_followers`:
        the lashes close with each face's lids); each eyeball keeps only its mean translation
        (rigid; ICT's expressions do not rotate the eyes, a rig does). Returns kind -> float32
        [E, #V_part, 3] mm in the part's vertex order."""
        d = np.array(deltas, np.float32)
        if d.ndim != 3 or d.shape[1:] != self.x0.shape:
            raise ValueError(f"deltas must be E by {len(self.x0)} by 3, got {d.shape}")
        helpers, nn, w = self._lash_followers()
        d[:, helpers] = np.einsum("lk,elkc->elc", w.astype(np.float32), d[:, nn])
        items = list(kinds.items())
        names = tuple(v if isinstance(v, str) else v[0] for _, v in items)
        flat, wr, _off, slices = self._parts_rule(names)
        g = d.reshape(len(d), -1)[:, flat].reshape(len(d), -1, 3, 3)
        out = np.matmul(wr.astype(np.float32)[None], g)[:, :, 0]
        res = {}
        for (kind, _), name, sl in zip(items, names, slices):
            v = out[:, sl]
            if name in PROXIES["eyes"]:
                side = self.x0[self.part_assets(name)["ref"][:, 0], 0] > 0
                v = v.copy()
                for s in (side, ~side):
                    v[:, s] = v[:, s].mean(axis=1, keepdims=True)
            res[kind] = np.ascontiguousarray(v)
        return res

    # ---- measures
    def fitted(self, face_vertices: np.ndarray) -> np.ndarray:
        """The head of the fitted MakeHuman targets alone (no residual): smooth, seamless by
        construction; the seam metric's reference."""
        X = np.asarray(face_vertices, np.float64)
        z = self.fit_p.astype(np.float64) @ (X - self.x0_face).ravel()
        allv = np.empty_like(self.x0)
        allv[self.face_index] = self.x0_face + (self.fit_p.T.astype(np.float64)
                                                @ (self.a["fit_filter"] * z)).reshape(-1, 3)
        allv[self.other] = self.x0_other + (self.fit_q_other.astype(np.float64) @ z).reshape(-1, 3)
        return allv[:self.n_head]

    def border_normal_jumps(self, vertices: np.ndarray) -> np.ndarray:
        """Per face-border vertex: the angle (degrees) between the area-weighted normal of its
        face triangles and that of its other head triangles."""
        t = self.a["triangles"]
        v = np.asarray(vertices, np.float64)
        n = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
        inc = self.a["seam_incidence"]
        nb = len(self.a["seam_vertices"])
        acc = np.zeros((2, nb, 3))
        np.add.at(acc, (inc[:, 2], inc[:, 0]), n[inc[:, 1]])
        a, b = acc[0], acc[1]
        c = (a * b).sum(1) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-24)
        return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))

    def seam(self, face_vertices: np.ndarray, head: Head | None = None) -> dict:
        """The seam the stitching adds: per face-border vertex, how much the jump in normal
        angle across the border (border_normal_jumps) differs from the same jump on the fitted
        MakeHuman head (fitted; the base mesh itself has jumps of up to 20 degrees there, it
        is a coarse mesh). Max over the outer border (forehead, temples, jaw) and over the eye
        and mouth rims (hidden by the eyes and lips)."""
        head = head or self.solve(face_vertices)
        d = np.abs(self.border_normal_jumps(head.vertices)
                   - self.border_normal_jumps(self.fitted(face_vertices)))
        outer = self.a["seam_outer"].astype(bool)
        raw = self.border_normal_jumps(head.vertices)
        return {"outer_max_deg": float(d[outer].max()), "outer_mean_deg": float(d[outer].mean()),
                "rims_max_deg": float(d[~outer].max()) if (~outer).any() else 0.0,
                "outer_raw_max_deg": float(raw[outer].max())}


#: The skin around an eye opening that must stay outside the eyeball (face rings counted from
#: the socket's rim, 0 being the lid margin, which rests on the eye) and its clearance (mm).
EYE_SKIN_RINGS = (1, 2, 3, 4)
EYE_MARGIN_MM = 0.2
#: Eyeball vertices kept per skin direction for its support (see HeadModel._eye_rule).
EYE_SUPPORT_K = 6
#: The teeth: how many of their vertices (those with the least skin in front on the unmorphed
#: head) are checked, and how far (mm) behind the skin they are kept.
TEETH_ANCHORS = 300
TEETH_MARGIN_MM = 0.5
#: Width (mm) of the Gaussian that spreads the mouth cavity's push-back over its neighbours.
MOUTH_SMOOTH_MM = 5.0


def _eye_batch(rules, sl):
    """``_seat_eyes``' tables for both eyes in one pass, when the two eyes have as many
    eyeball vertices, skin vertices and support candidates and disjoint helpers (the bundled
    HighPolyEyes): (vertices per eye, 2 x C rows of the candidates into the stacked eyeball
    vertices, 2 x S skin vertices, the eye (0, 1) of each helper); else None (per-eye loop)."""
    if len(rules) != 2:
        return None
    ne = {s[1].stop - s[1].start for s in sl}
    ns = {len(r[4]) for r in rules}
    nc = {len(r[5]) for r in rules}
    if len(ne) != 1 or len(ns) != 1 or len(nc) != 1 or \
            np.intersect1d(rules[0][0], rules[1][0]).size or sl[0][1].start != 0 \
            or sl[1][1].start != sl[0][1].stop:
        return None
    ne = ne.pop()
    cand_rows = np.stack([r[5] + k * ne for k, r in enumerate(rules)])
    skin2 = np.stack([r[4] for r in rules])
    h_eye = np.concatenate([np.full(len(r[0]), k) for k, r in enumerate(rules)])
    return ne, cand_rows, skin2, h_eye


def _teeth_batch(pieces):
    """``_keep_teeth_behind_lips``' tables for all the pieces at once: the flat z indices of the
    anchors' references and of their face triangles' corners (into ``all_vertices.ravel()``),
    weights, z offsets, barycentrics, each piece's first row, every piece's helpers and the
    piece of each; None when a piece has no anchor or the pieces share a helper."""
    if any(len(p[1]) == 0 for p in pieces):
        return None
    helpers = np.concatenate([p[0] for p in pieces])
    if len(np.unique(helpers)) != len(helpers):
        return None
    cat = lambda k: np.concatenate([p[k] for p in pieces])  # noqa: E731
    starts = np.cumsum([0] + [len(p[1]) for p in pieces[:-1]])
    piece = np.concatenate([np.full(len(p[0]), k) for k, p in enumerate(pieces)])
    return (pieces, np.ascontiguousarray(cat(1)[:, 2::3]), cat(2), cat(3)[:, 2].copy(),
            3 * cat(4) + 2, cat(5), starts, helpers, piece)


def _components(n: int, edges: np.ndarray) -> np.ndarray:
    """Connected-component labels (the smallest vertex index of each) of a graph, numpy only."""
    lab = np.arange(n)
    while True:
        m = np.minimum(lab[edges[:, 0]], lab[edges[:, 1]])
        new = lab.copy()
        np.minimum.at(new, edges[:, 0], m)
        np.minimum.at(new, edges[:, 1], m)
        new = new[new]
        if np.array_equal(new, lab):
            return lab
        lab = new


def _mouth_rule(x0: np.ndarray, quads: np.ndarray, triangles: np.ndarray,
                face_index: np.ndarray, neck: np.ndarray):
    """The mouth cavity's anchors for :meth:`HeadModel._keep_cavity_behind_lips`, from the
    unmorphed head (x0: #H by 3 mm): the cavity is the lowest pocket (a piece of the head
    outside the face not joined to the neck); for each of its vertices, the first face
    triangle straight in front (+z) and the barycentric coordinates and depth there.
    Returns (cavity vertices #C, anchor triangles' vertices #A by 3, barycentrics #A by 3,
    depths #A, which cavity rows are anchored #C bool, K #C by #C) or None (no cavity)."""
    nh = len(x0)
    is_face = np.zeros(nh, bool)
    is_face[face_index] = True
    e = np.concatenate([quads[:, [0, 1]], quads[:, [1, 2]], quads[:, [2, 3]], quads[:, [3, 0]]])
    e = e[(~is_face[e]).all(axis=1)]
    lab = _components(nh, e)
    outer = np.bincount(lab[neck]).argmax()
    ids = [c for c in np.unique(lab[~is_face]) if c != outer]
    if not ids:
        return None
    mouth_c = min(ids, key=lambda c: x0[(lab == c) & ~is_face, 1].mean())
    verts = np.flatnonzero((lab == mouth_c) & ~is_face)
    tri, bary, g0 = _anchors_in_front(x0, triangles, face_index, x0[verts])
    anchored = tri[:, 0] >= 0
    d = np.linalg.norm(x0[verts][:, None] - x0[verts][None], axis=2)
    K = np.exp(-(d / MOUTH_SMOOTH_MM) ** 2)
    K /= K.sum(axis=1, keepdims=True)
    return verts, tri[anchored], bary[anchored], g0[anchored], anchored, K


def _anchors_in_front(x0: np.ndarray, triangles: np.ndarray, face_index: np.ndarray,
                      points: np.ndarray):
    """For each point, the first face triangle straight in front of it (+z) on the head x0:
    (triangle vertices #P by 3, -1 where none; barycentrics #P by 3; depth #P, inf where
    none)."""
    is_face = np.zeros(len(x0), bool)
    is_face[face_index] = True
    ft = triangles[is_face[triangles].all(axis=1)]
    a, b, c = x0[ft[:, 0]], x0[ft[:, 1]], x0[ft[:, 2]]
    lo = np.minimum(np.minimum(a, b), c)
    hi = np.maximum(np.maximum(a, b), c)
    v0, v1 = b[:, :2] - a[:, :2], c[:, :2] - a[:, :2]
    den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
    n = len(points)
    tri, bary, gap = -np.ones((n, 3), np.intp), np.zeros((n, 3)), np.full(n, np.inf)
    pts = np.asarray(points, np.float64)
    pmin, pmax = pts.min(axis=0), pts.max(axis=0)
    keep = ((np.abs(den) > 1e-12) & (lo[:, 0] <= pmax[0]) & (hi[:, 0] >= pmin[0])
            & (lo[:, 1] <= pmax[1]) & (hi[:, 1] >= pmin[1]) & (hi[:, 2] > pmin[2]))
    ft, a, b, c, v0, v1, den = ft[keep], a[keep], b[keep], c[keep], v0[keep], v1[keep], den[keep]
    lo, hi = lo[keep], hi[keep]
    for i0 in range(0, n, 64):                 # 64 points by all face triangles at a time
        p = pts[i0:i0 + 64, None, :]
        box = ((lo[None, :, 0] <= p[..., 0]) & (hi[None, :, 0] >= p[..., 0])
               & (lo[None, :, 1] <= p[..., 1]) & (hi[None, :, 1] >= p[..., 1])
               & (hi[None, :, 2] > p[..., 2]))
        pi, ti = np.nonzero(box)
        if not len(pi):
            continue
        q = pts[i0 + pi]
        w2 = q[:, :2] - a[ti, :2]
        u = (w2[:, 0] * v1[ti, 1] - v1[ti, 0] * w2[:, 1]) / den[ti]
        w = (v0[ti, 0] * w2[:, 1] - w2[:, 0] * v0[ti, 1]) / den[ti]
        z = a[ti, 2] * (1 - u - w) + b[ti, 2] * u + c[ti, 2] * w
        ok = (u >= 0) & (w >= 0) & (u + w <= 1) & (z > q[:, 2])
        pi, ti, u, w, z = pi[ok], ti[ok], u[ok], w[ok], z[ok]
        order = np.lexsort((z, pi))                # per point, the nearest hit first
        pi, ti, u, w, z = pi[order], ti[order], u[order], w[order], z[order]
        first = np.r_[True, pi[1:] != pi[:-1]]
        r = i0 + pi[first]
        tri[r] = ft[ti[first]]
        bary[r] = np.column_stack([1 - u[first] - w[first], u[first], w[first]])
        gap[r] = z[first] - pts[r, 2]
    return tri, bary, gap


def head_obj_text(head: Head, mtl_name: str | None, material: str = "facesketch_head") -> str:
    """head.obj: hm08 quads with the body UVs (one vt per UV corner), mm, +Y up, face to +Z."""
    import io

    from .obj import _rows

    v = np.asarray(head.vertices, np.float64)
    if not np.isfinite(v).all():
        raise ValueError("head.obj: non-finite vertices")
    buf = io.StringIO()
    buf.write("# FaceSketch head (hm08 head and neck, vertices in ascending hm08 order as in "
              "report.json head.hm08_vertices; mm, +Y up, facing +Z)\n")
    if mtl_name:
        buf.write(f"mtllib {mtl_name}\n")
    buf.write(_rows("v %.5f %.5f %.5f", v))
    buf.write(_rows("vt %.6f %.6f", np.asarray(head.uv, np.float64)))
    if mtl_name:
        buf.write(f"usemtl {material}\n")
    buf.write("s 1\n")
    f = np.stack([head.quads + 1, head.quad_uv + 1], axis=2).reshape(len(head.quads), 8)
    buf.write(_rows("f %d/%d %d/%d %d/%d %d/%d", f))
    return buf.getvalue()


def part_obj_text(part: Part, mtl_name: str) -> str:
    import io

    from .obj import _rows

    buf = io.StringIO()
    buf.write(f"# FaceSketch {part.kind} (MakeHuman proxy {part.name} fitted to the head; mm, "
              "+Y up, facing +Z)\n")
    buf.write(f"mtllib {mtl_name}\n")
    buf.write(_rows("v %.5f %.5f %.5f", np.asarray(part.vertices, np.float64)))
    buf.write(_rows("vt %.6f %.6f", np.asarray(part.uv, np.float64)))
    buf.write(f"usemtl facesketch_{part.kind}\ns 1\n")
    fv = part.face_vertices + 1
    fu = part.face_uv + 1
    ends = np.cumsum(part.face_sizes)
    starts = ends - part.face_sizes
    sizes = np.unique(part.face_sizes)
    if len(sizes) == 1:
        k = int(sizes[0])
        f = np.stack([fv.reshape(-1, k), fu.reshape(-1, k)], axis=2).reshape(-1, 2 * k)
        buf.write(_rows("f " + " ".join(["%d/%d"] * k), f))
    else:
        for s0, s1 in zip(starts, ends):
            buf.write("f " + " ".join(f"{a}/{b}" for a, b in zip(fv[s0:s1], fu[s0:s1])) + "\n")
    return buf.getvalue()


def part_mtl_text(part: Part, texture_name: str) -> str:
    lines = [f"newmtl facesketch_{part.kind}", "Ka 1 1 1"]
    kd = part.tint if part.tint is not None else (1.0, 1.0, 1.0)
    lines.append("Kd %.4f %.4f %.4f" % tuple(kd))
    lines += ["Ks 0.05 0.05 0.05" if part.kind != "eyes" else "Ks 0.5 0.5 0.5",
              "Ns 10" if part.kind != "eyes" else "Ns 200", "illum 2",
              f"map_Kd {texture_name}"]
    if part.alpha:
        lines.append(f"map_d {texture_name}")
    return "\n".join(lines) + "\n"


def part_sources(iris: str = DEFAULT_IRIS, eyebrows: str = DEFAULT_EYEBROWS) -> dict:
    """kind -> (MakeHuman proxy name, texture file name) of the head's parts for these
    options, in :data:`PARTS` order (what :func:`make_head` fits; :meth:`HeadModel.part` and
    :meth:`HeadModel.parts_vertices` take them)."""
    if iris not in IRISES:
        raise ValueError(f"unknown iris {iris!r} (expected one of {', '.join(IRISES)})")
    if eyebrows not in EYEBROW_STYLES:
        raise ValueError(f"unknown eyebrows {eyebrows!r} (expected 001, 006 or 010)")
    return {"eyes": ("HighPolyEyes", f"{iris}_eye.png"),
            "eyebrows": (f"eyebrow{eyebrows}", f"eyebrow{eyebrows}.png"),
            "eyelashes": ("Eyelashes01", "eyelashes01.png"),
            "teeth": ("Teeth_Base", "teeth.png"),
            "tongue": ("tongue01", "tongue01_diffuse.png")}


#: The parts drawn as alpha cards (their texture's alpha is the coverage).
ALPHA_PARTS = ("eyes", "eyebrows", "eyelashes")


def _grow(a: np.ndarray) -> np.ndarray:
    """A 3x3 maximum filter of an H x W image (edges clamped)."""
    p = np.pad(a, 1, mode="edge")
    out = a.copy()
    h, w = a.shape
    for dy in range(3):
        for dx in range(3):
            np.maximum(out, p[dy:dy + h, dx:dx + w], out=out)
    return out


def brow_texture(src, tint, uv=None) -> np.ndarray:
    """The eyebrow card's texture as written (H x W x 4 float32, sRGB): the colour is the
    tint, the alpha the card's times :data:`BROW_ALPHA_GAIN`, clipped at 1 (the MakeHuman
    cards' hairs have a median alpha of 0.3-0.4, the cards average 1-5%: they rendered
    faint), its hairs thickened where their mean alpha over the card's UV box is below
    :data:`BROW_MIN_ALPHA` (``uv``: the card's #U by 2 UVs; the whole image when None). ``src`` is the
    bundle's PNG."""
    from . import images as _images

    img = _images.read_image(src)
    if img.ndim != 3 or img.shape[2] != 4:
        raise BundleError(f"{src}: the eyebrow card needs an alpha channel")
    img = np.array(img, np.float32)
    img[..., :3] = np.asarray(tint, np.float32)
    a = np.minimum(img[..., 3] * np.float32(BROW_ALPHA_GAIN), 1.0)
    h, w = a.shape
    box = (slice(None), slice(None))
    if uv is not None and len(uv):
        u = np.asarray(uv, np.float64)
        x0, x1 = int(np.clip(u[:, 0].min(), 0, 1) * w), int(np.ceil(np.clip(u[:, 0].max(), 0, 1) * w))
        y0 = int((1.0 - np.clip(u[:, 1].max(), 0, 1)) * h)
        y1 = int(np.ceil((1.0 - np.clip(u[:, 1].min(), 0, 1)) * h))
        box = (slice(y0, max(y1, y0 + 1)), slice(x0, max(x1, x0 + 1)))
    for _ in range(BROW_MAX_GROW):
        if a[box].mean() >= BROW_MIN_ALPHA:
            break
        a = _grow(a)
    img[..., 3] = a
    return img


def iris_texture(src, iris: str) -> np.ndarray | None:
    """The eyes' texture as written (H x W x 4 float32, sRGB) when :data:`IRIS_HUE_SHIFT`
    corrects this iris, else None (the bundle's PNG as it is): each texel's colour c becomes
    c + k (R c - c), R the rotation by the shift about the grey axis (1, 1, 1) (a hue change
    that keeps brightness and saturation), k = (s - 0.03) / (s_iris - 0.03) clipped to 0..1,
    s its saturation (max - min of RGB), s_iris the median of the iris's (the texels of
    s > 0.08): the grey sclera (s < 0.03) is left as it is."""
    shift = IRIS_HUE_SHIFT.get(iris)
    if shift is None:
        return None
    from . import images as _images

    img = np.array(_images.read_image(src), np.float32)
    rgb = img[..., :3]
    sat = rgb.max(axis=-1) - rgb.min(axis=-1)
    ref = float(np.median(sat[sat > 0.08])) if (sat > 0.08).any() else 1.0
    k = np.clip((sat - 0.03) / max(ref - 0.03, 1e-6), 0.0, 1.0)[..., None]
    t = np.radians(shift)
    a = np.full(3, 1.0 / np.sqrt(3.0))
    cross = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    rot = (np.cos(t) * np.eye(3) + np.sin(t) * cross + (1 - np.cos(t)) * np.outer(a, a))
    turned = rgb @ rot.T.astype(np.float32)
    rgb += k * (turned - rgb)
    np.clip(rgb, 0.0, 1.0, out=rgb)
    return img


def part_texture(part: "Part") -> np.ndarray | None:
    """The part's texture as FaceSketch writes it (CLI and add-on alike): the eyebrows'
    (:func:`brow_texture`), a corrected iris (:func:`iris_texture`), or None: the bundle's PNG
    as it is."""
    if part.tint is not None:
        return brow_texture(part.texture, part.tint, part.uv)
    if part.kind == "eyes":
        return iris_texture(part.texture, part.texture.name.split("_eye")[0])
    return None


def brow_tint(skin_rgb) -> tuple:
    """The eyebrow colour (sRGB 0..1): the skin tone's colour darkened by BROW_DARKEN, so a
    light skin gets a mid-brown brow and a dark skin a near-black one (documented in README)."""
    c = np.clip(np.asarray(skin_rgb, np.float64), 0.0, 1.0) * BROW_DARKEN
    return tuple(round(float(x), 4) for x in c)


def validate_options(output: str, iris: str, eyebrows: str) -> None:
    if output not in OUTPUTS:
        raise ValueError(f"unknown output {output!r} (expected face or head)")
    if iris not in IRISES:
        raise ValueError(f"unknown iris {iris!r} (expected one of {', '.join(IRISES)})")
    if eyebrows not in EYEBROW_STYLES:
        raise ValueError(f"unknown eyebrows {eyebrows!r} (expected 001, 006 or 010)")


# ============================================================================================
# Head texture
# ============================================================================================

def _resize_bilinear(img: np.ndarray, size: int) -> np.ndarray:
    """Bilinear resampling of a square image to size x size (texel centres aligned)."""
    n = img.shape[0]
    if n == size:
        return np.ascontiguousarray(img, np.float32)
    pos = (np.arange(size) + 0.5) * (n / size) - 0.5
    i0 = np.clip(np.floor(pos).astype(np.int64), 0, n - 1)
    i1 = np.clip(i0 + 1, 0, n - 1)
    w = np.clip(pos - np.floor(pos), 0.0, 1.0).astype(np.float32)
    w = np.where(pos < 0, 0.0, w).astype(np.float32)
    rows = img[i0] * (1 - w)[:, None, None] + img[i1] * w[:, None, None]
    return np.ascontiguousarray(rows[:, i0] * (1 - w)[None, :, None] + rows[:, i1] * w[None, :, None],
                                np.float32)


def _upsample_rect(img: np.ndarray, f: int) -> np.ndarray:
    """Bilinear upsampling of an H x W x C image by an integer factor (texel centres aligned)."""
    def axis(n):
        pos = (np.arange(n * f) + 0.5) / f - 0.5
        i0 = np.clip(np.floor(pos).astype(np.int64), 0, n - 1)
        i1 = np.clip(i0 + 1, 0, n - 1)
        w = np.where(pos < 0, 0.0, np.clip(pos - np.floor(pos), 0.0, 1.0)).astype(np.float32)
        return i0, i1, w
    (r0, r1, wr), (c0, c1, wc) = axis(img.shape[0]), axis(img.shape[1])
    rows = img[r0] * (1 - wr)[:, None, None] + img[r1] * wr[:, None, None]
    return rows[:, c0] * (1 - wc)[None, :, None] + rows[:, c1] * wc[None, :, None]


def _erode(mask: np.ndarray, k: int) -> np.ndarray:
    v = mask.copy()
    for _ in range(k):
        e = v.copy()
        e[1:, :] &= v[:-1, :]
        e[:-1, :] &= v[1:, :]
        e[:, 1:] &= v[:, :-1]
        e[:, :-1] &= v[:, 1:]
        v = e
    return v


class HeadTexturer:
    """The head texture at one size: the rasters and masks (template- and size-only) made once."""

    def __init__(self, rec, hm: HeadModel, size: int):
        self.rec, self.hm, self.size, self.fs = rec, hm, size, rec.fs
        tri32 = np.ascontiguousarray(rec.triangles, np.int32)
        self._tri32 = tri32
        body_uv = hm.x0_face_body_uv
        # The face triangles in the body layout (where the face texture goes), no gutter.
        self.face_raster = self.fs.UvRaster(body_uv, tri32, size, size, 0)
        inside = np.asarray(self.face_raster.inside)
        self.mask = _erode(inside, 2)
        # where the tint compares the face texture with the skin: the whole face region (both
        # hold the same eyes, lips and skin there, so the ratio is the tone's)
        self.band = inside
        head_raster = self.fs.UvRaster(np.ascontiguousarray(hm.a["uv"], np.float64),
                                       np.ascontiguousarray(hm.a["triangle_uv"], np.int32),
                                       size, size, 4)
        self.valid = np.asarray(head_raster.triangle) >= 0
        self._skins: dict = {}

    def _skin_image(self, path: Path) -> np.ndarray:
        from . import images as _images

        key = ("img", str(path))
        if key not in self._skins:
            self._skins[key] = np.asarray(_images.read_image(path), np.float32)[..., :3]
        return self._skins[key]

    def skin(self, subject: int) -> np.ndarray:
        """The subject's MakeHuman skin (its age blend, variant and tone, as the dataset made
        its face texture) in the body layout at this size (cached)."""
        key = ("subject", subject)
        if key in self._skins:
            return self._skins[key]
        files = self.hm.bundle.head_files()["skins"]
        s = self.rec.bundle.train_subjects[subject]
        skin, tone = s.get("skin"), s.get("tone")
        if not isinstance(skin, dict) or not isinstance(tone, dict):
            raise BundleError(f"{self.hm.bundle.manifest_path}: training subject "
                              f"{s.get('subject_id')} has no skin entry (rebuild the bundle)")
        img = None
        try:
            for bracket, w in skin["brackets"]:
                paths = files[f"{bracket}_{skin['ethnicity']}_{skin['gender']}"]
                p = paths[min(int(skin.get("variant", 1)), len(paths)) - 1]
                part = float(w) * self._skin_image(p)
                img = part if img is None else img + part
            gain = float(tone["gain"]) * np.asarray(tone["cast"], np.float32)
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise BundleError(f"{self.hm.bundle.manifest_path}: bad skin entry of subject "
                              f"{s.get('subject_id')} ({exc})") from None
        if img is None or gain.shape != (3,) or not np.isfinite(gain).all():
            raise BundleError(f"{self.hm.bundle.manifest_path}: bad skin entry of subject "
                              f"{s.get('subject_id')}")
        out = _resize_bilinear(np.clip(img * gain, 0.0, 1.0).astype(np.float32), self.size)
        if len([k for k in self._skins if k[0] == "subject"]) >= 4:
            self._skins.pop(next(k for k in self._skins if k[0] == "subject"))
        self._skins[key] = out
        return out

    def _blend(self, base: np.ndarray, guide: np.ndarray) -> np.ndarray:
        """Poisson image editing of ``guide`` (the face) into ``base`` (the skin) over the face
        mask, in its membrane form: the result is guide + h inside the mask, h harmonic with
        h = base - guide on the mask's border. h is smooth, so (as texture.py's cartoon
        transfer does) the native Poisson solver finds it at 1/4 resolution, on the mask's
        bounding box only, and it is upsampled bilinearly; sizes that are not multiples of 4
        solve at full size. ``base`` is changed in place and returned."""
        mask, valid, size = self.mask, self.valid, self.size
        f = 4 if size >= 256 and size % 4 == 0 else 1
        if f == 1:
            return np.asarray(self.fs.poisson_blend(base, guide, mask, valid))
        if not hasattr(self, "_small"):
            ys, xs = np.nonzero(mask)
            pad = 4 * f
            y0 = max(0, (ys.min() - pad) // f * f)
            x0 = max(0, (xs.min() - pad) // f * f)
            y1 = min(size, -(-(ys.max() + 1 + pad) // f) * f)
            x1 = min(size, -(-(xs.max() + 1 + pad) // f) * f)
            box = (slice(y0, y1), slice(x0, x1))
            ny, nx = (y1 - y0) // f, (x1 - x0) // f
            m = mask[box]
            # h's boundary values base - guide exist where the face texture does (the face
            # raster): each coarse cell averages its texels there; cells without any are left
            # out of the solve
            w = np.asarray(self.face_raster.inside)[box].astype(np.float32)
            cnt = w.reshape(ny, f, nx, f).sum(axis=(1, 3))
            self._small = (box, ny, nx, m, m.reshape(ny, f, nx, f).all(axis=(1, 3)),
                           (cnt > 0) & valid[box].reshape(ny, f, nx, f).any(axis=(1, 3)),
                           w[..., None], np.maximum(cnt, 1.0)[..., None])
        box, ny, nx, m, small_mask, small_valid, w, cnt = self._small
        b, g = base[box], guide[box]
        d = (((b - g) * w).reshape(ny, f, nx, f, 3).sum(axis=(1, 3)) / cnt).astype(np.float32)
        h = np.asarray(self.fs.poisson_blend(np.ascontiguousarray(d), np.zeros_like(d),
                                             small_mask, small_valid))
        h_full = _upsample_rect(h, f)
        b[m] = g[m] + h_full[m]
        return base

    def make(self, face_texture: np.ndarray, subject: int, cartoon_weight: float | None = None):
        """The head texture (size x size x 3 float32) and what was done."""
        face_tex = np.ascontiguousarray(face_texture, np.float32)
        guide = np.asarray(self.fs.resample_texture(face_tex, self.rec.uv, self._tri32,
                                                    self.face_raster, 0.0))
        skin = self.skin(subject)
        if not hasattr(self, "_band_idx"):
            self._band_idx = np.flatnonzero(self.band.ravel())
        f_mean = guide.reshape(-1, 3)[self._band_idx].mean(axis=0)
        s_mean = np.maximum(skin.reshape(-1, 3)[self._band_idx].mean(axis=0), 1e-4)
        base = skin * (f_mean / s_mean).astype(np.float32)[None, None, :]
        info = {"skin_subject": self.rec.bundle.train_subjects[subject]["subject_id"],
                "tint": [round(float(x), 4) for x in f_mean / s_mean]}
        if cartoon_weight is not None:
            # The cartoon's colour over the whole head: its mean, the skin's detail kept by
            # (1 - weight) as in Eq. 5's blend.
            k = 1.0 - float(cartoon_weight)
            base = f_mean[None, None, :] + k * (base - f_mean[None, None, :])
            info["cartoon_detail"] = round(k, 4)
        np.clip(base, 0.0, 1.0, out=base)
        out = self._blend(base, guide)
        info["skin_rgb"] = [round(float(x), 4) for x in f_mean]
        return np.clip(out, 0.0, 1.0, out=out), info


# ============================================================================================
# The pipeline's head step
# ============================================================================================

def head_model(rec) -> HeadModel:
    """The Reconstructor's head model (loaded and validated on first use)."""
    hm = getattr(rec, "_head_model", None)
    if hm is None:
        hm = HeadModel(rec.bundle, len(rec.mean))
        # the template's body-layout UVs (per template vertex), from the head's own UVs
        quv = hm.a["quad_uv"]
        q = hm.a["quads"]
        is_face = np.zeros(hm.n_head, bool)
        is_face[hm.face_index] = True
        fq = is_face[q].all(axis=1)     # the face's own quads: one body UV per face vertex
        per_vertex = np.zeros((hm.n_head, 2))
        per_vertex[q[fq].ravel()] = hm.a["uv"][quv[fq].ravel()]
        hm.x0_face_body_uv = np.ascontiguousarray(per_vertex[hm.face_index], np.float64)
        rec._head_model = hm
    return hm


def head_texturer(rec, size: int) -> HeadTexturer:
    cache = getattr(rec, "_head_texturers", None)
    if cache is None:
        cache = rec._head_texturers = {}
    if size not in cache:
        cache[size] = HeadTexturer(rec, head_model(rec), size)
    return cache[size]


def expression_table(rec):
    """The bundle's expression table on the head's vertices (loaded on first use)."""
    tab = getattr(rec, "_expression_table", None)
    if tab is None:
        from . import expressions as _expressions

        hm = head_model(rec)
        path = rec.bundle.head_files()["expressions"]
        if not path.is_file():
            raise HeadAssetsMissing(f"{path}: missing from the model bundle (needed by --output "
                                    "head)")
        try:
            tab = _expressions.load_table(path)
        except ValueError as exc:
            raise BundleError(str(exc)) from None
        if not np.array_equal(np.asarray(tab.hm08_vertices), hm.a["hm08"]):
            raise BundleError(f"{path}: its rows are not the head's vertices (rebuild the bundle)")
        rec._expression_table = tab
    return tab


@dataclass
class HeadOutput:
    head: Head
    parts: dict                   # kind -> Part
    texture: np.ndarray | None
    expression_names: list
    expression_deltas: np.ndarray  # [E, #H, 3] float32 mm
    report: dict
    part_deltas: dict | None = None  # kind -> [E, #V_part, 3] float32 mm (parts_deltas)


def make_head(rec, face_vertices, iris: str, eyebrows: str, face_texture=None,
              texture_subject: int | None = None, cartoon_weight: float | None = None,
              skin_rgb=None, timings: dict | None = None) -> HeadOutput:
    """The head output for a reconstructed face (the pipeline's head step)."""
    timings = timings if timings is not None else {}
    t0 = time.perf_counter()
    hm = head_model(rec)
    head = hm.solve(face_vertices)
    t1 = time.perf_counter()
    timings["head_geometry"] = round((t1 - t0) * 1000.0, 3)
    tex, tinfo = None, None
    if face_texture is not None:
        tx = head_texturer(rec, face_texture.shape[0])
        tex, tinfo = tx.make(face_texture, int(texture_subject or 0), cartoon_weight)
        skin_rgb = tinfo["skin_rgb"]
    t2 = time.perf_counter()
    timings["head_texture"] = round((t2 - t1) * 1000.0, 3)
    brow = brow_tint(skin_rgb if skin_rgb is not None else (0.6, 0.45, 0.35))
    parts = {kind: hm.part(head, kind, proxy, tex, alpha=kind in ALPHA_PARTS,
                           tint=brow if kind == "eyebrows" else None)
             for kind, (proxy, tex) in part_sources(iris, eyebrows).items()}
    t3 = time.perf_counter()
    timings["head_parts"] = round((t3 - t2) * 1000.0, 3)
    from . import expressions as _expressions

    tab = expression_table(rec)
    all_deltas = _expressions.for_face(tab, None, head.all_vertices)
    deltas = all_deltas[:, :hm.n_head]
    part_deltas = hm.parts_deltas(all_deltas, {k: p.name for k, p in parts.items()})
    timings["expressions"] = round((time.perf_counter() - t3) * 1000.0, 3)
    seam = hm.seam(face_vertices, head)
    report = {"hm08_vertices": [int(i) for i in head.hm08_vertices],
              "vertices": int(hm.n_head), "quads": int(len(head.quads)),
              "units": "mm", "frame": "model: +Y up, the face looks toward +Z",
              "neck_cut_dm": NECK_CUT_DM, "iris": iris, "eyebrows": eyebrows,
              "eyebrow_rgb": list(brow),
              "border_residual_rms_mm": head.info["border_residual_rms_mm"],
              "seam_max_deg": round(seam["outer_max_deg"], 3),
              "seam_mean_deg": round(seam["outer_mean_deg"], 3),
              "expressions": len(tab.names)}
    if tinfo is not None:
        report["texture"] = tinfo
    return HeadOutput(head, parts, tex, list(tab.names), deltas, report, part_deltas)


def head_files(out: HeadOutput) -> dict:
    """The head's output files (name -> text or writer), INTERFACE.md's --output head."""
    from . import expressions as _expressions
    from . import images as _images

    files: dict = {}
    if out.texture is not None:
        files["head_texture.png"] = lambda path, img=out.texture: _images.write_image(img, path)
        files["head.mtl"] = ("newmtl facesketch_head\nKa 1 1 1\nKd 1 1 1\nKs 0.05 0.05 0.05\n"
                             "Ns 10\nillum 2\nmap_Kd head_texture.png\n")
        files["head.obj"] = head_obj_text(out.head, "head.mtl")
    else:
        files["head.mtl"] = "newmtl facesketch_head\nKa 1 1 1\nKd 0.8 0.65 0.55\nillum 2\n"
        files["head.obj"] = head_obj_text(out.head, "head.mtl")
    for kind, part in out.parts.items():
        tex_name = part.texture.name
        files[f"parts/{kind}.obj"] = part_obj_text(part, f"{kind}.mtl")
        files[f"parts/{kind}.mtl"] = part_mtl_text(part, tex_name)
        if part.tint is None and not (part.kind == "eyes" and
                                      part.texture.name.split("_eye")[0] in IRIS_HUE_SHIFT):
            files[f"parts/{tex_name}"] = part.texture.read_bytes()
        else:
            # the brow card's colour (its PNG's alpha with the tint as colour: importers take
            # map_Kd's colour and ignore Kd) or a corrected iris, at the texture's own size
            def made(path, part=part):
                _images.write_image(part_texture(part), path)
            files[f"parts/{tex_name}"] = made
    files["expressions.npz"] = (lambda path, n=out.expression_names, d=out.expression_deltas:
                                _expressions.write_npz(path, n, d))
    if out.part_deltas:
        files["parts/expressions.npz"] = (
            lambda path, n=out.expression_names, d=out.part_deltas:
            _expressions.write_parts_npz(path, n, d))
    return files
