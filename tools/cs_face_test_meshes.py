"""Stylised character meshes the project did not make itself, for testing make-cs-face.

Generated from the open data at run time (never committed): ICT-FaceKit's neutral head (MIT) and
MakeHuman's base-mesh head (CC0), each in its own topology, warped by smooth space deformations
into cartoon proportions, at their own scale. Each comes with its 83 ground-truth landmarks from
the construction (the same warp applied to known surface points):

* ``ict_big_eyes``: ICT's whole neutral mesh (26,719 vertices: head, eyeballs, teeth, lashes as
  separate parts), eyes enlarged 1.45x about their centres, as OBJ with ICT's UVs (seams; its 7
  UV tiles side by side) and a texture painted from the 3D position (red nose tip, blue eyes,
  skin elsewhere).
* ``ict_long_nose``: ICT's face area only (9,409 vertices), the nose 1.7x longer, the whole
  character 1.25x the size, as OBJ without UVs and a material colour.
* ``mh_square_jaw``: MakeHuman's head (the hm08 body above the neck), quads split along the
  other diagonal than the template's and subdivided once, the jaw widened (square), 0.9x the
  size, as GLB with a baseColorFactor.
* ``procedural_head``: made by a procedure only (:func:`procedural_head`): a superellipsoid head
  (11,954 vertices) with eye sockets and lid creases, a brow ridge, a nose, lips with a mouth
  groove and a chin as relief, big eyes, as OBJ with a material colour; its truth is the front
  surface above each landmark's layout position (the template's layout, scaled and stylised).

Ground truth on ICT: the template's landmark vertices after ICT's registration
(:func:`facesketch.building.ict.register_ict`), projected onto ICT's surface. On MakeHuman: the
landmarks' hm08 vertices (data/landmarks83.json).

``python tools/cs_face_test_meshes.py OUT_DIR`` writes them all (and ``truth.json`` each).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
# the built package (sources + compiled core) first, the sources as a fall-back
for p in (REPO / "build" / "python", REPO / "addon"):
    if p.is_dir() and str(p) not in sys.path:
        sys.path.append(str(p))

from facesketch.core import nonrigid as nr  # noqa: E402

EYE_L, EYE_R, NOSE, MOUTH, OUTLINE = (slice(0, 8), slice(8, 16), slice(36, 48), slice(48, 68),
                                      slice(68, 83))
NOSE_TIP = 47


@dataclass
class TestMesh:
    name: str
    vertices: np.ndarray       # #V by 3 mm
    triangles: np.ndarray      # #F by 3
    landmarks: np.ndarray      # 83 by 3 mm (ground truth)
    corner_uv: np.ndarray | None = None
    texture: np.ndarray | None = None
    color: tuple = (0.8, 0.8, 0.8)
    source_landmarks: np.ndarray | None = None  # the truth before the stylising warp


def _falloff(r):
    u = np.clip(r, 0.0, 1.0)
    return (1.0 - u * u) ** 2


def warp_big_eyes(p, landmarks, factor=1.45, radius_ratio=1.6):
    """Scale each eye region (x, y) about the eye centre, fading out at radius_ratio x the eye's
    half width."""
    out = p.copy()
    for sl in (EYE_L, EYE_R):
        c = landmarks[sl].mean(0)
        rad = radius_ratio * 0.5 * np.ptp(landmarks[sl][:, 0])
        d = p[:, :2] - c[:2]
        w = _falloff(np.linalg.norm(d, axis=1) / rad)
        out[:, :2] += (factor - 1.0) * d * w[:, None]
    return out


def warp_long_nose(p, landmarks, factor=1.7):
    """Stretch the nose forward (z) and a little down about its base plane."""
    nose = landmarks[NOSE]
    tip = landmarks[NOSE_TIP]
    base_z = float(np.median(nose[:, 2])) - 0.25 * (tip[2] - np.median(nose[:, 2]))
    c = nose.mean(0)
    rad = 0.9 * np.ptp(nose[:, 0]) + 0.5 * np.ptp(nose[:, 1])
    w = _falloff(np.linalg.norm((p[:, :2] - c[:2]) / [1.0, 1.4], axis=1) / rad)
    h = np.clip(p[:, 2] - base_z, 0.0, None)
    out = p.copy()
    out[:, 2] += (factor - 1.0) * h * w
    out[:, 1] -= 0.25 * (factor - 1.0) * h * w
    return out


def warp_square_jaw(p, landmarks, amount=0.4):
    """Widen the lower face: x scaled up from the mouth's height to the chin, more at the jaw
    corners than at the midline."""
    mouth_y = float(landmarks[MOUTH][:, 1].mean())
    chin_y = float(landmarks[OUTLINE][7, 1])
    cx = float(landmarks[NOSE_TIP, 0])
    t = np.clip((mouth_y - p[:, 1]) / (mouth_y - chin_y), 0.0, 1.3)
    s = t * t * (3 - 2 * np.minimum(t, 1.0))
    half = 0.5 * np.ptp(landmarks[OUTLINE][:, 0])
    xr = np.clip(np.abs(p[:, 0] - cx) / half, 0.0, 1.2)
    out = p.copy()
    out[:, 0] = cx + (p[:, 0] - cx) * (1.0 + amount * s * xr)
    return out


# ------------------------------------------------------------------------------ sources
def _ict(data):
    from facesketch.building import ict
    from facesketch.building import makehuman as mh

    template = mh.get_template(data)
    tr = ict.register_ict(template, data)
    neutral = np.load(Path(data) / "ict_facekit" / "neutral_vertices_f32.npy").astype(np.float64)
    lm83 = _template_landmark_vertices()
    x = tr.fitted_vertices[lm83]
    cm = ((x - tr.translation) @ tr.rotation) / tr.scale  # template mm -> ICT cm
    face_tris = ict.read_ict_triangles(data, ict.ICT_FACE_POLYGONS)
    face_tris = nr.orient_front(neutral[:ict.ICT_FACE_VERTICES], face_tris)
    surf = nr.Surface(neutral, face_tris)
    _, _, q, _, _ = surf.query(cm)
    return neutral * 10.0, q * 10.0


def _template_landmark_vertices():
    doc = json.loads((REPO / "data" / "landmarks83.json").read_text())
    return np.asarray([e["template_vertex"] for e in doc["landmarks"]], np.int64)


def _read_obj_all(path):
    """ICT's OBJ: vertices, fanned triangles with their corner UVs, polygon count per triangle."""
    verts, uvs, tris, tuv = [], [], [], []
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if line.startswith("v "):
                verts.append([float(t) for t in line.split()[1:4]])
            elif line.startswith("vt "):
                uvs.append([float(t) for t in line.split()[1:3]])
            elif line.startswith("f "):
                ids = [t.split("/") for t in line.split()[1:]]
                vi = [int(i[0]) - 1 for i in ids]
                ti = [int(i[1]) - 1 for i in ids]
                for j in range(1, len(vi) - 1):
                    tris.append((vi[0], vi[j], vi[j + 1]))
                    tuv.append((ti[0], ti[j], ti[j + 1]))
    return (np.asarray(verts), np.asarray(tris, np.int64), np.asarray(uvs)[np.asarray(tuv)])


