"""Several CS-faces at once (issue 17): Eq. 5 with one term per CS-face (cartoon.blend_surface),
their textures (TextureSynthesizer.cartoon_texture_multi) and the repeated --cartoon option."""

import json

import numpy as np
import pytest

from conftest import REPO

CARTOON = REPO / "data" / "cartoon"
EXAMPLE = REPO / "data" / "example" / "sketch_landmarks.json"


@pytest.fixture(scope="module")
def faces(rec):
    from facesketch.core import cartoon

    return {n: cartoon.load_cs_face(CARTOON / n / "face.obj", rec.triangles, rec.fs)
            for n in ("toon", "goblin")}


def _settings():
    from facesketch.core import reconstruct

    return reconstruct.Settings()


def test_one_cs_face_is_the_native_eq5_solve_bit_for_bit(rec, faces, lm3):
    from facesketch.core import cartoon

    cs = faces["toon"]
    v, info = cartoon.cartoon_surface(rec, cs, lm3, "blend", 0.6, _settings())
    g = np.asarray(rec.fs.deformation_gradients(rec.mean, cs.vertices, rec.triangles.astype(np.int32)))
    group, _ = rec.group_for(_settings())
    ref = np.asarray(rec.solver.solve_blend(rec.examples(group), g, 0.6, lm3).vertices)
    assert np.array_equal(v, ref)
    assert info["weight"] == 0.6 and "cs_faces" not in info


def test_two_identical_cs_faces_with_half_the_weight_each_equal_one(rec, faces, lm3):
    from facesketch.core import cartoon

    cs = faces["goblin"]
    for w in (0.3, 0.8):
        one, _ = cartoon.blend_surface(rec, [(cs, w)], lm3, "blend", _settings())
        two, info = cartoon.blend_surface(rec, [(cs, w / 2), (cs, w / 2)], lm3, "blend", _settings())
        assert np.abs(one - two).max() < 1e-9
        assert len(info["cs_faces"]) == 2 and info["weight"] == pytest.approx(w)


def test_several_cs_faces_minimise_eq5_with_the_weighted_mean_gradients(rec, faces, lm3):
    # The derivation in cartoon.py: sum_k w_k ||Tx - A_k||^2 + (1 - W) ||Tx - A_h(c)||^2 is the
    # one-CS-face energy for Acbar = sum_k w_k A_k / W with weight W (plus terms without x).
    from facesketch.core import cartoon

    tri = rec.triangles.astype(np.int32)
    a = np.asarray(rec.fs.deformation_gradients(rec.mean, faces["toon"].vertices, tri))
    b = np.asarray(rec.fs.deformation_gradients(rec.mean, faces["goblin"].vertices, tri))
    group, _ = rec.group_for(_settings())
    ref = np.asarray(rec.solver.solve_blend(rec.examples(group), (0.3 * a + 0.4 * b) / 0.7, 0.7,
                                            lm3).vertices)
    mix, info = cartoon.blend_surface(rec, [(faces["toon"], 0.3), (faces["goblin"], 0.4)], lm3,
                                      "blend", _settings())
    assert np.abs(mix - ref).max() < 1e-9
    assert [c["weight"] for c in info["cs_faces"]] == [0.3, 0.4]
    # Order does not matter; the mix differs from either face alone at the same total weight.
    swapped, _ = cartoon.blend_surface(rec, [(faces["goblin"], 0.4), (faces["toon"], 0.3)], lm3,
                                       "blend", _settings())
    assert np.abs(mix - swapped).max() < 1e-9
    for cs in faces.values():
        alone, _ = cartoon.blend_surface(rec, [(cs, 0.7)], lm3, "blend", _settings())
        assert np.linalg.norm(mix - alone, axis=1).max() > 1.0
    # All weights 0: the human solve.
    zero, _ = cartoon.blend_surface(rec, [(faces["toon"], 0.0), (faces["goblin"], 0.0)], lm3,
                                    "blend", _settings())
    human, _ = cartoon.cartoon_surface(rec, faces["toon"], lm3, "blend", 0.0, _settings())
    assert np.abs(zero - human).max() < 1e-9


