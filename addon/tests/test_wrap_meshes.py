"""make-cs-face on three character meshes the project did not make (ICT-FaceKit MIT, MakeHuman
CC0), in their own topologies and stylised proportions, generated at test time from the open
data by tools/cs_face_test_meshes.py (never committed). Ground-truth landmarks come from the
construction."""

import json
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))
import cs_face_test_meshes as tm  # noqa: E402

from facesketch.core import cartoon, meshfile, obj, wrap  # noqa: E402

#: Automatic landmarks (front line drawings from several starts, the sketch detector, the
#: median of the passes shaped like a face, then the fit, detected points at weight 0.1)
#: against the truth, mean over the 83 wrapped landmarks, mm: measured 3.2 (big eyes), 3.8 (long
#: nose), 3.2 (MakeHuman) (it was 5.0 / 5.4 / 3.7 with one start and weight 0.25). The issue's
#: goal (2 mm) is not met; docs/addon.md.
DETECTED_MEAN_MM = {"ict_big_eyes": 3.8, "ict_long_nose": 4.4, "mh_square_jaw": 3.9}
#: ... on the bundled styles (template topology: their landmark vertices are the truth), mm:
#: measured 2.7 (elf) to 8.1 (chibi); toon and chibi were not found before (confidence 0.36).
STYLE_MEAN_MM = 9.5


@pytest.fixture(scope="module")
def wm(model_dir):
    return wrap.load_model(model_dir)


