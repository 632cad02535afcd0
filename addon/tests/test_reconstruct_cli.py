"""`tools/facesketch reconstruct` (INTERFACE.md): outputs, accuracy and bad-input handling.

A valid landmark file is made from the model: held-out subject 0's 83 landmarks projected with a
known perspective camera. Every case runs the real command line in a subprocess.
"""

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO

TOOL = REPO / "tools" / "facesketch"
W = H = 1024
DISTANCE_MM = 650.0
FOCAL_PX = 0.7 * 1024 * DISTANCE_MM / 200
TIMING_KEYS = ("load", "landmarks3d", "surface", "texture", "total")
METHODS = ("meshik", "rbf", "linear", "mean")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------- helpers

def run(*args, timeout=300):
    return subprocess.run([str(TOOL), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=str(REPO))


def reconstruct(landmarks, out, *options):
    return run("reconstruct", landmarks, "--out", out, *options)


def write_doc(path: Path, doc) -> Path:
    # json.dumps writes NaN / Infinity literals for non-finite floats (allow_nan=True).
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def read_obj(path: Path):
    v, vt, f, mtllib = [], [], [], []
    for line in path.read_text().splitlines():
        if line.startswith("v "):
            v.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("vt "):
            vt.append([float(x) for x in line.split()[1:3]])
        elif line.startswith("f "):
            f.append([int(c.split("/")[0]) for c in line.split()[1:]])
        elif line.startswith("mtllib"):
            mtllib.append(line.split(None, 1)[1].strip())
    return np.array(v), np.array(vt), np.array(f), mtllib


def rigid_error(native, src, dst, with_scale=False):
    """Mean per-point distance after aligning src onto dst (rigid unless with_scale)."""
    src = np.ascontiguousarray(src, np.float64)
    dst = np.ascontiguousarray(dst, np.float64)
    aligned = np.asarray(native.similarity_transform(src, dst, with_scale).apply(src))
    return float(np.linalg.norm(aligned - dst, axis=1).mean())


# ---------------------------------------------------------------- fixtures

@pytest.fixture(scope="module")
def truth(model_dir, model):
    verts = np.load(model_dir / "dataset" / "heldout_vertices.npy")[0]
    return verts, verts[list(model.landmark_vertices)]


@pytest.fixture(scope="module")
def valid_doc(native, truth):
    _, lm = truth
    cam = native.Camera(native.Projection.PERSPECTIVE, FOCAL_PX, (512, 512), W, H)
    pts = np.asarray(native.LandmarkEstimator.project(np.ascontiguousarray(lm), cam,
                                                      np.array([0, 0, DISTANCE_MM]), 0.0))
    assert pts.shape == (83, 2) and np.isfinite(pts).all()
    return {"format": "facesketch.landmarks", "version": 1,
            "image": {"width": W, "height": H},
            "camera": {"model": "perspective", "focal_length_px": FOCAL_PX,
                       "principal_point": [512, 512]},
            "points": pts.tolist()}


def doc_copy(doc):
    return json.loads(json.dumps(doc))


@pytest.fixture(scope="module")
def valid_file(valid_doc, tmp_path_factory):
    return write_doc(tmp_path_factory.mktemp("lm") / "subject0.json", valid_doc)


@pytest.fixture(scope="module")
def default_run(valid_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("default") / "out"
    r = reconstruct(valid_file, out)
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture(scope="module")
def method_runs(valid_file, tmp_path_factory):
    base = tmp_path_factory.mktemp("methods")
    outs = {}
    for m in METHODS:
        out = base / m
        r = reconstruct(valid_file, out, "--method", m, "--no-texture")
        assert r.returncode == 0, f"--method {m}: {r.stderr}"
        outs[m] = out
    return outs


# ---------------------------------------------------------------- success

def test_success_writes_every_output(default_run, model):
    out = default_run
    names = {p.name for p in out.iterdir()}
    assert {"face.obj", "face.mtl", "face_texture.png", "landmarks3d.json",
            "report.json"} <= names
    # nothing temporary left beside or inside the output
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_obj_has_template_topology_uvs_and_material(default_run, model):
    v, vt, f, mtllib = read_obj(default_run / "face.obj")
    assert v.shape == (2041, 3) and np.isfinite(v).all()
    assert vt.shape == (2041, 2)
    assert f.shape == (3940, 3)
    np.testing.assert_array_equal(f - 1, np.asarray(model.triangles))
    np.testing.assert_allclose(vt, np.asarray(model.uv), atol=1e-5)
    assert mtllib == ["face.mtl"]


def test_mtl_references_the_png_texture(default_run):
    mtl = (default_run / "face.mtl").read_text()
    assert any(line.split()[:2] == ["map_Kd", "face_texture.png"] for line in mtl.splitlines())
    assert (default_run / "face_texture.png").read_bytes()[:8] == PNG_MAGIC


def test_landmarks3d_json_has_83_finite_points(default_run):
    doc = json.loads((default_run / "landmarks3d.json").read_text())
    pts = np.array(doc["points"], float)
    assert pts.shape == (83, 3) and np.isfinite(pts).all()


def test_report_has_nonnegative_timings(default_run):
    rep = json.loads((default_run / "report.json").read_text())
    t = rep["timings_ms"]
    for k in TIMING_KEYS:
        assert k in t, k
        assert isinstance(t[k], (int, float)) and not isinstance(t[k], bool), k
        assert math.isfinite(t[k]) and t[k] >= 0, (k, t[k])
    assert rep["settings"]["method"] == "meshik"
    assert rep["landmarks3d"]["placed"] == 83
    assert rep["landmarks3d"]["camera_from_file"] is True


def test_vertices_are_in_template_order(method_runs, model, native):
    # --method mean is the mean face similarity-aligned to the landmarks: the written vertices,
    # aligned back onto the model's mean face, must match vertex for vertex.
    v, _, _, _ = read_obj(method_runs["mean"] / "face.obj")
    mean = np.asarray(model.mean_vertices)
    assert v.shape == mean.shape
    assert rigid_error(native, v, mean, with_scale=True) < 1e-3
    # and meshik's landmark vertices sit at the estimated 3D landmarks
    v, _, _, _ = read_obj(method_runs["meshik"] / "face.obj")
    lm3 = np.array(json.loads((method_runs["meshik"] / "landmarks3d.json").read_text())["points"])
    d = np.linalg.norm(v[list(model.landmark_vertices)] - lm3, axis=1)
    assert d.mean() < 2.0, d.mean()


def test_no_texture_writes_no_material(method_runs):
    out = method_runs["meshik"]
    assert (out / "face.obj").is_file() and (out / "report.json").is_file()
    assert (out / "landmarks3d.json").is_file()
    assert not (out / "face.mtl").exists()
    assert not (out / "face_texture.png").exists()
    _, vt, _, mtllib = read_obj(out / "face.obj")
    assert mtllib == []
    assert "usemtl" not in (out / "face.obj").read_text()
    assert len(vt) == 2041


def test_every_method_works_and_gives_different_surfaces(method_runs):
    surf = {}
    for m, out in method_runs.items():
        rep = json.loads((out / "report.json").read_text())
        assert rep["settings"]["method"] == m
        v, _, f, _ = read_obj(out / "face.obj")
        assert v.shape == (2041, 3) and f.shape == (3940, 3) and np.isfinite(v).all()
        surf[m] = v
    for i, a in enumerate(METHODS):
        for b in METHODS[i + 1:]:
            diff = np.abs(surf[a] - surf[b]).max()
            assert diff > 0.05, f"{a} and {b} give the same surface (max diff {diff} mm)"


def test_projection_parallel_is_used_and_recorded(valid_file, tmp_path):
    out = tmp_path / "out"
    r = reconstruct(valid_file, out, "--projection", "parallel")
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["settings"]["projection"] == "parallel"
    assert rep["landmarks3d"]["projection"] == "parallel"
    v, _, _, _ = read_obj(out / "face.obj")
    assert v.shape == (2041, 3) and np.isfinite(v).all()


def test_parallel_camera_model_in_file(valid_doc, tmp_path):
    doc = doc_copy(valid_doc)
    doc["camera"] = {"model": "parallel", "principal_point": [512, 512]}
    out = tmp_path / "out"
    r = reconstruct(write_doc(tmp_path / "par.json", doc), out)
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "report.json").read_text())["settings"]["projection"] == "parallel"