def test_weights_summing_over_one_and_bad_entries_are_refused(rec, faces, lm3):
    from facesketch.core import cartoon, pipeline

    t, g = faces["toon"], faces["goblin"]
    for bad, needle in (([(t, 0.6), (g, 0.5)], "sum to at most 1"), ([(t, -0.1)], "-0.1"),
                        ([(t, 0.2), (g, True)], "True"), ([], "at least one"),
                        ([(t, 0.2), ("goblin", 0.2)], "pair")):
        with pytest.raises(ValueError, match=needle):
            cartoon.blend_surface(rec, bad, lm3, "blend", _settings())
    with pytest.raises(ValueError, match="sum to at most 1"):
        pipeline.Cartoon([(t, 0.6), (g, 0.6)]).validate()
    assert pipeline.Cartoon([(t, 0.25), (g, 0.5)]).total_weight() == 0.75


def test_texture_of_several_cs_faces(rec, faces):
    synth = rec.texture_synthesizer(256)
    rng = np.random.default_rng(3)
    human = rng.uniform(0.2, 0.8, (256, 256, 3)).astype(np.float32)
    ta, tb = faces["toon"].texture, faces["goblin"].texture
    valid = synth.layout.valid
    for color in ("rgb", "hsv"):
        one = synth.cartoon_texture(human, ta, 0.4, color)
        two = synth.cartoon_texture_multi(human, [(ta, 0.2), (ta, 0.2)], color)
        assert np.abs(one - two)[valid].max() < 1e-5
        assert np.array_equal(synth.cartoon_texture_multi(human, [(ta, 0.4)], color), one)
    # Weights summing to 1: no human detail, the base is the weighted mean of the CS textures.
    out = synth.cartoon_texture_multi(human, [(ta, 0.25), (tb, 0.75)], "rgb")
    mean = 0.25 * synth._resize(ta) + 0.75 * synth._resize(tb)
    assert np.abs(out - mean)[valid].max() < 1e-4
    with pytest.raises(ValueError, match="sum to at most 1"):
        synth.cartoon_texture_multi(human, [(ta, 0.5), (tb, 0.6)], "rgb")


def _run(*args):
    import subprocess

    return subprocess.run([str(REPO / "tools" / "facesketch"), *args], capture_output=True,
                          text=True)


def test_cli_repeated_cartoon_with_one_weight_each(tmp_path, model_dir):
    toon, goblin = str(CARTOON / "toon" / "face.obj"), str(CARTOON / "goblin" / "face.obj")
    base = ("reconstruct", str(EXAMPLE), "--model", str(model_dir), "--texture-size", "64")
    out = tmp_path / "mix"
    r = _run(*base, "--out", str(out), "--cartoon", toon, "--cartoon-weight", "0.3",
             "--cartoon", goblin, "--cartoon-weight", "0.4")
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    assert [(c["cs_face"].endswith("toon/face.obj"), c["weight"])
            for c in rep["cartoon"]["cs_faces"]] == [(True, 0.3), (False, 0.4)]
    assert rep["cartoon"]["weight"] == pytest.approx(0.7)
    assert rep["texture"]["cartoon"]["human_detail"] == pytest.approx(0.3)
    # INTERFACE.md's single form is unchanged.
    one = tmp_path / "one"
    r = _run(*base, "--out", str(one), "--cartoon", toon, "--cartoon-weight", "0.7")
    assert r.returncode == 0, r.stderr
    rep1 = json.loads((one / "report.json").read_text())
    assert rep1["cartoon"]["weight"] == 0.7 and "cs_faces" not in rep1["cartoon"]
    for extra, needle in ((["--cartoon", toon, "--cartoon", goblin, "--cartoon-weight", "0.3"],
                           "one --cartoon-weight each"),
                          (["--cartoon", toon, "--cartoon-weight", "0.6", "--cartoon", goblin,
                            "--cartoon-weight", "0.5"], "sum to at most 1"),
                          (["--cartoon", toon, "--cartoon-weight", "0.2", "--cartoon-weight", "0.2"],
                           "2 times")):
        never = tmp_path / "never"
        r = _run(*base, "--out", str(never), *extra)
        assert r.returncode == 2 and needle in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and not never.exists()


