"""The one pipeline (issue 11, item 1): core/pipeline.py's stages (geometry, texture, head) are
what run() runs and what the add-on's session runs; nothing else puts the stages together.
The add-on's side (Reconstruct, Make Cartoon, live update and the texture job holding the
stages' results) is blender_tests/test_addon_uses_pipeline.py."""

import ast
from dataclasses import replace

import numpy as np
import pytest

from conftest import REPO
from facesketch.core import cartoon, options, pipeline, reconstruct, session, surfaces
from facesketch.core import landmark_file as lfm

EXAMPLE = REPO / "data" / "example" / "sketch_landmarks.json"
TOON = REPO / "data" / "cartoon" / "toon" / "face.obj"


@pytest.fixture(scope="module")
def rec(model_dir):
    return reconstruct.Reconstructor(model_dir)


@pytest.fixture(scope="module")
def toon(rec):
    return cartoon.load_cs_face(TOON, rec.triangles, rec.fs)


def test_run_is_the_stages_in_order(rec, toon):
    lf = lfm.read(EXAMPLE)
    req = pipeline.Request(lf, reconstruct.Settings(skin_tone=3), texture_size=64,
                           cartoon=pipeline.Cartoon(toon, "blend", 0.4, "rgb"))
    out = pipeline.run(rec, req)
    geom = pipeline.geometry(rec, req)
    tex = pipeline.texture(rec, req, geom)
    assert np.array_equal(out.vertices, geom.cartoon) and np.array_equal(geom.surface, geom.cartoon)
    assert np.array_equal(out.landmarks3d, geom.landmarks3d)
    assert np.array_equal(out.texture, tex.cartoon) and tex.image is tex.cartoon
    assert out.report["texture"] == tex.report and out.report["cartoon"] == geom.report["cartoon"]
    human = pipeline.geometry(rec, replace(req, cartoon=None))
    assert human.cartoon is None and np.array_equal(human.vertices, geom.vertices)
    assert not np.allclose(geom.vertices, geom.cartoon)  # the human and the cartoon surfaces
    assert pipeline.head(rec, req, geom, tex) is None    # output "face": no head
    assert pipeline.texture(rec, replace(req, texture_size=None), geom) is None


def test_a_given_human_geometry_is_taken_not_solved_again(rec, toon, monkeypatch):
    """Live update's cartoon follows from the face's last solve: only Eq. 5 is solved."""
    lf = lfm.read(EXAMPLE)
    req = pipeline.Request(lf, reconstruct.Settings(), texture_size=None)
    human = pipeline.geometry(rec, req)
    full = pipeline.geometry(rec, replace(req, cartoon=pipeline.Cartoon(toon, "blend", 0.5)))

    def no_solve(*_a, **_k):
        raise AssertionError("the human surface was solved again")

    monkeypatch.setattr(rec, "reconstruct", no_solve)
    again = pipeline.geometry(rec, replace(req, cartoon=pipeline.Cartoon(toon, "blend", 0.5)),
                              human=human)
    assert again.vertices is human.vertices and again.landmarks3d is human.landmarks3d
    assert again.estimate is human.estimate and human.estimate is not None
    # 1 without a known size, or the bundle's calibrated size factor (known_size.calibrate)
    calib = rec.bundle.size_calibration
    assert human.size_scale == (calib["factor"] if calib else 1.0) and human.estimate.converged
    assert np.array_equal(again.cartoon, full.cartoon)
    assert again.report["cartoon"] == full.report["cartoon"]


def test_a_given_human_texture_is_not_synthesised_again(rec, toon, monkeypatch):
    lf = lfm.read(EXAMPLE)
    req = pipeline.Request(lf, reconstruct.Settings(), texture_size=64,
                           cartoon=pipeline.Cartoon(toon, "blend", 0.5, "hsv"))
    geom = pipeline.geometry(rec, req)
    tex = pipeline.texture(rec, req, geom)
    synth = rec.texture_synthesizer(64)
    monkeypatch.setattr(synth, "synthesize", lambda *a, **k: (_ for _ in ()).throw(
        AssertionError("synthesised again")))
    steps = []
    again = pipeline.texture(rec, req, geom, human=(tex.human, {"reused": True}),
                             progress=steps.append)
    assert again.human is tex.human and np.array_equal(again.cartoon, tex.cartoon)
    assert again.report["reused"] is True and steps == ["cartoon texture"]


