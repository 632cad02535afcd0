"""make-cs-face (facesketch.core.wrap, meshfile, line_render): readers, refusals, the CLI."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from facesketch.core import meshfile, obj, wrap

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))
import cs_face_test_meshes as tm  # noqa: E402


def _ellipsoid(level=4, radii=(80.0, 100.0, 90.0), offset=(0.0, 0.0, 0.0)):
    v = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, -1]], float)
    f = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1], [5, 2, 1], [5, 3, 2], [5, 4, 3],
                  [5, 1, 4]])
    for _ in range(level):
        v, f = tm._subdivide(v, f)
    return v / np.linalg.norm(v, axis=1, keepdims=True) * radii + offset, f


def _mesh(v, f):
    return meshfile.CharacterMesh(v, f, None, None, np.array([0.8, 0.8, 0.8]))


@pytest.fixture(scope="module")
def wm(model_dir):
    return wrap.load_model(model_dir)


# ------------------------------------------------------------------------------- readers
def test_obj_corners_keep_uv_seams(tmp_path):
    p = tmp_path / "quad.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt .5 .5\n"
                 "f 1/1 2/2 3/3 4/4\nf 1/5 3/3 2/2\n")
    v, f, cuv, libs = obj.read_obj_corners(p)
    assert len(v) == 4 and f.tolist() == [[0, 1, 2], [0, 2, 3], [0, 2, 1]]
    assert cuv.shape == (3, 3, 2) and cuv[2, 0].tolist() == [0.5, 0.5]  # vertex 1 has two UVs
    assert obj.read_obj(p)[2] is None  # the per-vertex reader still gives up on seams
    p.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1/7 2/1 3/1\nvt 0 0\n")
    with pytest.raises(ValueError, match="texture coordinate index out of range"):
        obj.read_obj_corners(p)


def test_glb_round_trip_and_refusals(tmp_path, native):
    from facesketch.core import png

    v, f = _ellipsoid(2)
    uv = (v[:, :2] - v[:, :2].min(0)) / np.ptp(v[:, :2], axis=0)
    tex = np.zeros((8, 8, 3), np.float32)
    tex[..., 0] = 1.0
    p = tmp_path / "m.glb"
    meshfile.write_glb(p, v, f, uv, png.encode_png(tex, native=native), color=(0.5, 1.0, 1.0))
    m = meshfile.load_mesh(p)
    assert np.allclose(m.vertices, v, atol=1e-4) and (m.triangles == f).all()
    assert np.allclose(m.corner_uv, uv[f], atol=1e-6)  # V flipped back to OBJ's convention
    assert np.allclose(m.texture[0, 0], [0.5, 0, 0])  # texture x baseColorFactor
    data = p.read_bytes()
    (tmp_path / "t.glb").write_bytes(data[:40])
    with pytest.raises(ValueError, match="t.glb: truncated"):
        meshfile.load_mesh(tmp_path / "t.glb")
    (tmp_path / "x.glb").write_bytes(b"glTX" + data[4:])
    with pytest.raises(ValueError, match="not a glTF 2.0 binary"):
        meshfile.load_mesh(tmp_path / "x.glb")
    g = tmp_path / "bad.gltf"
    g.write_text(json.dumps({"asset": {"version": "2.0"}, "meshes": []}))
    with pytest.raises(ValueError, match="bad.gltf: the glTF file has no mesh"):
        meshfile.load_mesh(g)
    with pytest.raises(ValueError, match="not an OBJ, .gltf or .glb"):
        meshfile.load_mesh(tmp_path / "truth.json" if False else _touch(tmp_path / "m.ply"))


def _touch(p):
    p.write_text("ply\n")
    return p


# ------------------------------------------------------------------------------- refusals
def test_prepare_mesh_refusals(monkeypatch):
    v, f = _ellipsoid(3)
    with pytest.raises(ValueError, match="no faces"):
        wrap.prepare_mesh(_mesh(v, f[:0]), "m.obj")
    v2, f2 = _ellipsoid(3, offset=(300.0, 0, 0))
    two = _mesh(np.concatenate([v, v2]), np.concatenate([f, f2 + len(v)]))
    with pytest.raises(ValueError, match="several disconnected parts \\(2\\); the largest holds 50%"):
        wrap.prepare_mesh(two, "m.obj")
    with pytest.raises(ValueError, match="non-manifold mess"):
        wrap.prepare_mesh(_mesh(v, np.concatenate([f, f[:, ::-1], f])), "m.obj")
    monkeypatch.setattr(wrap, "MAX_VERTICES", 100)
    with pytest.raises(ValueError, match="258 vertices, at most 100"):
        wrap.prepare_mesh(_mesh(v, f), "m.obj")


def test_dominant_part_is_kept_and_the_rest_dropped():
    v, f = _ellipsoid(4)
    v2, f2 = _ellipsoid(2, radii=(10.0, 10.0, 10.0), offset=(30.0, 20.0, 95.0))  # an "eyeball"
    m, info = wrap.prepare_mesh(_mesh(np.concatenate([v, v2]), np.concatenate([f, f2 + len(v)])))
    assert info["parts"] == 2 and info["dropped_parts"] == 1
    assert len(m.vertices) == len(v) and np.allclose(m.vertices, v)


def test_no_frontal_face_on_an_egg(wm):
    v, f = _ellipsoid(4)
    with pytest.raises(ValueError, match="egg.obj: no frontal face found \\(landmark detector "
                                         "confidence 0\\.[0-4]") as cli:
        wrap.wrap_mesh(_mesh(v, f), wm, where="egg.obj")
    assert "+Z and +Y up? else place the landmarks: --landmarks FILE" in str(cli.value)
    with pytest.raises(ValueError, match="no frontal face found") as blender:
        wrap.wrap_mesh(_mesh(v, f), wm, where="'Egg'", caller="blender")
    msg = str(blender.value)  # Blender's frame and its landmark empties, not the CLI's
    assert "toward \u2212Y (Blender's front view) with Z up" in msg and "83 landmark empties" in msg
    assert "--landmarks" not in msg and "+Y up" not in msg


def _cube(n=24, half=80.0):
    """A closed cube mesh (each side an n by n grid of quads split in two), mm."""
    g = np.linspace(-1.0, 1.0, n + 1)
    verts, tris = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            a, b = np.meshgrid(g, g, indexing="ij")
            p = np.zeros((n + 1, n + 1, 3))
            p[..., axis] = sign
            p[..., (axis + 1) % 3], p[..., (axis + 2) % 3] = a, b
            base = sum(len(x) for x in verts)
            idx = base + np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
            q = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1)
            q = q.reshape(-1, 4)
            t = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
            tris.append(t if sign > 0 else t[:, ::-1])
            verts.append(p.reshape(-1, 3))
    v = np.concatenate(verts) * half
    f = np.concatenate(tris)
    uniq, inv = np.unique(np.round(v, 6), axis=0, return_inverse=True)  # weld the edges
    return uniq, inv.ravel()[f]


@pytest.mark.parametrize("shape", ["sphere", "cube"])
def test_no_frontal_face_on_a_sphere_or_a_cube(wm, shape):
    """Several detection starts (sizes, nose candidates) must not make a face out of a sphere or
    a cube: each is refused as "no frontal face found", with the reason."""
    v, f = _ellipsoid(5, radii=(90.0, 90.0, 90.0)) if shape == "sphere" else _cube()
    m = _mesh(v, f)
    m.triangles = wrap._nr.orient_front(m.vertices, m.triangles)
    with pytest.raises(ValueError, match=f"{shape}.obj: no frontal face found \\((landmark "
                                         "detector confidence 0\\.[0-4]|the detected points)"):
        wrap.wrap_mesh(m, wm, where=f"{shape}.obj")


def test_a_binary_file_is_not_an_obj(tmp_path):
    p = tmp_path / "sketch.obj"
    p.write_bytes(b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR" + bytes(64))
    with pytest.raises(ValueError, match="sketch.obj: not an OBJ file"):
        obj.read_obj(p)


def test_landmark_file_refusals(tmp_path):
    p = tmp_path / "l.json"
    p.write_text(json.dumps({"format": "facesketch.landmarks3d", "version": 1,
                             "points": [[0, 0, 0]] * 82}))
    with pytest.raises(ValueError, match="l.json: expected 83 points, got 82"):
        wrap.read_landmarks(p)
    p.write_text(json.dumps({"format": "facesketch.landmarks3d", "version": 1,
                             "points": [[0, 0, "x"]] + [[0, 0, 0]] * 82}))
    with pytest.raises(ValueError, match="point 0 must be"):
        wrap.read_landmarks(p)
    p.write_text(json.dumps({"format": "facesketch.landmarks", "version": 1,
                             "image": {"width": 64, "height": 64}, "points": [None] * 83}))
    with pytest.raises(ValueError, match="written by make-cs-face"):
        wrap.read_landmarks(p)


# ------------------------------------------------------------------------------- CLI
def _cli(*args, env=None):
    return subprocess.run([str(REPO / "tools" / "facesketch"), *map(str, args)],
                          capture_output=True, text=True, env=env, timeout=300)


def test_cli_bad_inputs_exit_2_with_one_line_and_write_nothing(tmp_path, model_dir):
    out = tmp_path / "out"
    r = _cli("make-cs-face", tmp_path / "missing.obj", "--out", out, "--model", model_dir,
             "--quiet")
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert r.stderr.startswith("facesketch: ") and "missing.obj: no such mesh file" in r.stderr
    bad = tmp_path / "flat.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    r = _cli("make-cs-face", bad, "--out", out, "--model", model_dir)
    assert r.returncode == 2 and "no vertices or no faces" in r.stderr and "Traceback" not in r.stderr
    v, f = _ellipsoid(4)
    egg = tmp_path / "egg.obj"
    obj.write_obj(egg, v, f)
    r = _cli("make-cs-face", egg, "--out", out, "--model", model_dir)
    assert r.returncode == 2 and "no frontal face found" in r.stderr.splitlines()[-1]
    assert not out.exists()


def test_implausible_size_is_refused_with_the_fix():
    """A character 1000x too big (a model in mm imported into Blender as metres: the goblin came
    in 155 m wide) or too small is refused before any detection, naming its size and the scale
    that fixes it in the caller's units; a face-sized mesh passes unchanged."""
    v, f = _ellipsoid(3)  # 160 mm wide
    wrap.prepare_mesh(_mesh(v, f), "ok.obj")
    with pytest.raises(ValueError, match="'Goblin': the mesh is 160 m wide; a face is about "
                                         "0.15 m: if it was modelled in millimetres, scale it "
                                         "by 0.001"):
        wrap.prepare_mesh(_mesh(v * 1000, f), "'Goblin'", caller="blender")
    with pytest.raises(ValueError, match="m.obj: the mesh is 0.16 mm wide; a face is about "
                                         "150 mm .*if it was modelled in metres, scale it by "
                                         "1000"):
        wrap.prepare_mesh(_mesh(v / 1000, f), "m.obj")


def test_too_few_faces_in_the_artists_words():
    v, f = _cube(1)  # a plain cube: 12 triangles
    with pytest.raises(ValueError, match="'Cube': the mesh has too few faces to be a face: 12 "
                                         "triangles") as e:
        wrap.prepare_mesh(_mesh(v, f), "'Cube'")
    assert "non-degenerate" not in str(e.value)
