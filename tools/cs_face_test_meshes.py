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


ALL = (ict_big_eyes, ict_long_nose, mh_square_jaw)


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