def test_points_left_null_still_reconstruct(valid_doc, tmp_path):
    doc = doc_copy(valid_doc)
    missing = [0, 5, 17, 30, 40, 47, 55, 70, 76, 82]
    for i in missing:
        doc["points"][i] = None
    out = tmp_path / "out"
    r = reconstruct(write_doc(tmp_path / "nulls.json", doc), out)
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["landmarks3d"]["placed"] == 83 - len(missing)
    lm = json.loads((out / "landmarks3d.json").read_text())
    pts = np.array(lm["points"], float)
    assert pts.shape == (83, 3) and np.isfinite(pts).all()
    assert [i for i, p in enumerate(lm["placed"]) if not p] == missing


def test_file_without_camera(valid_doc, tmp_path):
    doc = doc_copy(valid_doc)
    del doc["camera"]
    out = tmp_path / "out"
    r = reconstruct(write_doc(tmp_path / "nocam.json", doc), out)
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["landmarks3d"]["camera_from_file"] is False
    assert rep["settings"]["projection"] == "perspective"
    v, _, _, _ = read_obj(out / "face.obj")
    assert v.shape == (2041, 3) and np.isfinite(v).all()


# ---------------------------------------------------------------- accuracy

def test_landmarks3d_close_to_truth(default_run, truth, native):
    _, lm_true = truth
    est = np.array(json.loads((default_run / "landmarks3d.json").read_text())["points"], float)
    err = rigid_error(native, est, lm_true, with_scale=True)
    assert err < 3.0, f"mean 3D landmark error {err:.2f} mm after similarity alignment"