def _paint(vertices, triangles, corner_uv, landmarks, first, width=2048, height=512):
    """A texture in the mesh's own UV layout painted from the 3D position: skin, a red nose tip
    (within 6 mm), blue around the eye centres (within 60% of the eye's half width)."""
    from facesketch.core import native

    fs = native.load()
    uv = corner_uv.reshape(-1, 2)
    tri = np.arange(len(uv), dtype=np.int32).reshape(-1, 3)
    # later triangles win where UVs overlap (ICT's eye and mouth parts share the face's tile):
    # the first ones (ICT's face and head) go last
    tri = np.concatenate([tri[first:], tri[:first]])
    order = np.concatenate([np.arange(first, len(triangles)), np.arange(first)])
    r = fs.UvRaster(np.ascontiguousarray(uv), tri, width, height, 2)
    t = np.asarray(r.triangle)
    b = np.asarray(r.barycentric, np.float64)
    cov = t >= 0
    p = np.einsum("nj,njc->nc", b[cov], vertices[triangles[order[t[cov]]]])
    skin = np.array([0.85, 0.66, 0.55])
    col = np.broadcast_to(skin, p.shape).copy()
    nose = np.linalg.norm(p - landmarks[NOSE_TIP], axis=1) < 6.0
    col[nose] = (0.9, 0.1, 0.1)
    for sl in (EYE_L, EYE_R):
        c = landmarks[sl].mean(0)
        half = 0.5 * np.ptp(landmarks[sl][:, 0])
        col[np.linalg.norm(p[:, :2] - c[:2], axis=1) < 0.6 * half] = (0.1, 0.2, 0.9)
    img = np.broadcast_to(skin, (height, width, 3)).copy()
    img[cov] = col
    return img.astype(np.float32)