@pytest.fixture(scope="module")
def meshes(data_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("cs_meshes")
    got = {}
    for make in tm.ALL:
        m = make(data_dir)
        got[m.name] = (m, tm.write(m, out / m.name))
    return got


def _measures(p):
    """Feature sizes from 83 landmarks: eye width, nose length (tip ahead of the alar base),
    jaw width at the mouth corners' height over the face width at the eyes, and the eye
    distance (the scale)."""
    eye = 0.5 * (np.ptp(p[0:8, 0]) + np.ptp(p[8:16, 0]))
    iod = np.linalg.norm(p[0:8].mean(0) - p[8:16].mean(0))
    nose = p[47, 2] - 0.5 * (p[39, 2] + p[43, 2])
    jaw = np.ptp(p[[73, 77], 0]) / np.ptp(p[[68, 82], 0])
    return {"eye/iod": eye / iod, "nose/iod": nose / iod, "jaw": jaw}


def _wrapped_landmarks(out, report, wm):
    v, _, _ = obj.read_obj(out / "face.obj")
    sim = report["similarity"]
    return sim["scale"] * v @ np.asarray(sim["rotation"]).T + sim["translation_mm"], v


@pytest.mark.parametrize("name", ["ict_big_eyes", "ict_long_nose", "mh_square_jaw"])
def test_wrap_with_true_landmarks(name, meshes, wm, tmp_path):
    m, path = meshes[name]
    out = tmp_path / "cs"
    t0 = time.perf_counter()
    rep = wrap.make_cs_face(path, out, path.parent / "truth.json", wrap_model=wm)
    wall = time.perf_counter() - t0
    # landmark residual <= 2 mm at the character's scale, no folds
    assert rep["landmark_residual_mm"]["max"] <= 2.0, rep["landmark_residual_mm"]
    assert rep["folded_triangles"] == 0 and rep["degenerate_triangles"] == 0
    sd = rep["surface_distance_template_to_character_mm"]["covered"]
    assert sd["mean"] < 1.0 and sd["p95"] < 3.0, sd
    assert wall < 20.0
    # features kept: the wrapped CS-face's proportions are the character's
    cv, v = _wrapped_landmarks(out, rep, wm)
    got = _measures(cv[wm.landmark_vertices])
    want = _measures(m.landmarks)
    for k in got:
        assert abs(got[k] / want[k] - 1) < 0.06, (k, got[k], want[k])
    # ... which are the stylised ones, not the source's (so the style is really there)
    src = _measures(m.source_landmarks)
    key = {"ict_big_eyes": "eye/iod", "ict_long_nose": "nose/iod", "mh_square_jaw": "jaw"}[name]
    assert want[key] > 1.1 * src[key] and got[key] > 1.1 * src[key], (key, got[key], src[key])
    # the CS-face loads as --cartoon does
    cs = cartoon.load_cs_face(out / "face.obj", wm.triangles, None)
    assert cs.texture.shape == (512, 512, 3)
    fit = json.loads((out / "fit.json").read_text())
    assert fit["landmarks"]["source"] == "file (3d)"
    # texture: the character's colour at known spots
    raster = wm.fs.UvRaster(wm.uv, wm.triangles.astype(np.int32), 512, 512, 0)
    tri = np.asarray(raster.triangle)

    def texel_of(vertex):
        ij = np.argwhere(np.isin(tri, np.flatnonzero((wm.triangles == vertex).any(1))))
        return cs.texture[ij[:, 0], ij[:, 1]].mean(0)

    if name == "ict_big_eyes":
        assert np.abs(texel_of(wm.landmark_vertices[47]) - (0.9, 0.1, 0.1)).max() < 0.12
        cheek = int(np.argmin(np.linalg.norm(wm.mean - [45.0, -15.0, 60.0], axis=1)))
        assert np.abs(texel_of(cheek) - (0.85, 0.66, 0.55)).max() < 0.05
        assert rep["texture"]["source"] == "texture" and rep["mesh_check"]["dropped_parts"] > 0
    else:  # no texture: the material colour everywhere
        assert np.abs(cs.texture - np.asarray(m.color, np.float32)).max() < 1 / 255 + 1e-6
        assert rep["texture"]["source"] == "material colour"


@pytest.mark.parametrize("name", ["ict_big_eyes", "ict_long_nose", "mh_square_jaw"])
def test_wrap_with_detected_landmarks(name, meshes, wm, tmp_path):
    m, path = meshes[name]
    out = tmp_path / "cs"
    t0, c0 = time.perf_counter(), time.process_time()
    rep = wrap.make_cs_face(path, out, None, wrap_model=wm)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    print(f"{name}: {len(m.vertices)} vertices, wall {wall:.2f} s, cpu {cpu:.2f} s")
    # the goal for a 20k-vertex head (ict_big_eyes: 26,719): CPU time, since the wall
    # clock of a shared 2-core machine depends on its other jobs (both are printed)
    assert cpu <= 10.0
    assert rep["folded_triangles"] == 0
    assert rep["landmarks"]["source"] == "detected"
    cv, _ = _wrapped_landmarks(out, rep, wm)
    err = np.linalg.norm(cv[wm.landmark_vertices] - m.landmarks, axis=1)
    print(f"{name}: detected landmarks mean {err.mean():.2f} max {err.max():.2f} mm")
    assert err.mean() < DETECTED_MEAN_MM[name], err.mean()
    assert (out / "front.png").is_file()
    # the detected points, edited and given back as the 2D file, are read again
    rep2 = wrap.make_cs_face(path, tmp_path / "again", out / "front_landmarks.json", wrap_model=wm)
    assert rep2["landmarks"]["source"] == "file (2d-front)"


def test_wrap_without_scipy_meets_the_time_goal(meshes, wm, tmp_path, monkeypatch):
    """Blender's Python has no scipy: the native kernels (facesketch._core's closest points and
    sparse solver) keep the 26,719-vertex wrap within the goal, with the same quality."""
    from facesketch.core import nonrigid as nr

    monkeypatch.setattr(nr, "sp", None)
    monkeypatch.setattr(nr, "cKDTree", None)
    m, path = meshes["ict_big_eyes"]
    c0 = time.process_time()
    rep = wrap.make_cs_face(path, tmp_path / "cs", path.parent / "truth.json", wrap_model=wm)
    cpu = time.process_time() - c0
    print(f"without scipy: {len(m.vertices)} vertices, cpu {cpu:.2f} s")
    assert cpu <= 10.0
    assert rep["landmark_residual_mm"]["max"] <= 2.0 and rep["folded_triangles"] == 0
    sd = rep["surface_distance_template_to_character_mm"]["covered"]
    assert sd["mean"] < 1.0 and sd["p95"] < 3.0, sd


@pytest.mark.parametrize("style", ["toon", "goblin", "anime", "chibi", "caricature", "elf"])
def test_bundled_styles_are_found_automatically(style, wm):
    """Every bundled CS-face is found as a face without --landmarks (toon and chibi, whose
    cranium is ahead of the nose, were refused: the nose candidates and the starts at several
    sizes find them), the wrap does not fold, and its landmarks are near the true ones."""
    from facesketch.core import meshfile

    path = REPO / "data" / "cartoon" / style / "face.obj"
    truth = obj.read_obj(path)[0][wm.landmark_vertices]
    w = wrap.wrap_mesh(meshfile.load_mesh(path), wm, None, where=str(path))
    assert w.report["landmarks"]["source"] == "detected"
    assert w.report["landmarks"]["detection"]["confidence"] >= wrap.MIN_CONFIDENCE
    assert w.report["folded_triangles"] == 0
    err = np.linalg.norm(w.fit.character_vertices[wm.landmark_vertices] - truth, axis=1)
    print(f"{style}: detected landmarks mean {err.mean():.2f} max {err.max():.2f} mm")
    assert err.mean() < STYLE_MEAN_MM, err.mean()


def test_procedural_head(meshes, wm, tmp_path):
    """A head made by a procedure only (tools/cs_face_test_meshes.procedural_head: a
    superellipsoid with relief, its own topology and vertex count, truth by construction):
    with its true landmarks the wrap meets the residual goal without folds and keeps its big
    eyes; without them it is found as a face and wraps without folds."""
    m, path = meshes["procedural_head"]
    assert 11000 < len(m.vertices) < 13000
    assert len(m.vertices) not in {len(x[0].vertices) for k, x in meshes.items()
                                   if k != "procedural_head"}
    rep = wrap.make_cs_face(path, tmp_path / "given", path.parent / "truth.json", wrap_model=wm)
    print(f"procedural head, given: residual {rep['landmark_residual_mm']}")
    assert rep["landmark_residual_mm"]["max"] <= 2.0, rep["landmark_residual_mm"]
    assert rep["folded_triangles"] == 0 and rep["degenerate_triangles"] == 0
    sd = rep["surface_distance_template_to_character_mm"]["covered"]
    assert sd["mean"] < 1.0 and sd["p95"] < 3.0, sd
    cv, _ = _wrapped_landmarks(tmp_path / "given", rep, wm)
    got, want = _measures(cv[wm.landmark_vertices]), _measures(m.landmarks)
    assert abs(got["eye/iod"] / want["eye/iod"] - 1) < 0.06, (got, want)
    rep = wrap.make_cs_face(path, tmp_path / "auto", None, wrap_model=wm)
    assert rep["landmarks"]["source"] == "detected" and rep["folded_triangles"] == 0
    cv, _ = _wrapped_landmarks(tmp_path / "auto", rep, wm)
    err = np.linalg.norm(cv[wm.landmark_vertices] - m.landmarks, axis=1)
    inner = err[:68]
    print(f"procedural head, detected: landmarks mean {err.mean():.2f} max {err.max():.2f} mm, "
          f"without the outline {inner.mean():.2f} / {inner.max():.2f} mm")
    # measured 9.3 mean, 3.8 without the outline (which slides on the head's sides: max
    # 48 mm); a weak bound
    assert err.mean() < 11.0 and inner.mean() < 4.5, (err.mean(), inner.mean())


def test_only_edited_landmarks_are_given(meshes, wm):
    """The add-on's empties: the artist moves the 5 worst detected points onto the true ones;
    only those are given (full weight), the other detected points stay soft. The edited points
    are met; the unedited ones are not pinned (taking all of them as given, as moving one empty
    used to, makes this fit fold on the detected points' errors)."""
    from facesketch.core import meshfile

    m, path = meshes["mh_square_jaw"]
    mesh, _ = wrap.prepare_mesh(meshfile.load_mesh(path))
    pts, ok, _ = wrap.detect_landmarks(wm, mesh)
    off = np.where(ok, np.linalg.norm(pts - m.landmarks, axis=1), -1.0)
    worst = np.argsort(off)[::-1][:5]
    pts = pts.copy()
    pts[worst] = m.landmarks[worst]
    detected = np.ones(83, bool)
    detected[worst] = False
    w = wrap.wrap_mesh(mesh, wm, (pts, ok), detected=detected)
    rep = w.report
    assert rep["landmarks"]["source"] == "given (5 edited) + detected"
    assert rep["folded_triangles"] == 0
    res = dict(zip(np.flatnonzero(ok), rep["landmark_residual_per_point_mm"]))
    edited = [res[i] for i in worst]
    kept = [r for i, r in res.items() if i not in set(worst)]
    print(f"edited: {np.round(off[worst], 1)} mm off, residual {np.round(edited, 2)}; "
          f"unedited mean {np.mean(kept):.2f} mm")
    assert max(edited) <= 2.0, edited
    assert np.mean(kept) > 2.0 * np.mean(edited), (np.mean(kept), np.mean(edited))
    with pytest.raises(ValueError, match="the wrap folds"):
        wrap.wrap_mesh(mesh, wm, (pts, ok), detected=False)


def test_detection_places_all_83_and_stops_early(meshes, wm):
    """Place CS-Face Landmarks' points: all 83 on the surface (the sure ones as the fit uses
    them, the rest marked unsure by ``ok``), with the detection stopped once enough passes
    counted (was always all starts: 18 passes, 2-3 s in Blender)."""
    m, path = meshes["mh_square_jaw"]
    mesh, _ = wrap.prepare_mesh(meshfile.load_mesh(path))
    said = []
    pts, ok, info = wrap.detect_landmarks(wm, mesh, said.append, "m.obj")
    passes = [s for s in said if "pass" in s]
    print(f"{len(passes)} passes, {int(ok.sum())} sure of 83")
    assert len(passes) <= 9, passes
    allp = info["all_points"]
    assert allp.shape == (83, 3) and np.isfinite(allp).all()
    assert np.allclose(allp[ok], pts[ok])
    surf = wrap._nr.Surface(mesh.vertices, mesh.triangles, k=16, native=True)
    _, _, _, d, _ = surf.query(allp)
    assert d.max() < 0.5, d.max()
    # the unsure ones are where a face has them: near the character's true points
    err = np.linalg.norm(allp - m.landmarks, axis=1)
    assert err[~ok].mean() < 15.0, err[~ok].mean()
