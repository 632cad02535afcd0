"""Tests of facesketch.building.makehuman (MakeHuman 1.1 synthetic population)."""

import os
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

DATA = Path(os.environ.get("FACESKETCH_DATA")
            or Path(__file__).resolve().parents[2].parent / "shared" / "data")
if not (DATA / "makehuman" / "targets").is_dir():
    if os.environ.get("FACESKETCH_REQUIRE_MODEL") == "1":  # under CTest a missing prerequisite fails
        raise RuntimeError(f"open data not found at {DATA} (set $FACESKETCH_DATA)")
    pytest.skip(f"open data not found at {DATA}", allow_module_level=True)

from facesketch.building import makehuman as M  # noqa: E402


@pytest.fixture(scope="module")
def tpl():
    return M.get_template(DATA)


@pytest.fixture(scope="module")
def train():
    return M.sample_population(seed=1, n=100, female_count=56, data=DATA)


def test_target_parsed_by_hand(tpl):
    path = DATA / "makehuman" / "targets" / "nose" / "nose-base-down.target"
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    assert lines[0].split() == ["161", "0", "-.011", "0"]
    idx, dm = M.read_target(path)
    assert len(idx) == len(lines) == 311
    assert idx[0] == 161 and np.allclose(dm[0], [0.0, -0.011, 0.0])
    assert idx[1] == 184 and np.allclose(dm[1], [0.0, -0.005, 0.0])
    dense = M.load_target(path, tpl.hm08_vertices)
    k = int(np.flatnonzero(tpl.hm08_vertices == 161)[0])
    assert np.allclose(dense[k], [0.0, -1.1, 0.0])  # decimetres -> mm
    assert dense.shape == (len(tpl.hm08_vertices), 3)
    # an empty target (header only) parses to nothing
    idx0, _ = M.read_target(DATA / "makehuman" / "targets" / "macrodetails"
                            / "universal-male-young-averagemuscle-averageweight.target")
    assert len(idx0) == 0


def test_age_weights_control_points():
    expect = {0.0: "baby", 0.1875: "child", 0.5: "young", 1.0: "old"}
    for a, fam in expect.items():
        v = M.age_values(a)
        assert v[fam] == pytest.approx(1.0, abs=1e-3)
        assert sum(v.values()) == pytest.approx(1.0)
    assert M.age_years_to_slider(1) == 0 and M.age_years_to_slider(25) == 0.5
    assert M.age_years_to_slider(90) == 1
    assert M.slider_to_age_years(0.1875) == pytest.approx(10.0)  # MakeHuman: 1 + 48 * 0.1875
    v = M.age_values(0.75)
    assert v["young"] == pytest.approx(0.5) and v["old"] == pytest.approx(0.5)
    v = M.age_values(M.age_years_to_slider(18))
    assert v["child"] + v["young"] == pytest.approx(1.0) and v["baby"] == 0 == v["old"]


@pytest.mark.parametrize("gender,age,ethnic,muscle,weight", [
    (0.0, 30, {"caucasian": 1.0}, 0.5, 0.5),
    (0.93, 61, {"african": 0.8, "asian": 0.1, "caucasian": 0.1}, 0.3, 0.7),
    (0.4, 18, {"african": 2.0, "asian": 1.0, "caucasian": 1.0}, 0.9, 0.2),
    (1.0, 5, {}, 0.5, 0.5),
])
def test_macro_weight_families_sum(gender, age, ethnic, muscle, weight):
    w = M.macro_weights(gender, age, ethnic, muscle, weight)
    race = sum(v for k, v in w.items() if not k.startswith("macrodetails/universal-"))
    univ = sum(v for k, v in w.items() if k.startswith("macrodetails/universal-"))
    assert race == pytest.approx(1.0) and univ == pytest.approx(1.0)
    assert all(v > 0 for v in w.values())
    tdir = DATA / "makehuman" / "targets"
    assert all((tdir / f"{k}.target").is_file() for k in w)
    male = sum(v for k, v in w.items() if "-male-" in k and not k.startswith("macrodetails/universal"))
    assert male == pytest.approx(min(max(gender, 0), 1))


def test_macro_weights_values():
    w = M.macro_weights(0.25, 57.5, {"asian": 3, "caucasian": 1}, muscle=0.75, weight=0.5)
    # age 57.5 y -> slider 0.75 -> young 0.5, old 0.5; asian 0.75; female 0.75
    assert w["macrodetails/asian-female-old"] == pytest.approx(0.75 * 0.75 * 0.5)
    assert w["macrodetails/caucasian-male-young"] == pytest.approx(0.25 * 0.25 * 0.5)
    assert "macrodetails/african-female-old" not in w
    # muscle 0.75 -> max 0.5, average 0.5
    assert w["macrodetails/universal-female-old-maxmuscle-averageweight"] == pytest.approx(
        0.75 * 0.5 * 0.5 * 1.0)