def ict_big_eyes(data) -> TestMesh:
    v, lm = _ict(data)
    _, f, cuv = _read_obj_all(Path(data) / "ict_facekit" / "generic_neutral_mesh.obj")
    cuv[..., 0] /= 7.0  # ICT's 7 UV tiles (u 0..7) side by side in one texture
    f = nr.orient_front(v, f)
    v2 = warp_big_eyes(v, lm)
    lm2 = warp_big_eyes(lm, lm)
    from facesketch.building import ict

    tex = _paint(v2, f, cuv, lm2, len(ict.read_ict_triangles(data, 11144)))
    return TestMesh("ict_big_eyes", v2, f, lm2, cuv, tex, source_landmarks=lm)


def ict_long_nose(data) -> TestMesh:
    from facesketch.building import ict

    v, lm = _ict(data)
    f = ict.read_ict_triangles(data, ict.ICT_FACE_POLYGONS)
    used = np.unique(f)
    remap = -np.ones(len(v), np.int64)
    remap[used] = np.arange(len(used))
    v, f = v[used], remap[f]
    f = nr.orient_front(v, f)
    scale = 1.25
    v2 = warp_long_nose(v, lm) * scale
    lm2 = warp_long_nose(lm, lm) * scale
    return TestMesh("ict_long_nose", v2, f, lm2, color=(0.3, 0.7, 0.4),
                    source_landmarks=lm * scale)


def mh_square_jaw(data) -> TestMesh:
    from facesketch.building import makehuman as mh
    from facesketch.building import template as T

    template = mh.get_template(data)
    base = T.read_base_mesh(data)
    n_body = 13380  # hm08 body vertices (the helpers follow)
    x = T.hm08_to_model(base.vertices, np.asarray(template.origin_hm08_mm))
    quads = base.quads[(base.quads < n_body).all(1)]
    chin_y = x[template.hm08_vertices, 1].min()
    keep = (x[quads, 1].min(1) > chin_y - 45.0)
    q = quads[keep]
    used = np.unique(q)
    remap = -np.ones(len(x), np.int64)
    remap[used] = np.arange(len(used))
    q = remap[q]
    v = x[used]
    tris = np.concatenate([q[:, [0, 1, 3]], q[:, [1, 2, 3]]])  # the other diagonal
    v, tris = _subdivide(v, tris)
    tris = nr.orient_front(v, tris)
    doc = json.loads((REPO / "data" / "landmarks83.json").read_text())
    lm = x[np.asarray([e["hm08_vertex"] for e in doc["landmarks"]])]
    scale = 0.9
    v2 = warp_square_jaw(v, lm) * scale
    lm2 = warp_square_jaw(lm, lm) * scale
    return TestMesh("mh_square_jaw", v2, tris, lm2, color=(0.55, 0.45, 0.85),
                    source_landmarks=lm * scale)


def _subdivide(v, f):
    """Midpoint subdivision (each triangle into 4; the surface is unchanged)."""
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), 1)
    uniq, inv = np.unique(e, axis=0, return_inverse=True)
    inv = inv.ravel()
    mid = len(v) + inv.reshape(3, -1).T  # F by 3: edge (0,1), (1,2), (2,0)
    nv = np.concatenate([v, 0.5 * (v[uniq[:, 0]] + v[uniq[:, 1]])])
    a, b, c = f[:, 0], f[:, 1], f[:, 2]
    m01, m12, m20 = mid[:, 0], mid[:, 1], mid[:, 2]
    nf = np.concatenate([np.stack([a, m01, m20], 1), np.stack([m01, b, m12], 1),
                         np.stack([m20, m12, c], 1), np.stack([m01, m12, m20], 1)])
    return nv, nf


# ------------------------------------------------------------------------------ procedural
#: The procedural head: a superellipsoid (semi-axes mm, exponent) in its own frame.
PROC_AXES = (80.0, 108.0, 92.0)
PROC_EXPONENT = 2.5
PROC_RINGS, PROC_SEGMENTS = 100, 120
EYE_SCALE, MOUTH_SCALE = 1.15, 0.85
GROOVE_MM = 12.0


