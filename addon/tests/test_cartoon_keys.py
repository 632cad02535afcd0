"""The realism <-> cartoon slider as shape keys (issue 17, facesketch.core.cartoon_keys): the
basis, the Cartoon key and the corrective in-betweens reproduce Eq. 5's true solve within
TOLERANCE_MM at 0.25, 0.5, 0.75 and over a sweep of 101 weights, for every bundled CS-face."""

import numpy as np
import pytest

from conftest import REPO

CARTOON = REPO / "data" / "cartoon"
EXAMPLE = REPO / "data" / "example" / "sketch_landmarks.json"
SWEEP = np.linspace(0.0, 1.0, 101)


def _names():
    return sorted(p.parent.name for p in CARTOON.glob("*/face.obj"))


def _solver(rec, lm3, names_weights):
    from facesketch.core import cartoon, cartoon_keys, reconstruct

    faces = [(cartoon.load_cs_face(CARTOON / n / "face.obj", rec.triangles, rec.fs), w)
             for n, w in names_weights]
    return cartoon_keys.blend_solver(rec, faces, lm3, reconstruct.Settings())


def test_default_inbetweens_are_not_the_checked_weights():
    from facesketch.core import cartoon_keys

    assert not {0.25, 0.5, 0.75} & set(cartoon_keys.DEFAULT_INBETWEENS)
    assert cartoon_keys.TOLERANCE_MM == 0.3


@pytest.mark.parametrize("name", _names())
def test_slider_reproduces_the_true_solve(rec, lm3, name):
    from facesketch.core import cartoon_keys

    solve = _solver(rec, lm3, [(name, 1.0)])
    cache = {}

    def cached(s):
        s = round(float(s), 12)
        if s not in cache:
            cache[s] = solve(s)
        return cache[s]

    keys = cartoon_keys.build_keys(cached)
    err = cartoon_keys.interpolation_error(keys, cached, [0.25, 0.5, 0.75, *SWEEP])
    worst = max(err.values())
    print(f"{name}: 0.25 {err[0.25]:.3f} 0.5 {err[0.5]:.3f} 0.75 {err[0.75]:.3f} "
          f"sweep max {worst:.3f} mm")
    assert worst <= cartoon_keys.TOLERANCE_MM, err
    # At the key weights the keys are exact; Cartoon alone is the weight-1 solve.
    for t in (0.0, *cartoon_keys.DEFAULT_INBETWEENS, 1.0):
        assert np.abs(keys.evaluate(t) - cached(t)).max() < 1e-9
    values = keys.key_values(0.5)
    assert values[cartoon_keys.KEY_NAME] == 0.5
    assert sum(v for k, v in values.items() if k != cartoon_keys.KEY_NAME) == pytest.approx(1.0)


def test_one_key_alone_is_not_enough(rec, lm3):
    # Eq. 5 is not linear in the weight: without the in-betweens the slider misses the true
    # solve by more than the tolerance for some bundled CS-face (why the correctives exist).
    from facesketch.core import cartoon_keys

    worst = 0.0
    for name in _names():
        solve = _solver(rec, lm3, [(name, 1.0)])
        keys = cartoon_keys.build_keys(solve, inbetweens=())
        worst = max(worst, max(cartoon_keys.interpolation_error(keys, solve, [0.5]).values()))
    assert worst > cartoon_keys.TOLERANCE_MM


def test_several_cs_faces_keep_their_proportions(rec, lm3):
    from facesketch.core import cartoon, cartoon_keys, reconstruct

    solve = _solver(rec, lm3, [("toon", 0.2), ("goblin", 0.6)])
    faces = [(cartoon.load_cs_face(CARTOON / n / "face.obj", rec.triangles, rec.fs), w)
             for n, w in (("toon", 0.2), ("goblin", 0.6))]
    ref, _ = cartoon.blend_surface(rec, faces, lm3, "blend", reconstruct.Settings())
    assert np.abs(solve(0.8) - ref).max() < 1e-9  # slider at the chosen total = the blend


def test_hat_functions_and_bad_inbetweens():
    from facesketch.core import cartoon_keys

    s = np.linspace(0, 1, 11)
    h = cartoon_keys.hat(s, 0.2, 0.4, 0.6)
    assert h[2] == 0.0 and h[4] == 1.0 and h[6] == 0.0 and h[3] == pytest.approx(0.5)
    # The driver expression is the same function.
    expr = cartoon_keys.hat_expression("var", 0.2, 0.4, 0.6)
    for x in s:
        assert eval(expr, {"max": max, "min": min}, {"var": float(x)}) == \
            pytest.approx(float(cartoon_keys.hat(x, 0.2, 0.4, 0.6)))
    for bad in ((0.5, 0.4), (0.0, 0.5), (0.5, 1.0), (0.3, 0.3)):
        with pytest.raises(ValueError, match="in-between"):
            cartoon_keys.check_inbetweens(bad)


def test_texture_follows_the_slider_by_a_two_texture_mix(rec):
    from facesketch.core import cartoon, cartoon_keys

    synth = rec.texture_synthesizer(256)
    cs = cartoon.load_cs_face(CARTOON / "toon" / "face.obj", rec.triangles, rec.fs)
    human = synth.subject_texture(0)
    for color, mean_bound in (("rgb", 1e-3), ("hsv", 4e-3)):
        err = cartoon_keys.texture_mix_error(synth, human, [(cs.texture, 1.0)], color,
                                             [0.25, 0.5, 0.75])
        print(color, err)
        # RGB: linear in the weight but for clipping; HSV: S and V are, the RGB result is not.
        assert max(e["mean"] for e in err.values()) < mean_bound, err
        assert max(e["max"] for e in err.values()) < 0.1, err
    # The end points are the textures at 0 and 1.
    t0, t1 = cartoon_keys.texture_end_points(synth, human, [(cs.texture, 1.0)], "rgb")
    assert np.array_equal(t1, synth.cartoon_texture(human, cs.texture, 1.0, "rgb"))
    assert np.array_equal(t0, synth.cartoon_texture(human, cs.texture, 0.0, "rgb"))


def test_refined_keys_meet_a_tighter_tolerance(rec, lm3):
    from facesketch.core import cartoon_keys

    solve = _solver(rec, lm3, [("goblin", 1.0)])
    keys = cartoon_keys.build_keys(solve, inbetweens=(0.3, 0.6), tolerance_mm=0.1)
    assert len(keys.correctives) > 2
    err = cartoon_keys.interpolation_error(keys, solve, SWEEP)
    assert max(err.values()) <= 0.15, max(err.values())


def test_corrective_names_are_unique_for_close_weights():
    """Two in-betweens that round to the same 3 decimals still get distinct key names (Blender
    would rename a duplicate and its driver would drive nothing)."""
    from facesketch.core import cartoon_keys

    keys = cartoon_keys.build_keys(lambda s: np.full((4, 3), s * s), (0.4001, 0.4004, 0.9))
    names = [c.name for c in keys.correctives]
    assert len(set(names)) == 3, names
    assert all(n.startswith(cartoon_keys.KEY_NAME + " ") for n in names)
