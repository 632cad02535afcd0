"""Texture synthesis (section 7.1), cartoon surfaces (6.2) and cartoon textures (7.2)."""

import json

from facesketch.core import images  # noqa: E402
import numpy as np
import pytest

from conftest import REPO


@pytest.fixture(scope="module")
def synth(rec):
    return rec.texture_synthesizer(256)


def test_search_follows_eq6_within_the_chosen_group(rec, synth):
    lm = np.asarray(rec.model.subject_landmarks)[7].reshape(-1, 3)
    ranking = synth.search(lm, "male", "asian", 3)
    members = {i for i, s in enumerate(synth.train) if s["gender"] == "male" and s["ethnicity"] == "asian"}
    for region, ranked in ranking.items():
        assert {r["subject"] for r in ranked} == members
        scores = [r["score"] for r in ranked]
        assert scores == sorted(scores, reverse=True)
        for r in ranked:
            assert np.isclose(r["score"], r["p_landmarks"] * r["p_tone"])
            assert np.isclose(r["p_tone"], rec.model.skin_tone_likelihood[r["subject"], 3])


def test_search_prefers_the_subject_whose_landmarks_match(rec, synth, monkeypatch):
    # With the tone term made uninformative, a subject's own landmarks rank it first everywhere.
    # (the subject most likely under its tone, so no other subject's tone term can outweigh its
    # landmarks: with shared textures, issue 14, many subjects have equal tones)
    members = [k for k, s in enumerate(synth.train) if s["gender"] == "female" and s["ethnicity"] == "african"]
    psi = np.asarray(rec.model.skin_tone_likelihood)
    i = max(members, key=lambda k: psi[k].max())
    lm = np.asarray(rec.model.subject_landmarks)[i].reshape(-1, 3)
    tone = int(np.argmax(psi[i]))
    ranking = synth.search(lm, "female", "african", tone)
    for region, ranked in ranking.items():
        best = ranked[0]
        assert best["p_landmarks"] == max(r["p_landmarks"] for r in ranked)
        own = next(r for r in ranked if r["subject"] == i)
        assert own["distance"] < 1e-9 and own["p_landmarks"] == best["p_landmarks"] or best["subject"] == i


def test_search_follows_the_tone_when_landmarks_tie(rec, synth):
    lm = np.asarray(rec.model.subject_landmarks)[0].reshape(-1, 3)
    psi = np.asarray(rec.model.skin_tone_likelihood)
    for tone in (0, 9):
        ranked = synth.search(lm, "female", "european", tone)["outline"]
        # The ranking is by the product: swapping in a subject with higher p_tone and equal
        # p_landmarks would raise the score — check monotonicity on the constructed ties.
        for a, b in zip(ranked, ranked[1:]):
            if np.isclose(a["p_landmarks"], b["p_landmarks"]):
                assert a["p_tone"] >= b["p_tone"]
        assert all(np.isclose(r["p_tone"], psi[r["subject"], tone]) for r in ranked)


def test_synthesized_texture_uses_each_regions_choice(rec, synth):
    lm = np.asarray(rec.model.subject_landmarks)[3].reshape(-1, 3)
    img, info = synth.blend_regions(lm, "female", "european", 2)
    assert img.shape == (256, 256, 3) and np.isfinite(img).all()
    assert set(info["regions"]) == {"eyes", "brows", "nose", "mouth", "outline"}
    base = synth.subject_texture(info["regions"]["outline"]["subject"])
    outside = synth.layout.valid & ~np.any([synth.region_mask(r) for r in ("eyes", "brows", "nose", "mouth")], axis=0)
    assert np.abs(img[outside] - base[outside]).max() < 1e-5  # the base is untouched outside the regions
    # Outside the UV layout nothing is written but the base's own background.
    assert np.abs(img[~synth.layout.valid] - base[~synth.layout.valid]).max() < 1e-6
    # synthesize = blend_regions, then the skin-tone transfer (and nothing else)
    from facesketch.core import skin_tone

    full, finfo = synth.synthesize(lm, "female", "european", 2)
    want, _ = skin_tone.transfer_tone(img, synth.forehead_mask, synth.layout.valid,
                                      rec.model.skin_tones.means[2], rec.fs)
    assert np.array_equal(full, want) and finfo["regions"] == info["regions"]
    # the cached layouts: computed once, read-only, the masks' own indices
    assert np.array_equal(synth.layout.valid_index, np.flatnonzero(synth.layout.valid))
    assert np.array_equal(synth.forehead_index, np.flatnonzero(synth.forehead_mask))
    assert not synth.layout.valid_index.flags.writeable and not synth.forehead_mask.flags.writeable
    assert np.abs(full[~synth.layout.valid] - base[~synth.layout.valid]).max() < 1e-6


def test_hsv_cartoon_texture_keeps_the_cs_face_hue(rec, synth):
    from facesketch.core import texture

    lm = np.asarray(rec.model.subject_landmarks)[5].reshape(-1, 3)
    human, _ = synth.synthesize(lm, "male", "european", 4)
    cs = np.zeros((256, 256, 3), np.float32)
    cs[..., 0], cs[..., 1], cs[..., 2] = 0.3, 0.5, 0.9  # blue
    yy = np.linspace(0.6, 1.0, 256, dtype=np.float32)[:, None]
    cs *= yy[..., None]
    out = synth.cartoon_texture(human, cs, 0.3, "hsv")
    h_out, h_cs = texture.rgb_to_hsv(out)[..., 0], texture.rgb_to_hsv(cs)[..., 0]
    hsv = texture.rgb_to_hsv(out)
    ok = (hsv[..., 1] > 0.05) & (hsv[..., 2] > 0.05)
    d = np.abs(h_out - h_cs)
    d = np.minimum(d, 1 - d)
    assert ok.mean() > 0.9 and d[ok].max() < 2e-3
    # And the human detail did arrive: the output differs from the plain CS texture in S/V.
    assert np.abs(out - cs)[synth.layout.interior].mean() > 1e-3
    rgb = synth.cartoon_texture(human, cs, 0.3, "rgb")
    assert np.isfinite(rgb).all()
    assert np.allclose(synth.cartoon_texture(human, cs, 1.0, "rgb")[synth.layout.valid],
                       cs[synth.layout.valid], atol=1e-4)  # weight 1: pure cartoon


