"""The head output (issue 13): geometry, seam, self-intersection, parts, texture, bundle errors."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "data" / "example" / "sketch_landmarks.json"


@pytest.fixture(scope="module")
def head_out(rec):
    from facesketch.core import landmark_file, pipeline

    req = pipeline.Request(landmark_file.read(EXAMPLE), texture_size=256, output="head",
                           iris="green", eyebrows="006")
    return pipeline.run(rec, req)


# ---------------------------------------------------------------- triangle-triangle test
def _seg_tri(p0, p1, a, b, c):
    e1, e2, d = b - a, c - a, p1 - p0
    h = np.cross(d, e2)
    det = (e1 * h).sum(1)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = p0 - a
    u = (s * h).sum(1) * inv
    q = np.cross(s, e1)
    v = (d * q).sum(1) * inv
    t = (e2 * q).sum(1) * inv
    tol = 1e-6
    return ok & (u > tol) & (v > tol) & (u + v < 1 - tol) & (t > tol) & (t < 1 - tol)


def self_intersections(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Pairs of triangles sharing no vertex where an edge of one crosses the other (numpy
    Moller-Trumbore on the pairs whose bounding spheres overlap)."""
    P = V[T]
    cen = P.mean(1)
    rad = np.linalg.norm(P - cen[:, None], axis=2).max(1)
    # candidate pairs by a uniform grid of cell 2 * max radius (neighbouring cells)
    cell = 2 * rad.max()
    key = np.floor(cen / cell).astype(np.int64)
    order = np.lexsort(key.T[::-1])
    pairs = []
    from collections import defaultdict

    buckets = defaultdict(list)
    for i in order:
        buckets[tuple(key[i])].append(i)
    for k, members in buckets.items():
        cand = []
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dz in (-1, 0, 1):
                    cand += buckets.get((k[0] + dx, k[1] + dy, k[2] + dz), [])
        cand = np.asarray(cand)
        for i in members:
            j = cand[cand > i]
            pairs.append(np.column_stack([np.full(len(j), i), j]))
    pairs = np.concatenate(pairs)
    i, j = pairs[:, 0], pairs[:, 1]
    close = np.linalg.norm(cen[i] - cen[j], axis=1) < rad[i] + rad[j]
    i, j = i[close], j[close]
    share = (T[i][:, :, None] == T[j][:, None, :]).any((1, 2))
    i, j = i[~share], j[~share]
    hit = np.zeros(len(i), bool)
    for A, B in ((i, j), (j, i)):
        for k in range(3):
            hit |= _seg_tri(V[T[A, k]], V[T[A, (k + 1) % 3]], V[T[B, 0]], V[T[B, 1]], V[T[B, 2]])
    return np.column_stack([i[hit], j[hit]])


def _outer_triangles(hm) -> np.ndarray:
    """Triangles touching the outer rest of the head (skull, ears, neck)."""
    import scipy.sparse as sp
    import scipy.sparse.csgraph as csg

    nh = hm.n_head
    is_face = np.zeros(nh, bool)
    is_face[hm.face_index] = True
    q = hm.a["quads"]
    e = np.concatenate([q[:, [0, 1]], q[:, [1, 2]], q[:, [2, 3]], q[:, [3, 0]]])
    e = e[(~is_face[e]).all(1)]
    _, comp = csg.connected_components(
        sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(nh, nh)), directed=False)
    outer = ~is_face & (comp == np.bincount(comp[hm.a["neck"]]).argmax())
    return outer[hm.a["triangles"]].any(axis=1)


def test_self_intersection_test_finds_a_crossing():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, -0.5], [0.2, 0.2, 0.5],
                  [0.9, 0.9, 0.0]], float)
    T = np.array([[0, 1, 2], [3, 4, 5]])
    assert len(self_intersections(V, T)) == 1
    V2 = V.copy()
    V2[3:, 2] += 2.0
    assert len(self_intersections(V2, T)) == 0


