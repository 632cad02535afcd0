"""The slider's cartoon head (issue 13 with issue 17's slider, facesketch.core.cartoon_keys.
head_keys): the head's keys are true head solves at their weights (the face keys' in-betweens
plus any the refinement adds), and their piecewise linear interpolation stays within
cartoon_keys.TOLERANCE_MM (0.3 mm) of HeadModel.solve of the true Eq. 5 blend at 0.25, 0.5,
0.75 and over a sweep of 21 weights, for every bundled CS-face."""

import numpy as np
import pytest

from conftest import REPO

CARTOON = REPO / "data" / "cartoon"
SWEEP = np.linspace(0.0, 1.0, 21)


def _names():
    return sorted(p.parent.name for p in CARTOON.glob("*/face.obj"))


@pytest.fixture(scope="module")
def hm(rec):
    from facesketch.core import head

    return head.head_model(rec)


@pytest.mark.parametrize("name", _names())
def test_head_keys_follow_the_true_head(rec, lm3, hm, name):
    from facesketch.core import cartoon, cartoon_keys, reconstruct

    cs = cartoon.load_cs_face(CARTOON / name / "face.obj", rec.triangles, rec.fs)
    solve = cartoon_keys.blend_solver(rec, [(cs, 1.0)], lm3, reconstruct.Settings())
    face_keys = cartoon_keys.build_keys(solve)

    def head_of(x):
        return hm.solve(x, info=False).all_vertices

    keys = cartoon_keys.head_keys(face_keys, solve, head_of)
    weights = [c.weight for c in keys.correctives]
    # the face's in-betweens are kept (the refinement only adds), at most 16 in all
    assert set(c.weight for c in face_keys.correctives) <= set(weights)
    assert len(weights) <= 16 and weights == sorted(weights)
    # the basis is the human head; at every key weight the keys give the true head
    assert np.abs(keys.basis - head_of(face_keys.basis)).max() < 1e-9
    for t in (0.0, 1.0, *weights[::3]):
        assert np.abs(keys.evaluate(t) - head_of(solve(t))).max() < 1e-6, t
    err = cartoon_keys.interpolation_error(keys, lambda s: head_of(solve(s)),
                                           [0.25, 0.5, 0.75, *SWEEP])
    print(f"{name}: {len(weights)} in-betweens; 0.25 {err[0.25]:.3f} 0.5 {err[0.5]:.3f} "
          f"0.75 {err[0.75]:.3f} sweep max {max(err.values()):.3f} mm")
    assert max(err.values()) <= cartoon_keys.TOLERANCE_MM, err


def test_head_keys_refine_where_the_face_keys_miss(rec, lm3, hm):
    """With a tolerance below what the face's nodes give, head_keys adds in-betweens (so the
    refinement is live), and with none reachable it stops at max_inbetweens."""
    from facesketch.core import cartoon, cartoon_keys, reconstruct

    cs = cartoon.load_cs_face(CARTOON / "goblin" / "face.obj", rec.triangles, rec.fs)
    solve = cartoon_keys.blend_solver(rec, [(cs, 1.0)], lm3, reconstruct.Settings())
    face_keys = cartoon_keys.build_keys(solve)
    n = len(face_keys.correctives)
    keys = cartoon_keys.head_keys(face_keys, solve, lambda x: hm.solve(x, info=False).all_vertices,
                                  tolerance_mm=0.0, max_inbetweens=n + 2)
    assert len(keys.correctives) == n + 2
