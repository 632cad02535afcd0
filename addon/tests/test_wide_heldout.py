"""The second held-out set (facesketch.building.wide_heldout): deterministic, cached, wider than
training the way its docstring says; and the evaluation's decomposition on it."""

import json

import numpy as np
import pytest


@pytest.fixture(scope="module")
def small(native, data_dir, tmp_path_factory):
    from facesketch.building import wide_heldout as w

    s = w.WideSettings(count=6, female=3)
    dirs = [tmp_path_factory.mktemp(f"wide{k}") for k in range(2)]
    sets = [w.ensure(d, data_dir, s) for d in dirs]
    return s, dirs, sets


def test_deterministic_and_cached(small):
    from facesketch.building import wide_heldout as w

    s, dirs, (a, b) = small
    assert np.array_equal(a.vertices, b.vertices)
    assert a.subjects == b.subjects
    assert a.vertices.shape == (6, 2041, 3)
    # a second ensure() reads the cache (no data directory needed)
    again = w.ensure(dirs[0], "/nonexistent", s)
    assert np.array_equal(again.vertices, a.vertices)
    # other settings: the cache is not used
    assert w.load(dirs[0] / "dataset", w.WideSettings(count=6, female=3, seed=4)) is None
    with pytest.raises(FileNotFoundError, match="nonexistent"):
        w.ensure(dirs[0], "/nonexistent", w.WideSettings(count=6, female=3, seed=4))


def test_wider_than_training(small, data_dir):
    from facesketch.building import makehuman as mh

    s, _, (a, _) = small
    mods = [m for m in mh.face_modifiers(data_dir) if m.name not in mh.POSE_MODIFIERS]
    t = mh.get_template(data_dir)
    for sub, v in zip(a.subjects, a.vertices):
        assert not sub["symmetric"] and len(sub["asym"]) > 0
        assert set(sub["modifiers"]) == {m.name for m in mods}   # every modifier is active
        eth = sub["makehuman"]["ethnic"]
        dom = mh.ETHNICITY_LABELS[sub["ethnicity"]]
        assert 0.5 <= eth[dom] <= 1.0 and eth[dom] == max(eth.values())
        mirrored = v[t.mirror] * np.array([-1.0, 1.0, 1.0])
        assert np.abs(v - mirrored).mean() > 0.2            # asymmetric faces (mm)
    c = np.array([sub["identity_coefficients"] for sub in a.subjects])
    assert 0.85 < c.std() < 1.15                             # N(0, 1), training N(0, 0.8^2)
    assert min(sub["makehuman"]["ethnic"][mh.ETHNICITY_LABELS[sub["ethnicity"]]]
               for sub in a.subjects) < 0.75                 # mixed beyond training's [0.75, 1]


def test_inconsistent_cache_is_refused(small, tmp_path):
    from facesketch.building import wide_heldout as w

    s, dirs, (a, _) = small
    d = tmp_path / "dataset"
    w.write(d, a.subjects, a.vertices[:3], s)
    with pytest.raises(ValueError, match="heldout_wide_vertices.npy"):
        w.load(d, s)


def test_macro_draw_rejects_an_ambiguous_label():
    from facesketch.building import makehuman as mh

    with pytest.raises(ValueError, match="ethnic_dominant"):
        mh._macro_draw(np.random.default_rng(0), "female", "asian", ethnic_dominant=(0.3, 1.0))


def test_evaluation_decomposes_both_sets(model_dir, tmp_path):
    from facesketch.evaluation import evaluate

    doc = evaluate.evaluate(model=model_dir, out=tmp_path, n_subjects=3, quick=True,
                            figures_dir=tmp_path / "fig", progress=None)
    assert doc["heldout_set"] == "heldout" and doc["wide"]["heldout_set"] == "wide"
    assert doc["wide"]["protocol"]["subjects"] == 3
    for d in (doc, doc["wide"]):
        dec = d["decomposition"]
        assert set(dec["methods"]) == set(evaluate.DECOMPOSED)
        for m, r in dec["methods"].items():
            parts = sum(r[p] for p in evaluate.DECOMPOSITION_PARTS)
            assert abs(parts - r["rigid_mm"]) < 1e-9
            assert abs(r["rigid_mm"] - d["results"][m]["1px"]["camera_known"]["mean_mm"]) < 1e-9
            assert abs(r["surface"] - d["oracle_landmarks"][m]["mean_mm"]) < 1e-9
            assert r["size"] > 0 and r["xy_only_mm"] > 0
        assert set(dec["landmark_rms_mm"]) == {"x", "y", "z"}
    assert [g["name"] for g in doc["wide"]["goals"]][0].endswith("similarity-aligned")
    table = (tmp_path / "table.md").read_text()
    assert "second held-out set" in table and "| wide | meshik |" in table
    assert (tmp_path / "fig" / "eval_decomposition.png").stat().st_size > 10000
    assert (tmp_path / "fig" / "uncertainty_heatmap.png").stat().st_size > 10000
    assert str(tmp_path / "fig" / "uncertainty_heatmap.png") in doc["figures"]
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk["wide"]["decomposition"]["methods"]["meshik"]["rigid_mm"] > 0


def test_unknown_set_is_a_value_error(model_dir):
    from facesketch.evaluation import evaluate

    with pytest.raises(ValueError, match="'nope'"):
        evaluate.run(model_dir, 1, True, None, heldout="nope")