# ---------------------------------------------------------------- geometry
def test_head_keeps_hm08_order_and_the_face(head_out, rec):
    h = head_out.head.head
    hm08 = np.asarray(head_out.report["head"]["hm08_vertices"])
    assert np.all(np.diff(hm08) > 0) and len(hm08) == len(h.vertices) == 4278
    tmpl = json.loads(rec.bundle.table("template.json").read_text())["hm08_vertices"]
    assert np.array_equal(hm08[h.face_index], tmpl)
    assert np.array_equal(h.vertices[h.face_index], head_out.vertices)  # exactly face.obj
    assert head_out.report["output"] == "head"


def test_head_is_closed_but_for_the_neck(hm):
    q = hm.a["quads"]
    e = np.sort(np.concatenate([q[:, [0, 1]], q[:, [1, 2]], q[:, [2, 3]], q[:, [3, 0]]]), axis=1)
    _, cnt = np.unique(e, axis=0, return_counts=True)
    assert cnt.max() == 2                        # manifold edges
    assert (cnt == 1).sum() == len(hm.a["neck"])  # one boundary loop: the neck cut


def test_neutral_face_gives_the_neutral_head(hm, rec):
    h = hm.solve(hm.x0_face)          # the unmorphed template: the hm08 head itself
    assert np.abs(h.vertices - hm.x0[:hm.n_head]).max() < 1e-3
    assert len(self_intersections(h.vertices, hm.a["triangles"])) == 0
    p = self_intersections(hm.solve(rec.mean).vertices, hm.a["triangles"])  # the mean face
    assert not _outer_triangles(hm)[p].any()


def test_no_self_intersection_outside_the_face(hm, heldout_recon):
    """Skull, ears and neck (every triangle touching the rest of the head outside the eye and
    mouth pockets) never cross anything, on the example and 10 held-out reconstructions.
    (The reconstructed faces' own lip corners can fold; that is the face's, not the head's.)"""
    outer = _outer_triangles(hm)
    faces = heldout_recon[:10]
    for X in faces:
        p = self_intersections(hm.solve(X).vertices, hm.a["triangles"])
        assert not outer[p].any(), f"{outer[p].any(axis=1).sum()} crossings on the outer head"


def test_seam_on_the_heldout_faces(hm, heldout_recon):
    """The crease the stitching adds at the face's outer border (head.HeadModel.seam): at most
    5 degrees on every one of the 30 held-out reconstructions (issue 13's goal). Without the
    extension (the rest of the head the fitted targets' alone) the same faces crease by far
    more, so the bound is the extension's doing."""
    import copy

    vals = [hm.seam(X)["outer_max_deg"] for X in heldout_recon]
    assert len(vals) == 30 and max(vals) <= 5.0, sorted(vals)[-5:]
    off = copy.copy(hm)
    off.ext = np.zeros_like(hm.ext)
    off.fit_q_fold = hm.fit_q_other        # solve's Q without the folded-in extension
    vals_off = [off.seam(X)["outer_max_deg"] for X in heldout_recon[:5]]
    assert min(vals_off) > 5.0, vals_off


def test_solve_without_info_and_batched_parts(hm, head_out):
    """solve(info=False) gives the same head; parts_vertices the same vertices as part();
    part_sources names what make_head fitted."""
    from facesketch.core import head

    X = head_out.vertices
    h, h2 = hm.solve(X), hm.solve(X, info=False)
    assert np.array_equal(h.all_vertices, h2.all_vertices) and h2.info == {}
    assert "border_residual_rms_mm" in h.info
    src = head.part_sources("green", "006")
    assert tuple(src) == head.PARTS
    for kind, part in head_out.head.parts.items():
        assert (part.name, part.texture.name) == src[kind]
    pv = hm.parts_vertices(h, src)
    for kind, (proxy, tex) in src.items():
        assert np.allclose(pv[kind], hm.part(h, kind, proxy, tex).vertices, atol=1e-9)
    one = hm.parts_vertices(h, {"teeth": "Teeth_Base"})
    assert np.allclose(one["teeth"], pv["teeth"], atol=1e-9)
    with pytest.raises(ValueError, match="red"):
        head.part_sources("red", "001")