def _proc_layout(data):
    """Where the features go (83 by 2, x y mm): the template's landmark layout (which point is
    where, in order) scaled to the procedural head (face outline 80% of its width) and made a
    cartoon (eyes 1.15x about their centres, the mouth 0.85x). Only the layout is borrowed; the
    surface is the procedure's."""
    from facesketch.building import makehuman as mh

    t = mh.get_template(data).vertices[_template_landmark_vertices()]
    xy = t[:, :2] - [0.0, t[NOSE_TIP, 1]]
    xy *= 0.8 * 2.0 * PROC_AXES[0] / np.ptp(t[OUTLINE, 0])
    xy[:, 1] -= 12.0  # the nose tip a little below the head's centre
    for sl in (EYE_L, EYE_R):
        c = xy[sl].mean(0)
        xy[sl] = c + EYE_SCALE * (xy[sl] - c)
    c = xy[MOUTH].mean(0)
    xy[MOUTH] = c + MOUTH_SCALE * (xy[MOUTH] - c)
    return xy


def _proc_relief(x, y, xy):
    """The face's relief (mm, added to the superellipsoid's z) at points (x, y), from the
    feature layout ``xy``: eye sockets with a lid crease on the eye contour, a brow ridge, a nose
    (bridge, tip, wings), lips with a mouth groove, a chin."""
    d = np.zeros_like(x)

    def g(u):
        return np.exp(-u * u)

    for sl, brow in ((EYE_L, slice(16, 26)), (EYE_R, slice(26, 36))):
        e = xy[sl]
        c = e.mean(0)
        rx, ry = 0.5 * np.ptp(e[:, 0]), max(0.5 * np.ptp(e[:, 1]), 4.0)
        u = np.sqrt(((x - c[0]) / rx) ** 2 + ((y - c[1]) / ry) ** 2)
        d -= 7.0 * g(u / 1.4)                 # the socket
        d += 3.0 * g(u / 0.75)                # the eyeball inside it
        d -= 1.6 * g((u - 1.0) / 0.12)        # the lid crease on the contour
        b = xy[brow]
        by = b[:, 1].mean()
        bx = b[:, 0].mean()
        d += 4.0 * g((y - by) / 5.0) * g((x - bx) / (0.6 * np.ptp(b[:, 0]) + 1.0))
    nose = xy[NOSE]
    tip = xy[NOSE_TIP]
    top = 0.5 * (xy[EYE_L].mean(0) + xy[EYE_R].mean(0))
    span = top[1] - tip[1]
    along = np.clip((top[1] - y) / span, 0.0, 1.15)  # 0 between the eyes, 1 at the tip
    width = 5.0 + 5.0 * along
    below = np.where(y < tip[1], g((tip[1] - y) / 6.0), 1.0)
    d += (6.0 + 18.0 * along ** 1.5) * g((x - tip[0]) / width) * below * (y < top[1] + 8.0) \
        * g(np.maximum(y - top[1], 0.0) / 6.0)
    for k in (39, 43):  # the alar wings
        d += 4.0 * g(np.hypot(x - nose[k - 36, 0], y - nose[k - 36, 1]) / 6.0)
    m = xy[MOUTH]
    mc = m.mean(0)
    half = 0.5 * np.ptp(m[:, 0])
    d += 6.0 * g((y - mc[1]) / 8.0) * g((x - mc[0]) / (1.2 * half))  # lips
    lips = xy[60:68]  # the inner lip line: the groove (the template's mouth slit goes in it)
    ic, ihalf = lips.mean(0), 0.5 * np.ptp(lips[:, 0])
    d -= GROOVE_MM * g((y - ic[1]) / 2.5) * g(np.maximum(np.abs(x - ic[0]) - ihalf, 0.0) / 3.0)
    chin = xy[OUTLINE][7]
    d += 6.0 * g(np.hypot((x - chin[0]) / 14.0, (y - chin[1] - 14.0) / 9.0))
    return d


def _proc_surface_z(x, y, xy):
    """The front surface's z at (x, y): the superellipsoid's plus the relief (faded out toward
    the silhouette)."""
    a, b, c = PROC_AXES
    n = PROC_EXPONENT
    base = c * np.clip(1.0 - np.abs(x / a) ** n - np.abs(y / b) ** n, 0.0, None) ** (1.0 / n)
    return base + _proc_relief(x, y, xy) * np.clip(3.0 * base / c, 0.0, 1.0)


