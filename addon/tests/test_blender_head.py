"""core/blender_head.py (bpy-free): the head's arrays for Blender (issue 13)."""

import numpy as np

from facesketch.core import blender_head as bh
from facesketch.core import blender_logic as bl
from facesketch.core import head as H


def test_settings_items():
    from facesketch.core import options

    iris = options.IRIS.enum_items()
    assert [i[0] for i in iris] == [w.upper() for w in H.IRISES]
    assert len(iris) == 9 and all(i[2] for i in iris)
    assert [i[0] for i in options.EYEBROWS.enum_items()] == ["001", "006", "010"]
    assert set(bh.PART_OBJECTS) == set(H.PARTS)
    assert bh.PART_OBJECTS["eyes"] == "FaceSketch Eyes" and bh.HEAD_OBJECT == "FaceSketch Head"


def test_polygon_arrays_mixed_sizes():
    v = np.arange(15, dtype=float).reshape(5, 3)
    co, loops, starts, totals, uvs = bh.polygon_arrays(
        v, [4, 3], [0, 1, 2, 3, 1, 4, 2], [0, 1, 2, 3, 1, 4, 2], np.arange(10.0).reshape(5, 2))
    assert co.dtype == np.float32 and np.allclose(co, bl.model_to_blender(v).ravel())
    assert list(starts) == [0, 4] and list(totals) == [4, 3] and list(loops) == [0, 1, 2, 3, 1, 4, 2]
    assert np.allclose(uvs[8:10], [2.0, 3.0])


def test_deltas_convert_like_positions_and_keys_are_absolute():
    rng = np.random.default_rng(0)
    basis = rng.normal(size=(7, 3)) * 50
    d = rng.normal(size=(3, 7, 3)).astype(np.float32) * 5
    db = bh.blender_deltas(d)
    assert db.shape == (3, 21)
    for k in range(3):  # Blender frame of (basis + delta) == Blender basis + converted delta
        want = bl.model_to_blender(basis + d[k]).ravel()
        got = bh.key_coordinates(bh.blender_co(basis), db)[k]
        assert np.allclose(got, want, atol=1e-6)


def test_texture_subject_from_the_texture_key():
    assert bh.texture_subject((1024, ("eyes", 3), ("outline", 17))) == 17
    from facesketch.core import session
    key = session.texture_key(1024, {"eyes": {"subject": 3}, "outline": {"subject": 17}}, 4)
    assert bh.texture_subject(key) == 17
    assert bh.texture_subject(None) is None


def test_srgb_to_linear():
    assert np.allclose(bh.srgb_to_linear((0.0, 1.0, 0.5)), (0.0, 1.0, 0.21404), atol=1e-4)


def _quad_part():
    """Two quads: the first's UVs on the image's opaque left half, the second's on its clear
    right half."""
    uv = np.array([[0.1, 0.1], [0.4, 0.1], [0.4, 0.9], [0.1, 0.9],
                   [0.6, 0.1], [0.9, 0.1], [0.9, 0.9], [0.6, 0.9]])
    return H.Part("eyes", "p", np.zeros((8, 3)), uv, np.array([4, 4]), np.arange(8),
                  np.arange(8), None)


def test_visible_faces_leave_out_the_clear_shell():
    img = np.ones((8, 8, 4), np.float32)
    img[:, 4:, 3] = 0.0
    part = _quad_part()
    assert bh.visible_faces(part, img).tolist() == [True, False]
    assert bh.visible_faces(part, img[..., :3]).tolist() == [True, True]
    co, loops, starts, totals, uvs = bh.part_arrays(part, bh.visible_faces(part, img))
    assert len(co) == 24 and loops.tolist() == [0, 1, 2, 3] and totals.tolist() == [4]
    assert np.allclose(uvs.reshape(-1, 2), part.uv[:4])


def test_card_tint_is_the_alpha_weighted_colour():
    img = np.zeros((2, 2, 4), np.float32)
    img[0, 0] = (0.2, 0.1, 0.0, 1.0)
    img[1, 1] = (1.0, 1.0, 1.0, 0.0)      # clear texels do not count
    assert np.allclose(bh.card_tint(img), (0.2, 0.1, 0.0))