# ---------------------------------------------------------------- parts
def test_parts_sit_where_they_belong(head_out, rec):
    names = list(rec.model.landmark_names)
    lm = head_out.landmarks3d
    parts = head_out.head.parts

    def region(prefix):
        return lm[[i for i, n in enumerate(names) if n.startswith(prefix)]]

    eyes = parts["eyes"].vertices
    for side, sgn in (("eye_left", 1), ("eye_right", -1)):
        e = eyes[np.sign(eyes[:, 0]) == sgn]
        c = region(side).mean(0)
        assert np.linalg.norm(e.mean(0)[:2] - c[:2]) < 4.0   # centred in the lid opening
        assert e[:, 2].max() < region(side)[:, 2].max() + 3.0  # not poking out of the lids
    mouth = region("mouth")
    for kind in ("teeth", "tongue"):
        v = parts[kind].vertices
        assert v[:, 2].max() < mouth[:, 2].max()                # inside the mouth
        assert abs(v.mean(0)[0]) < 3.0 and mouth[:, 1].min() - 25 < v.mean(0)[1] < mouth[:, 1].max() + 10
    brows = parts["eyebrows"].vertices
    bl = region("brow_")
    assert abs(brows[:, 1].mean() - bl[:, 1].mean()) < 6.0
    d = np.linalg.norm(brows[:, None] - head_out.head.head.vertices[None], axis=2).min(1)
    assert np.median(d) < 3.0                                   # on the reconstructed surface


# ---------------------------------------------------------------- the parts' expressions
def _part_deltas(head_out, name):
    out = head_out.head
    return out.part_deltas, out.expression_names.index(name)


def _group_of_refs(hm, rec, data_dir, proxy, group):
    """Per vertex of the proxy: does its first reference vertex belong to the hm08 group?"""
    groups = json.loads((data_dir / "makehuman" / "mesh_metadata" /
                         "basemesh_vertex_groups.json").read_text())
    ids = np.concatenate([np.arange(a, b + 1) for a, b in groups[group]])
    ref = hm.part_assets(proxy)["ref"][:, 0]
    return np.isin(hm.a["hm08"][ref], ids)


def test_teeth_and_tongue_follow_jaw_open(head_out, hm, rec, data_dir):
    """jawOpen moves the lower teeth and the tongue down with the jaw (>= 5 mm), the upper
    teeth stay (< 1 mm): the proxy rule applied to the head's deltas."""
    d, k = _part_deltas(head_out, "jawOpen")
    lower = _group_of_refs(hm, rec, data_dir, "Teeth_Base", "helper-lower-teeth")
    upper = _group_of_refs(hm, rec, data_dir, "Teeth_Base", "helper-upper-teeth")
    assert lower.sum() > 100 and upper.sum() > 100 and not (lower & upper).any()
    teeth = d["teeth"][k]
    assert np.median(teeth[lower, 1]) <= -5.0 and teeth[lower, 1].max() <= -3.0
    assert np.linalg.norm(teeth[upper], axis=1).max() < 1.0
    assert np.median(d["tongue"][k][:, 1]) <= -5.0
    # the proxy rule on head + delta gives the same motion
    h = head_out.head.head
    src = {kk: p.name for kk, p in head_out.head.parts.items()}
    from facesketch.core import expressions, head

    all_d = expressions.for_face(head.expression_table(rec), None, h.all_vertices)
    moved = head.Head(**{**h.__dict__, "all_vertices": h.all_vertices + all_d[k]})
    for kind in ("teeth", "tongue", "eyebrows"):
        got = hm.parts_vertices(moved, src)[kind] - hm.parts_vertices(h, src)[kind]
        assert np.abs(got - d[kind][k]).max() < 1e-3, kind