def test_the_session_solve_is_the_geometry_stage(rec, monkeypatch):
    """The add-on's session solves through pipeline.geometry (a toy method registered in the
    one registry reaches it) and keeps the face's geometry, not a cartoon's."""
    calls = []
    real = pipeline.geometry
    monkeypatch.setattr(pipeline, "geometry", lambda *a, **k: calls.append(a) or real(*a, **k))

    def toy(rec_, landmarks, settings, info):
        info["toy"] = True
        return rec_.mean + 1.0

    options.METHOD.add(options.Choice("toy", "Toy", "The mean face, 1 mm off", function=toy))
    try:
        sess = session.Session()
        req = pipeline.Request(lfm.read(EXAMPLE), reconstruct.Settings(method="toy"))
        g = sess.solve(rec, req)
        assert len(calls) == 1 and sess.last_solve is g and g.request is req
        assert g.report["surface"] == {"method": "toy", "toy": True}
        assert np.array_equal(g.vertices, rec.mean + 1.0)
        c = sess.solve(rec, replace(req, cartoon=pipeline.Cartoon(
            cartoon.load_cs_face(TOON, rec.triangles, rec.fs), "surface-only", 1.0)), human=g)
        assert len(calls) == 2 and sess.last_solve is g and c.cartoon is not None
    finally:
        options.METHOD.remove("toy")


def test_auto_is_fixed_once_per_loaded_model(rec, monkeypatch):
    assert rec.auto_method == surfaces.auto_method(rec) in ("linear", "meshik")
    lm = np.asarray(rec.landmarks3d(lfm.read(EXAMPLE)).landmarks)
    st = reconstruct.Settings(method="auto")
    # "auto" runs the method the Reconstructor chose when it loaded, not a new choice
    monkeypatch.setattr(rec, "auto_method", "mean")
    v, info = rec.surface(lm, "auto", st)
    assert info["auto"] == "mean"
    assert np.array_equal(v, rec.surface(lm, "mean", st)[0])


# ---- nothing else puts the stages together
#: Calls that are a stage's work: made only by pipeline.py and the stages' implementations.
STAGE_CALLS = {"sized_landmarks3d", "landmarks3d", "surface", "reconstruct", "blend_surface",
               "cartoon_surface", "synthesize", "blend_regions", "cartoon_texture",
               "cartoon_texture_multi", "make_head"}
#: The modules that may make them, and why.
ALLOWED = {
    "facesketch/core/pipeline.py": "the pipeline",
    "facesketch/core/reconstruct.py": "the geometry stage's landmarks and surface",
    "facesketch/core/cartoon.py": "Eq. 5 (cartoon_surface is blend_surface of one face)",
    "facesketch/core/texture.py": "the texture stage's synthesis",
    "facesketch/core/cartoon_keys.py": "the slider's shape keys: Eq. 5 at several weights",
    "facesketch/evaluation/bench.py": "times each stage's implementation on its own",
    "facesketch/evaluation/evaluate.py": "the surface error of the geometry alone",
    "facesketch/evaluation/detect_eval.py": "the surface error of the geometry alone",
    "facesketch/evaluation/uncertainty.py": "the calibration of the geometry's uncertainty alone",
    "facesketch/core/uncertainty.py": "the landmark posterior of a surface (pipeline.Geometry "
                                      "carries the estimate it needs: estimate, size_scale)",
}


def _stage_calls(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and node.func.attr in STAGE_CALLS:
            owner = node.func.value
            # the glue's own faces.cartoon_surface (it calls the geometry stage) is not a stage
            if isinstance(owner, ast.Name) and owner.id == "faces":
                continue
            out.append(f"{node.func.attr} (line {node.lineno})")
    return out


def test_no_second_assembly_of_the_stages():
    root = REPO / "addon"
    files = sorted((root / "facesketch").rglob("*.py")) + sorted((root / "extension").glob("*.py"))
    assert len(files) > 40
    found = {}
    for f in files:
        rel = f.relative_to(root).as_posix()
        if rel in ALLOWED or "/building/" in rel:  # model building runs no reconstruction
            continue
        calls = _stage_calls(f)
        if calls:
            found[rel] = calls
    assert found == {}, f"stage calls outside the pipeline: {found}"
    # and the add-on's glue does reach the stages
    faces = (root / "extension" / "faces.py").read_text(encoding="utf-8")
    assert "pipeline.texture(" in faces and "sess.solve(" in faces
    job = (root / "extension" / "texture_job.py").read_text(encoding="utf-8")
    assert "pipeline.texture(" in job
    heads = (root / "extension" / "head_objects.py").read_text(encoding="utf-8")
    assert heads.count("pipeline.head_of(") == 3  # Reconstruct's head, the cartoon heads