def test_find_cs_faces_in_designer_folders(tmp_path):
    import shutil

    from facesketch.core import cartoon

    lib = tmp_path / "lib"
    for name in ("robot", "fox"):
        shutil.copytree(CARTOON / "toon", lib / name)
    (lib / "untextured").mkdir()
    shutil.copy(CARTOON / "toon" / "face.obj", lib / "untextured" / "face.obj")
    single = tmp_path / "single"
    shutil.copytree(CARTOON / "goblin", single)
    found = cartoon.find_cs_faces([str(lib), str(tmp_path / "missing"), "", str(single)])
    assert found == [("fox", lib / "fox" / "face.obj"), ("robot", lib / "robot" / "face.obj"),
                     ("single", single / "face.obj")]


def test_unreadable_designer_folder_is_named_not_raised(tmp_path, monkeypatch):
    """A folder that cannot be listed (no permission; tests run as root, so iterdir is made
    to fail) is skipped and named in ``problems``; the other folders are still searched."""
    import pathlib
    import shutil

    from facesketch.core import cartoon

    locked, ok = tmp_path / "locked", tmp_path / "ok"
    shutil.copytree(CARTOON / "toon", locked / "robot")
    shutil.copytree(CARTOON / "goblin", ok / "ogre")
    real = pathlib.Path.iterdir

    def iterdir(self):
        if self == locked:
            raise PermissionError(13, "Permission denied", str(self))
        return real(self)

    monkeypatch.setattr(pathlib.Path, "iterdir", iterdir)
    problems = []
    found = cartoon.find_cs_faces([str(locked), str(ok)], problems)
    assert found == [("ogre", ok / "ogre" / "face.obj")]
    assert len(problems) == 1 and str(locked) in problems[0] and "Permission denied" in problems[0]
    assert cartoon.find_cs_faces([str(locked)]) == []  # without a list: skipped all the same


def test_float32_weights_summing_to_one_are_accepted_everywhere(rec, faces, lm3):
    """Blender stores weights as float32: 0.6 + 0.4 sums to 1.0000000298 there. Every check
    (options.check_weights, the surfaces, the texture, the pipeline) accepts it within
    options.WEIGHT_SUM_TOLERANCE and rescales the weights to sum to exactly 1."""
    from facesketch.core import cartoon, options, pipeline

    t, g = faces["toon"], faces["goblin"]
    w6, w4 = np.float32(0.6), np.float32(0.4)
    assert float(w6) + float(w4) > 1.0  # the float32 sum really is above 1
    pairs = cartoon.check_blend_weights([(t, w6), (g, w4)])
    assert sum(w for _cs, w in pairs) == 1.0
    assert sum(options.check_weights([np.float32(0.1)] * 10)) <= 1.0
    v, info = cartoon.blend_surface(rec, [(t, w6), (g, w4)], lm3, "blend", _settings())
    assert info["weight"] == 1.0 and np.isfinite(v).all()
    pipeline.Cartoon([(t, w6), (g, w4)]).validate()
    synth = rec.texture_synthesizer(64)
    human = np.full((64, 64, 3), 0.5, np.float32)
    out = synth.cartoon_texture_multi(human, [(t.texture, w6), (g.texture, w4)], "rgb")
    assert out.shape == (64, 64, 3)
    # Beyond the tolerance it is still refused, naming the sum.
    with pytest.raises(ValueError, match="sum to 1.00.*at most 1"):
        options.check_weights([0.6, 0.4 + 10 * options.WEIGHT_SUM_TOLERANCE])