def test_lashes_close_with_the_lid(head_out, rec):
    """eyeBlink_L: the left lashes' roots (lash vertices within 1.5 mm of the head) move with
    the lid under them (their nearest head vertex, lid closing included: median error <= 0.3 mm;
    the upper ones drop >= 90 % as far as their lid, which closes by > 3 mm at the upper lid
    landmarks); the right lashes stay."""
    d, k = _part_deltas(head_out, "eyeBlink_L")
    out = head_out.head
    h = out.head.vertices
    hd = out.expression_deltas[k]
    lash = out.parts["eyelashes"].vertices
    dist = np.linalg.norm(lash[:, None] - h[None], axis=2)
    nn, dmin = dist.argmin(1), dist.min(1)
    left = (lash[:, 0] > 0) & (dmin < 1.5)
    assert left.sum() > 20
    err = np.linalg.norm(d["eyelashes"][k] - hd[nn], axis=1)[left]
    assert np.median(err) <= 0.3 and err.max() < 2.0, (np.median(err), err.max())
    names = list(rec.model.landmark_names)
    up = [rec.landmark_vertices[i] for i, n in enumerate(names)
          if n in ("eye_left_1", "eye_left_2", "eye_left_3")]
    lid_drop = -out.expression_deltas[k][out.head.face_index[up], 1].mean()
    upper_roots = left & (lash[:, 1] > lash[lash[:, 0] > 0, 1].mean())
    assert lid_drop > 3.0
    assert upper_roots.sum() > 10
    assert -d["eyelashes"][k][upper_roots, 1].mean() >= 0.9 * -hd[nn[upper_roots], 1].mean()
    assert np.abs(d["eyelashes"][k][lash[:, 0] < 0]).max() < 0.5


def test_eyeballs_stay_rigid(head_out):
    """In every expression each eyeball moves as one (a translation at most: no deformation)."""
    d = head_out.head.part_deltas["eyes"]
    eyes = head_out.head.parts["eyes"].vertices
    for side in (eyes[:, 0] > 0, eyes[:, 0] < 0):
        e = d[:, side]
        assert np.abs(e - e[:, :1]).max() < 1e-5


def test_parts_expressions_file(head_out, tmp_path):
    """parts/expressions.npz: expressions.npz's names and, per part, [57, V_part, 3] float32 mm
    in parts/<kind>.obj's vertex order; expressions.npz itself is unchanged (names, deltas)."""
    from facesketch.core import pipeline

    pipeline.write(head_out, tmp_path, {"format": "facesketch.report", "version": 1})
    z = np.load(tmp_path / "expressions.npz")
    assert sorted(z.files) == ["deltas", "names"]
    zp = np.load(tmp_path / "parts" / "expressions.npz")
    assert list(zp["names"]) == list(z["names"]) and len(z["names"]) == 57
    assert sorted(zp.files) == sorted(["names", "eyes", "eyebrows", "eyelashes", "teeth",
                                       "tongue"])
    for kind, part in head_out.head.parts.items():
        n_v = sum(1 for ln in (tmp_path / "parts" / f"{kind}.obj").read_text().splitlines()
                  if ln.startswith("v "))
        assert zp[kind].shape == (57, n_v, 3) and zp[kind].dtype == np.float32
        assert np.array_equal(zp[kind], head_out.head.part_deltas[kind])


def test_output_files(head_out, tmp_path):
    from facesketch.core import pipeline

    pipeline.write(head_out, tmp_path, {"format": "facesketch.report", "version": 1})
    for f in ("face.obj", "head.obj", "head.mtl", "head_texture.png", "expressions.npz",
              "report.json"):
        assert (tmp_path / f).is_file(), f
    for k in ("eyes", "eyebrows", "eyelashes", "teeth", "tongue"):
        assert (tmp_path / "parts" / f"{k}.obj").is_file()
        mtl = (tmp_path / "parts" / f"{k}.mtl").read_text()
        tex = [ln.split()[1] for ln in mtl.splitlines() if ln.startswith("map_Kd")][0]
        assert (tmp_path / "parts" / tex).is_file()
    assert "green_eye.png" in (tmp_path / "parts" / "eyes.mtl").read_text()
    assert "map_d" in (tmp_path / "parts" / "eyebrows.mtl").read_text()
    z = np.load(tmp_path / "expressions.npz")
    assert z["deltas"].shape == (len(z["names"]), 4278, 3) and "jawOpen" in list(z["names"])
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["output"] == "head" and len(rep["head"]["hm08_vertices"]) == 4278
    assert rep["head"]["eyebrows"] == "006" and rep["head"]["iris"] == "green"
    n_v = sum(1 for ln in (tmp_path / "head.obj").read_text().splitlines() if ln.startswith("v "))
    assert n_v == 4278