def test_meshik_closer_to_truth_than_mean_face(default_run, truth, model, native):
    v_true, _ = truth
    v, _, _, _ = read_obj(default_run / "face.obj")
    e_meshik = rigid_error(native, v, v_true)
    e_mean = rigid_error(native, np.asarray(model.mean_vertices), v_true)
    assert e_meshik < e_mean, f"meshik {e_meshik:.2f} mm vs mean face {e_mean:.2f} mm"


# ---------------------------------------------------------------- bad input

def _points_modified(doc, fn):
    d = doc_copy(doc)
    fn(d)
    return d


def _bad_cases():
    """name -> (make(doc, dir) -> (file, extra args), text the message must contain or None
    for the file name)."""

    def doc_case(fn, text=None):
        def make(doc, d):
            return write_doc(d / "bad_landmarks.json", _points_modified(doc, fn)), []
        return make, text

    def raw_case(content: bytes, text=None):
        def make(doc, d):
            p = d / "bad_landmarks.json"
            p.write_bytes(content)
            return p, []
        return make, text

    def option_case(args, text):
        def make(doc, d):
            return write_doc(d / "good_landmarks.json", doc), list(args)
        return make, text

    def set_point(i, value):
        def fn(d):
            d["points"][i] = value
        return fn

    def identical(d):
        d["points"] = [[400.0, 500.0]] * 83

    def collinear(d):
        d["points"] = [[100.0 + 5 * i, 200.0 + 3 * i] for i in range(83)]

    def two_placed(d):
        d["points"] = [d["points"][0], d["points"][40]] + [None] * 81

    def delete(key):
        def fn(d):
            del d[key]
        return fn

    def image(key, value):
        def fn(d):
            d["image"][key] = value
        return fn

    def camera(key, value):
        def fn(d):
            d["camera"][key] = value
        return fn

    def version2(d):
        d["version"] = 2

    def missing_file(doc, d):
        return d / "no_such_landmarks.json", []

    def missing_model(doc, d):
        return (write_doc(d / "good_landmarks.json", doc),
                ["--model", str(d / "no_such_model_dir")])

    return {
        "82_points": doc_case(lambda d: d["points"].pop()),
        "nan_point": doc_case(set_point(3, [float("nan"), 500.0])),
        "infinite_point": doc_case(set_point(3, [300.0, float("inf")])),
        "string_point": doc_case(set_point(3, ["300", 500.0])),
        "all_identical": doc_case(identical),
        "all_collinear": doc_case(collinear),
        "two_placed": doc_case(two_placed),
        "width_0": doc_case(image("width", 0)),
        "negative_height": doc_case(image("height", -1024)),
        "missing_image": doc_case(delete("image")),
        "unknown_camera_model": doc_case(camera("model", "fisheye")),
        "focal_length_0": doc_case(camera("focal_length_px", 0)),
        "version_2": doc_case(version2),
        "other_format": raw_case(b'{"format": "x"}'),
        "not_json": raw_case(b"this is not json {\n"),
        "binary": raw_case(bytes(range(256)) * 4),
        "missing_file": (missing_file, "no_such_landmarks.json"),
        "missing_model_dir": (missing_model, "no_such_model_dir"),
        "gender_other": option_case(["--gender", "other"], "other"),
        "ethnicity_martian": option_case(["--ethnicity", "martian"], "martian"),
        "method_foo": option_case(["--method", "foo"], "foo"),
        "projection_fisheye": option_case(["--projection", "fisheye"], "fisheye"),
        "skin_tone_12": option_case(["--skin-tone", "12"], "12"),
    }