def procedural_head(data) -> TestMesh:
    """A head made by a procedure only (no scanned or modelled mesh): a superellipsoid
    (PROC_AXES, PROC_EXPONENT) as a UV sphere of PROC_RINGS x PROC_SEGMENTS quads (11,954
    vertices), its front pushed along +Z by :func:`_proc_relief`. The truth is by construction:
    each landmark is the front surface's point above its layout position (:func:`_proc_layout`).
    OBJ without UVs, a material colour."""
    xy = _proc_layout(data)
    a, b, c = PROC_AXES
    e = 2.0 / PROC_EXPONENT

    def sp(w):
        return np.sign(w) * np.abs(w) ** e

    # rings and segments denser on the face (the middle rings, the front segments)
    eta = np.linspace(0.0, np.pi, PROC_RINGS + 1)[1:-1]          # from the top down
    eta = eta + 0.3 * np.sin(2.0 * eta)
    om = np.linspace(0.0, 2.0 * np.pi, PROC_SEGMENTS, endpoint=False)
    om = om - 0.5 * np.sin(om)
    E, O = np.meshgrid(eta, om, indexing="ij")
    # y up, the face toward +Z: omega = 0 is the front
    x = a * sp(np.sin(E)) * sp(np.sin(O))
    y = b * sp(np.cos(E))
    z = c * sp(np.sin(E)) * sp(np.cos(O))
    v = np.stack([x, y, z], -1).reshape(-1, 3)
    front = v[:, 2] > 0
    v[front, 2] = _proc_surface_z(v[front, 0], v[front, 1], xy)
    v = np.concatenate([v, [[0.0, b, 0.0], [0.0, -b, 0.0]]])
    top, bottom = len(v) - 2, len(v) - 1
    idx = np.arange(len(eta) * len(om)).reshape(len(eta), len(om))
    nxt = np.roll(idx, -1, axis=1)
    q = np.stack([idx[:-1], idx[1:], nxt[1:], nxt[:-1]], -1).reshape(-1, 4)
    tris = [q[:, [0, 1, 2]], q[:, [0, 2, 3]],
            np.stack([np.full(len(om), top), idx[0], nxt[0]], 1),
            np.stack([np.full(len(om), bottom), nxt[-1], idx[-1]], 1)]
    f = nr.orient_front(v, np.concatenate(tris).astype(np.int64))
    lm = np.column_stack([xy, _proc_surface_z(xy[:, 0], xy[:, 1], xy)])
    _, _, lm, _, _ = nr.Surface(v, f).query(lm)  # onto the triangles (within 1.7 mm)
    return TestMesh("procedural_head", v, f, lm, color=(0.95, 0.75, 0.4))


ALL = (ict_big_eyes, ict_long_nose, mh_square_jaw, procedural_head)


def write(mesh: TestMesh, out: Path) -> Path:
    """Write the mesh as the file type of its kind; returns the mesh file."""
    from facesketch.core import meshfile, obj, png, native

    out.mkdir(parents=True, exist_ok=True)
    (out / "truth.json").write_text(json.dumps({
        "format": "facesketch.landmarks3d", "version": 1, "units": "mm",
        "points": np.round(mesh.landmarks, 5).tolist()}) + "\n")
    if mesh.name.startswith("mh_"):
        # GLB: corner UVs are not needed (material colour only)
        path = out / "head.glb"
        meshfile.write_glb(path, mesh.vertices, mesh.triangles, color=mesh.color)
        return path
    path = out / "head.obj"
    lines = ["mtllib head.mtl"]
    lines += [f"v {a:.5f} {b:.5f} {c:.5f}" for a, b, c in mesh.vertices]
    if mesh.corner_uv is not None:
        cu = mesh.corner_uv.reshape(-1, 2)
        lines += [f"vt {a:.6f} {b:.6f}" for a, b in cu]
        lines += ["usemtl skin"]
        lines += [f"f {a + 1}/{3 * k + 1} {b + 1}/{3 * k + 2} {c + 1}/{3 * k + 3}"
                  for k, (a, b, c) in enumerate(mesh.triangles)]
    else:
        lines += ["usemtl skin"] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.triangles]
    path.write_text("\n".join(lines) + "\n")
    mtl = f"newmtl skin\nKd {mesh.color[0]} {mesh.color[1]} {mesh.color[2]}\n"
    if mesh.texture is not None:
        (out / "skin.png").write_bytes(png.encode_png(mesh.texture, native=native.load()))
        mtl += "map_Kd skin.png\n"
    (out / "head.mtl").write_text(mtl)
    del obj
    return path


def main(argv=None) -> int:
    from facesketch.core.paths import data_dir

    args = argv if argv is not None else sys.argv[1:]
    out = Path(args[0] if args else REPO / "build" / "cs_face_test_meshes")
    data = data_dir()
    for make in ALL:
        m = make(data)
        p = write(m, out / m.name)
        print(f"{m.name}: {len(m.vertices)} vertices, {len(m.triangles)} triangles -> {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