def test_eyebrow_texture_is_dark_and_opaque_enough(head_out, tmp_path):
    """The written brow card: its colour the tint (skin x BROW_DARKEN), its alpha the card's
    times BROW_ALPHA_GAIN clipped at 1, so the hairs read as brows (median alpha >= 0.6)."""
    from facesketch.core import head, images, pipeline

    pipeline.write(head_out, tmp_path, {"format": "facesketch.report", "version": 1})
    part = head_out.head.parts["eyebrows"]
    src = np.asarray(images.read_image(part.texture), np.float32)
    out = np.asarray(images.read_image(tmp_path / "parts" / part.texture.name), np.float32)
    want = np.minimum(src[..., 3] * head.BROW_ALPHA_GAIN, 1.0)
    assert (out[..., 3] >= want - 1.5 / 255).all()     # thickened (006), never thinned
    hair = src[..., 3] > 0.02
    assert np.median(out[..., 3][hair]) >= 0.6
    assert np.abs(out[..., :3][hair] - np.asarray(part.tint)).max() <= 1.5 / 255
    skin = np.asarray(head_out.report["head"]["texture"]["skin_rgb"])
    assert np.allclose(part.tint, np.round(skin * head.BROW_DARKEN, 4), atol=1e-4)
    assert max(part.tint) < 0.3


@pytest.mark.parametrize("style", ["001", "006", "010"])
def test_every_eyebrow_style_covers_its_card(hm, style):
    """Each style's written card has a mean alpha >= BROW_MIN_ALPHA over its UV box (006's
    sparse hairs are thickened: they gave 0.058 and rendered faint); 001, dense enough, is
    only the gain."""
    from facesketch.core import head, images

    name = f"eyebrow{style}"
    src_path = hm.bundle.head_files()["textures"][f"{name}/{name}.png"]
    uv = hm.part_assets(name)["uv"]
    out = head.brow_texture(src_path, (0.1, 0.07, 0.05), uv)
    h, w = out.shape[:2]
    box = out[int((1 - uv[:, 1].max()) * h):int(np.ceil((1 - uv[:, 1].min()) * h)),
              int(uv[:, 0].min() * w):int(np.ceil(uv[:, 0].max() * w)), 3]
    assert box.mean() >= head.BROW_MIN_ALPHA
    if style == "001":
        src = np.asarray(images.read_image(src_path), np.float32)[..., 3]
        assert np.abs(out[..., 3] - np.minimum(src * head.BROW_ALPHA_GAIN, 1.0)).max() < 1e-6


def test_brown_iris_is_brown_not_red(hm, tmp_path):
    """The brown iris as written (the CLI's parts/brown_eye.png and the add-on's image): its
    iris's mean hue is 25-35 degrees and its dark ring's >= 20 (MakeHuman's texture: 12 and
    9, red-brown); the sclera keeps its colour; the other irises are the bundle's files as
    they are."""
    from facesketch.core import head, images

    files = hm.bundle.head_files()["textures"]
    src = np.asarray(images.read_image(files["HighPolyEyes/brown_eye.png"]), np.float32)
    out = head.iris_texture(files["HighPolyEyes/brown_eye.png"], "brown")
    sat = src[..., :3].max(-1) - src[..., :3].min(-1)
    iris = (src[..., 3] > 0.5) & (sat > 0.08)

    def hue(img):
        r, g, b = img[..., :3][iris].mean(0)
        return 60.0 * (g - b) / (r - b)

    assert hue(src) < 15.0 and 25.0 <= hue(out) <= 35.0
    iris = (sat > 0.12) & (src[..., :3].max(-1) < 0.55)     # its dark (reddest) ring
    assert hue(src) < 10.0 and hue(out) >= 20.0
    assert np.abs(out[sat < 0.03] - src[sat < 0.03]).max() < 1e-6
    assert head.iris_texture(files["HighPolyEyes/green_eye.png"], "green") is None