def _cs_face(tmp_path, rec, vertices, texture=True):
    from facesketch.core import obj

    d = tmp_path / "cs"
    d.mkdir(exist_ok=True)
    obj.write_obj(d / "face.obj", vertices, rec.triangles, rec.uv, mtl_name="face.mtl")
    obj.write_mtl(d / "face.mtl", "texture.png")
    if texture:
        images.write_image(np.full((32, 32, 3), 0.5, np.float32), d / "texture.png")
    return d / "face.obj"


def test_cartoon_blend_weight_moves_from_human_to_cartoon(rec, tmp_path):
    from facesketch.core import cartoon, reconstruct

    s = reconstruct.Settings()
    cs_v = rec.mean.copy()
    cs_v[:, 2] *= 0.6  # a flat "cartoon"
    cs_v[:, 0] *= 1.2
    cs = cartoon.load_cs_face(_cs_face(tmp_path, rec, cs_v), rec.triangles, rec.fs)
    lm = np.asarray(rec.model.subject_landmarks)[11].reshape(-1, 3)
    human, _ = rec.surface(lm, "meshik", s)
    toon, _ = cartoon.cartoon_surface(rec, cs, lm, "surface-only", 1.0, s)
    b0, _ = cartoon.cartoon_surface(rec, cs, lm, "blend", 0.0, s)
    b1, _ = cartoon.cartoon_surface(rec, cs, lm, "blend", 1.0, s)
    bm, _ = cartoon.cartoon_surface(rec, cs, lm, "blend", 0.5, s)
    assert np.abs(b0 - human).max() < 1e-6
    assert np.abs(b1 - toon).max() < 1e-6
    d = lambda a, b: np.linalg.norm(a - b, axis=1).mean()  # noqa: E731
    assert d(bm, human) < d(toon, human) and d(bm, toon) < d(toon, human)


def test_bad_cs_faces_are_refused(rec, tmp_path):
    from facesketch.core import cartoon, obj

    with pytest.raises(ValueError, match="no such"):
        cartoon.load_cs_face(tmp_path / "missing.obj", rec.triangles, rec.fs)
    p = tmp_path / "small.obj"
    obj.write_obj(p, rec.mean[:100], np.array([[0, 1, 2]]), None)
    with pytest.raises(ValueError, match="vertices"):
        cartoon.load_cs_face(p, rec.triangles, rec.fs)
    p = tmp_path / "faces.obj"
    obj.write_obj(p, rec.mean, rec.triangles[:-10], None)
    with pytest.raises(ValueError, match="triangles"):
        cartoon.load_cs_face(p, rec.triangles, rec.fs)
    notex = tmp_path / "notex"
    notex.mkdir()
    obj.write_obj(notex / "face.obj", rec.mean, rec.triangles, rec.uv)
    with pytest.raises(ValueError, match="no texture"):
        cartoon.load_cs_face(notex / "face.obj", rec.triangles, rec.fs)


def _run(*args):
    import subprocess

    return subprocess.run([str(REPO / "tools" / "facesketch"), *args], capture_output=True, text=True)


def test_cli_cartoon_variants_and_bad_cs_faces(tmp_path, model_dir):
    lm = REPO / "data" / "example" / "sketch_landmarks.json"
    toon = REPO / "data" / "cartoon" / "toon" / "face.obj"
    for mode, color in (("surface-only", "rgb"), ("blend", "hsv")):
        out = tmp_path / f"{mode}-{color}"
        r = _run("reconstruct", str(lm), "--out", str(out), "--model", str(model_dir),
                 "--texture-size", "256", "--cartoon", str(toon), "--cartoon-mode", mode,
                 "--cartoon-color", color, "--cartoon-weight", "0.7")
        assert r.returncode == 0, r.stderr
        rep = json.loads((out / "report.json").read_text())
        assert rep["cartoon"]["mode"] == mode and rep["texture"]["cartoon"]["color"] == color
        assert set(rep["texture"]["regions"]) == {"eyes", "brows", "nose", "mouth", "outline"}
        assert (out / "face_texture.png").is_file()
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    for args, needle in (([str(bad)], "bad.obj"), ([str(tmp_path / "none.obj")], "none.obj")):
        out = tmp_path / "never"
        r = _run("reconstruct", str(lm), "--out", str(out), "--model", str(model_dir), "--cartoon", *args)
        assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()
    for opt, val in (("--cartoon-mode", "wild"), ("--cartoon-color", "cmyk"), ("--cartoon-weight", "1.5"),
                     ("--texture-size", "0")):
        r = _run("reconstruct", str(lm), "--out", str(tmp_path / "never2"), "--model", str(model_dir),
                 "--cartoon", str(toon), opt, val)
        assert r.returncode == 2 and val in r.stderr and not (tmp_path / "never2").exists()