def test_face_modifiers_pairs():
    mods = M.face_modifiers(DATA)
    by = {m.name: m for m in mods}
    assert {m.group for m in mods} >= {"head", "forehead", "eyebrows", "eyes", "nose", "mouth",
                                       "chin", "cheek"}
    m = by["cheek/l-cheek-bones-decr|incr"]
    assert m.opposite == "cheek/r-cheek-bones-decr|incr"
    name, decr, incr = m
    assert decr.name == "l-cheek-bones-decr.target" and incr.name == "l-cheek-bones-incr.target"
    assert by["head/head-oval"].decr is None and by["nose/nose-hump-decr|incr"].opposite is None
    for m in mods:
        if m.opposite:
            assert by[m.opposite].opposite == m.name
    assert not any("asym" in m.name for m in mods)
    assert "ears" not in {m.group for m in mods}  # not in the template (only its boundary)
    ears = [m for m in M.face_modifiers(DATA, include_ears=True) if m.group == "ears"]
    assert len(ears) == 18 and all(m.opposite for m in ears)
    assert by["nose/nose-trans-in|out"].self_symmetric is False
    assert by["nose/nose-hump-decr|incr"].self_symmetric is True


def test_symmetric_subject_is_mirror_symmetric(tpl):
    s = M.sample_subject(np.random.default_rng(5), "male", "asian", 44.0, data=DATA)
    X = s.vertices
    mir = X[tpl.mirror]
    assert np.allclose(mir[:, 0], -X[:, 0], atol=1e-6)
    assert np.allclose(mir[:, 1:], X[:, 1:], atol=1e-6)
    for name, v in s.modifiers.items():
        opp = M._opposite_name(name)
        if opp in s.modifiers:
            assert s.modifiers[opp] == v
    assert s.vertices.shape == (len(tpl.hm08_vertices), 3)
    # raw frame = (base + sum w * targets) * 100 - origin
    assert np.allclose(s.raw_vertices, s.vertices + s.translation_mm)


def test_subject_composition_units(tpl):
    """One target by hand: base (dm) + w * target (dm), * 100 - origin."""
    from facesketch.building import template as T
    base = T.read_base_mesh(DATA).vertices
    path = DATA / "makehuman" / "targets" / "chin" / "chin-width-incr.target"
    idx, dm = M.read_target(path)
    full = base.copy()
    full[idx] += 0.6 * dm
    expect = full[tpl.hm08_vertices] * 100 - tpl.origin_hm08_mm
    got = M.compose({}, {"chin/chin-width-decr|incr": 0.6}, data=DATA)
    assert np.allclose(got, expect, atol=1e-9)


def test_deterministic_and_seeds_differ(train):
    again = M.sample_population(seed=1, n=100, female_count=56, data=DATA)
    assert [s.params() for s in again] == [s.params() for s in train]
    assert all(np.array_equal(a.vertices, b.vertices) for a, b in zip(again, train))
    other = M.sample_population(seed=2, n=30, female_count=16, data=DATA)
    for s in other:
        assert min(np.abs(s.vertices - t.vertices).max() for t in train) > 0.5
    assert {s.subject_id for s in other}.isdisjoint({s.subject_id for s in train})


def test_label_counts_and_ages(train):
    g = Counter(s.gender_label for s in train)
    assert g == {"female": 56, "male": 44}
    for gl, n in (("female", 56), ("male", 44)):
        e = Counter(s.ethnicity_label for s in train if s.gender_label == gl)
        assert set(e) == {"european", "african", "asian"}
        assert max(e.values()) - min(e.values()) <= 1 and sum(e.values()) == n
    e = Counter(s.ethnicity_label for s in train)
    assert max(e.values()) - min(e.values()) <= 1
    ages = np.array([s.age_years for s in train])
    assert ages.min() >= 18 and ages.max() <= 80
    hist = np.histogram(ages, bins=np.linspace(18, 80, 5))[0]
    assert hist.min() >= 20  # stratified: ~25 per quarter
    for s in train:
        assert (s.gender < 0.5) == (s.gender_label == "female")
        dom = M.ETHNICITY_LABELS[s.ethnicity_label]
        assert s.ethnic[dom] >= 0.75 and sum(s.ethnic.values()) == pytest.approx(1.0)


def test_plausible_magnitudes(tpl, train):
    for s in train:
        assert np.linalg.norm(s.vertices - tpl.vertices, axis=1).max() < 35.0
    F = M.mean_shape("female", "european", 30, data=DATA)
    Mm = M.mean_shape("male", "european", 30, data=DATA)
    assert np.ptp(Mm[:, 0]) > np.ptp(F[:, 0]) + 3  # male face wider
    assert np.ptp(Mm[:, 1]) > np.ptp(F[:, 1]) + 5  # and longer
    young = M.mean_shape("female", "european", 25, data=DATA)
    old = M.mean_shape("female", "european", 80, data=DATA)
    assert np.linalg.norm(old - young, axis=1).max() > 3.0  # age changes shape