BAD = _bad_cases()


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_exits_2_with_one_line_and_writes_nothing(case, valid_doc, tmp_path):
    make, text = BAD[case]
    src = tmp_path / "in"
    src.mkdir()
    path, extra = make(valid_doc, src)
    out = tmp_path / "out_dir" / "result"   # neither level exists beforehand
    r = reconstruct(path, out, *extra)
    lines = r.stderr.splitlines()
    assert r.returncode == 2, f"exit {r.returncode}, stderr: {r.stderr!r}"
    assert "Traceback" not in r.stderr, r.stderr
    assert len(lines) == 1, f"expected one stderr line, got {len(lines)}: {r.stderr!r}"
    assert (text or path.name) in lines[0], f"{text or path.name!r} not named in {lines[0]!r}"
    assert not out.exists(), "--out directory was created"
    assert not out.parent.exists(), "parent of --out was created"
    assert r.stdout == ""


# ---------------------------------------------------------------- existing --out

def test_existing_out_is_overwritten_and_other_files_kept(valid_file, tmp_path):
    out = tmp_path / "existing"
    out.mkdir()
    (out / "notes.txt").write_text("keep me\n")
    for name in ("face.obj", "face.mtl", "face_texture.png", "landmarks3d.json", "report.json"):
        (out / name).write_text("stale\n")
    r = reconstruct(valid_file, out)
    assert r.returncode == 0, r.stderr
    assert (out / "notes.txt").read_text() == "keep me\n"
    v, vt, f, _ = read_obj(out / "face.obj")
    assert v.shape == (2041, 3) and f.shape == (3940, 3)
    assert (out / "face_texture.png").read_bytes()[:8] == PNG_MAGIC
    assert "map_Kd" in (out / "face.mtl").read_text()
    assert len(json.loads((out / "landmarks3d.json").read_text())["points"]) == 83
    assert "timings_ms" in json.loads((out / "report.json").read_text())
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".facesketch-")]


# ---------------------------------------------------------------- bad input beyond the brief's list
# Same contract (INTERFACE.md: exit 2, one stderr line naming the file or the bad value, no
# traceback, nothing written), inputs found while probing.

def _extra_bad_cases():
    def option(args, text):
        def make(doc, d):
            return write_doc(d / "good_landmarks.json", doc), list(args)
        return make, text

    def raw(text_content):
        def make(doc, d):
            p = d / "bad_landmarks.json"
            p.write_text(text_content)
            return p, []
        return make, None

    def huge(doc, d):
        e = doc_copy(doc)
        e["points"] = [[1e300 * (i % 3 + 1), 1e300 * (i % 5 + 1)] for i in range(83)]
        return write_doc(d / "bad_landmarks.json", e), []

    return {
        # argparse's own errors print a multi-line usage block
        "skin_tone_not_an_int": option(["--skin-tone", "abc"], "abc"),
        # json.loads raises RecursionError; the message does not name the file
        "deeply_nested_json": raw("[" * 100000 + "]" * 100000),
        # finite but overflowing coordinates: numpy RuntimeWarnings on stderr, native message
        "huge_coordinates": (huge, None),
    }


EXTRA_BAD = _extra_bad_cases()


@pytest.mark.parametrize("case", sorted(EXTRA_BAD))
def test_more_bad_input_exits_2_with_one_line(case, valid_doc, tmp_path):
    make, text = EXTRA_BAD[case]
    src = tmp_path / "in"
    src.mkdir()
    path, extra = make(valid_doc, src)
    out = tmp_path / "out_dir" / "result"
    r = reconstruct(path, out, *extra)
    lines = r.stderr.splitlines()
    assert r.returncode == 2, f"exit {r.returncode}, stderr: {r.stderr!r}"
    assert "Traceback" not in r.stderr, r.stderr
    assert len(lines) == 1, f"expected one stderr line, got {len(lines)}: {r.stderr!r}"
    assert (text or path.name) in lines[0], f"{text or path.name!r} not named in {lines[0]!r}"
    assert not out.exists()