def test_head_texture_is_seamless(rec, head_out):
    """Across the border of the blended region (the face mask, in the body layout at the
    default 1024^2) the head texture steps no more than between neighbouring face texels, even
    for a face texture whose colour differs from the skin's in a gradient the tint cannot
    remove; pasting that face in without the blend leaves a clear step."""
    from facesketch.core import head

    tx = head.head_texturer(rec, 1024)
    face_tex = rec.texture_synthesizer(1024).synthesize(
        head_out.landmarks3d, "female", "european", 0)[0]
    ramp = np.linspace(0.8, 1.0, face_tex.shape[1], dtype=np.float32)[None, :, None]
    face_tex = np.ascontiguousarray(face_tex * ramp)
    sub = head_out.report["texture"]["regions"]["outline"]["subject"]
    img, _ = tx.make(face_tex, sub)
    m = tx.mask
    ring = np.asarray(tx.face_raster.inside) & ~m   # face-region texels the skin keeps

    def steps(im, a_sel, b_sel):
        out = []
        for dy, dx in ((0, 1), (1, 0), (0, -1), (-1, 0)):
            a = np.roll(np.roll(im, dy, 0), dx, 1)
            sa = np.roll(np.roll(a_sel, dy, 0), dx, 1)
            sel = sa & b_sel
            out.append(np.abs(a[sel] - im[sel]).max(axis=1))
        return np.concatenate(out)

    inside = np.median(steps(img, m, m))
    border = np.median(steps(img, m, ring))
    assert border <= 2.0 * inside + 0.003, (border, inside)
    guide = np.asarray(rec.fs.resample_texture(face_tex, rec.uv, tx._tri32, tx.face_raster, 0.0))
    pasted = img.copy()
    pasted[m] = guide[m]
    assert np.median(steps(pasted, m, ring)) > 3.0 * border + 0.01


def test_cartoon_head_takes_the_cartoon_colour(rec):
    from facesketch.core import cartoon, landmark_file, pipeline

    cs_path = REPO / "data" / "cartoon" / "goblin" / "face.obj"  # the first of the two it was written for
    cs = cartoon.load_cs_face(cs_path, rec.triangles, rec.fs)
    out = pipeline.run(rec, pipeline.Request(landmark_file.read(EXAMPLE), texture_size=256,
                                             output="head", cartoon=pipeline.Cartoon(cs)))
    tx = out.report["head"]["texture"]
    assert "cartoon_detail" in tx
    from facesketch.core import head

    t = head.head_texturer(rec, 256)
    skin_mean = out.head.texture[t.valid & ~t.mask].mean(0)
    assert np.abs(skin_mean - np.asarray(tx["skin_rgb"])).max() < 0.08


# ---------------------------------------------------------------- options and bad bundles
def test_bad_options_are_value_errors(rec):
    from facesketch.core import landmark_file, pipeline

    lf = landmark_file.read(EXAMPLE)
    for kw, word in (({"output": "body"}, "body"), ({"iris": "red"}, "red"),
                     ({"eyebrows": "002"}, "002")):
        with pytest.raises(ValueError, match=word):
            pipeline.run(rec, pipeline.Request(lf, texture_size=None, **kw))


def _copy_bundle(src: Path, dst: Path) -> Path:
    """A copy of the bundle: large members hard-linked (never written: a test replaces a file
    by unlinking it first), the manifest a real copy (tests rewrite it)."""
    same_fs = os.stat(src).st_dev == os.stat(dst.parent).st_dev
    shutil.copytree(src, dst, copy_function=os.link if same_fs else shutil.copy2)
    m = dst / "bundle.json"
    m.unlink()
    shutil.copyfile(src / "bundle.json", m)
    return dst


def _run_cli(*args, model):
    env = dict(os.environ, FACESKETCH_MODEL=str(model))
    return subprocess.run([str(REPO / "tools" / "facesketch"), *args], capture_output=True,
                          text=True, env=env, timeout=300)


@pytest.mark.parametrize("victim", ["head/expressions.npz", "head/parts/eyebrow001.npz",
                                    "head/head.npz"])
def test_missing_head_file_is_named_and_face_still_works(model_dir, tmp_path, victim):
    b = _copy_bundle(model_dir / "bundle", tmp_path / "bundle")
    (b / victim).unlink()
    out = tmp_path / "out"
    r = _run_cli("reconstruct", str(EXAMPLE), "--out", str(out), "--output", "head",
                 "--texture-size", "64", model=b)
    assert r.returncode == 2, r.stderr
    assert victim.split("/")[-1] in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.stderr and not (out / "head.obj").exists()
    r = _run_cli("reconstruct", str(EXAMPLE), "--out", str(out), "--texture-size", "64", model=b)
    assert r.returncode == 0, r.stderr
    assert (out / "face.obj").is_file()


def _crafted(model_dir, tmp_path, mutate):
    from facesketch.core import bundle

    b = _copy_bundle(model_dir / "bundle", tmp_path / "bundle")
    p = b / "head" / "head.npz"
    with np.load(p) as z:
        arrays = {k: z[k].copy() for k in z.files}
    mutate(arrays)
    p.unlink()
    np.savez(p, **arrays)
    doc = json.loads((b / "bundle.json").read_text())
    doc["head"]["files"]["head/head.npz"] = p.stat().st_size
    (b / "bundle.json").write_text(json.dumps(doc))
    return bundle.ModelBundle.open(b)


@pytest.mark.parametrize("mutate", [
    lambda a: a["ext"].__setitem__((0, 0), np.nan),
    lambda a: a.__setitem__("face_index", a["face_index"][:-1]),
    lambda a: a["quads"].__setitem__((0, 0), 10 ** 6),
    lambda a: a.__setitem__("format_version", np.array([99])),
    lambda a: a.pop("fit_p"),
    lambda a: a.__setitem__("x0", a["x0"].astype(np.int64)),
], ids=["nan", "short-face", "index-range", "version", "missing-array", "dtype"])
def test_crafted_head_assets_are_refused(model_dir, tmp_path, rec, mutate):
    from facesketch.core import bundle, head

    b = _crafted(model_dir, tmp_path, mutate)
    with pytest.raises(bundle.BundleError, match="head.npz"):
        head.HeadModel(b, len(rec.mean))


def test_garbage_head_file_is_refused(model_dir, tmp_path, rec):
    from facesketch.core import bundle, head

    b = _copy_bundle(model_dir / "bundle", tmp_path / "bundle")
    p = b / "head" / "head.npz"
    size = p.stat().st_size
    p.unlink()
    p.write_bytes(b"\0" * size)
    with pytest.raises(bundle.BundleError, match="head.npz"):
        head.HeadModel(bundle.ModelBundle.open(b), len(rec.mean))


def test_version1_bundle_makes_faces_and_refuses_heads(model_dir, tmp_path, rec):
    from facesketch.core import bundle

    b = _copy_bundle(model_dir / "bundle", tmp_path / "bundle")
    doc = json.loads((b / "bundle.json").read_text())
    doc["version"] = 1
    doc.pop("head")
    (b / "bundle.json").write_text(json.dumps(doc))
    ob = bundle.ModelBundle.open(b)
    with pytest.raises(bundle.BundleError, match="no head assets"):
        ob.head_files()
    doc["version"] = 4  # a future version (3 adds size_calibration: test_size_prior.py)
    (b / "bundle.json").write_text(json.dumps(doc))
    with pytest.raises(bundle.BundleError, match="version 4"):
        bundle.ModelBundle.open(b)
