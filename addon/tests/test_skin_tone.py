"""Skin tone (issue 14, item 6): CIELAB and CIEDE2000 against published values, the tone
transfer's properties, and the swatch setting the skin for all 60 gender x ethnicity x tone
combinations of the built model."""

import numpy as np
import pytest

from facesketch.core import skin_tone as st

# Sharma, Wu & Dalal (2005), Table 1: pairs 1, 7, 13, 17, 25 and their dE2000.
SHARMA = [((50.0, 2.6772, -79.7751), (50.0, 0.0, -82.7485), 2.0425),
          ((50.0, 0.0, 0.0), (50.0, -1.0, 2.0), 2.3669),
          ((50.0, 2.4900, -0.0010), (50.0, -2.4900, 0.0011), 7.2195),
          ((50.0, 2.5, 0.0), (73.0, 25.0, -18.0), 27.1492),
          ((60.2574, -34.0099, 36.2677), (60.4626, -34.1751, 39.4387), 1.2644)]


@pytest.mark.parametrize("lab1,lab2,expected", SHARMA)
def test_ciede2000_matches_sharma_table(lab1, lab2, expected):
    assert st.delta_e2000(lab1, lab2) == pytest.approx(expected, abs=1e-4)
    assert st.delta_e2000(lab2, lab1) == pytest.approx(expected, abs=1e-4)


def test_lab_known_values_and_round_trip():
    assert st.srgb_to_lab([1.0, 1.0, 1.0]) == pytest.approx([100.0, 0.0, 0.0], abs=1e-3)
    assert st.srgb_to_lab([0.0, 0.0, 0.0]) == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)
    # sRGB red in CIELAB D65: (53.24, 80.09, 67.20)
    assert st.srgb_to_lab([1.0, 0.0, 0.0]) == pytest.approx([53.24, 80.09, 67.20], abs=0.02)
    rgb = np.random.default_rng(1).random((500, 3))
    assert st.lab_to_srgb(st.srgb_to_lab(rgb)) == pytest.approx(rgb, abs=1e-6)


def _skin(rng, base, size=64):
    """A synthetic skin texture: base colour, smooth shading and fine noise."""
    y, x = np.mgrid[0:size, 0:size] / size
    shade = 0.9 + 0.1 * np.sin(3 * x) * np.cos(2 * y)
    noise = rng.normal(0, 0.02, (size, size, 1))
    return np.clip(np.asarray(base)[None, None] * shade[..., None] + noise, 0, 1).astype(np.float32)


def test_transfer_sets_forehead_to_the_target_and_keeps_detail():
    rng = np.random.default_rng(3)
    img = _skin(rng, (0.85, 0.70, 0.60))
    forehead = np.zeros(img.shape[:2], bool)
    forehead[5:20, 20:44] = True
    valid = np.ones(img.shape[:2], bool)
    valid[:, :3] = False                       # outside the layout: untouched
    target = np.array([0.36, 0.24, 0.17])      # a dark-brown swatch
    out, rep = st.transfer_tone(img, forehead, valid, target)
    assert rep.delta_e_before > 30.0
    med = st.forehead_median(out, forehead)
    assert st.delta_e2000(st.srgb_to_lab(med), st.srgb_to_lab(target)) < 1.0
    assert rep.delta_e_after < 1.0
    assert np.array_equal(out[~valid], img[~valid])
    # detail kept: the lightness pattern is the same up to a scale (the L* ratio)
    l0, l1 = st.srgb_to_lab(img[valid])[:, 0], st.srgb_to_lab(out[valid])[:, 0]
    assert np.corrcoef(l0, l1)[0, 1] > 0.999
    # the identity target changes nothing (beyond float rounding)
    same, rep2 = st.transfer_tone(img, forehead, valid, st.forehead_median(img, forehead))
    assert rep2.delta_e_before < 1e-6
    assert np.abs(same - img).max() < 2e-4


def test_neutral_texels_stay_neutral_and_lips_are_not_oversaturated():
    """Hair and shadows (a* = b* = 0) keep no colour cast; chroma scales stay in CHROMA_GAIN."""
    img = np.zeros((16, 16, 3), np.float32)
    img[:8] = (0.85, 0.70, 0.60)               # pale skin, the forehead
    img[8:12] = (0.3, 0.3, 0.3)                # grey hair
    img[12:] = (0.8, 0.35, 0.35)               # lips
    forehead = np.zeros((16, 16), bool)
    forehead[:8] = True
    valid = np.ones((16, 16), bool)
    target = np.array([0.55, 0.33, 0.22])      # a saturated brown swatch
    gain, shift = st.tone_map(st.srgb_to_lab(img[0, 0]), st.srgb_to_lab(target))
    assert st.CHROMA_GAIN[0] <= gain[1] <= st.CHROMA_GAIN[1]
    assert st.CHROMA_GAIN[0] <= gain[2] <= st.CHROMA_GAIN[1]
    out, rep = st.transfer_tone(img, forehead, valid, target)
    assert rep.delta_e_after < 0.5
    hair = st.srgb_to_lab(out[9, 0])
    assert np.hypot(hair[1], hair[2]) < 6.0    # no green or orange cast on grey
    lips0, lips1 = st.srgb_to_lab(img[13, 0]), st.srgb_to_lab(out[13, 0])
    assert np.hypot(lips1[1], lips1[2]) < 1.6 * np.hypot(lips0[1], lips0[2])


def test_transfer_refuses_bad_targets():
    img = np.full((8, 8, 3), 0.5, np.float32)
    m = np.ones((8, 8), bool)
    for bad in ([1.2, 0.5, 0.5], [np.nan, 0.1, 0.1], [-0.1, 0.2, 0.2]):
        with pytest.raises(ValueError, match="skin tone colour"):
            st.transfer_tone(img, m, m, bad)
    with pytest.raises(ValueError, match="no texels"):
        st.transfer_tone(img, np.zeros((8, 8), bool), m, [0.5, 0.5, 0.5])


def test_every_swatch_sets_the_skin(model_dir):
    """The issue's goal on the built model: all 60 combinations within dE2000 <= 6 of the swatch,
    ordered by lightness as the swatches are."""
    from facesketch.evaluation import skin_tones

    doc = skin_tones.evaluate(model=model_dir, texture_size=128, progress=None)
    assert doc["combinations"] == 60
    assert doc["delta_e2000_max"] <= skin_tones.GOAL_DELTA_E
    assert doc["within_goal"] == 60
    assert doc["ordered_like_swatches"]
    assert doc["without_transfer_max"] > 10.0  # the transfer is what makes the swatch matter
    # the skin the transfer does not match directly follows too (cheeks, chin, temples)
    assert doc["skin_delta_e2000_median"] <= 4.0


def test_native_affine_map_equals_the_numpy_path(native):
    """apply_affine_color (the native map) gives the numpy fallback's texture."""
    rng = np.random.default_rng(7)
    img = _skin(rng, (0.8, 0.6, 0.5), size=96)
    forehead = np.zeros(img.shape[:2], bool)
    forehead[10:30, 30:60] = True
    valid = np.ones(img.shape[:2], bool)
    valid[:, 90:] = False
    a, ra = st.transfer_tone(img, forehead, valid, [0.4, 0.26, 0.18], native)
    b, rb = st.transfer_tone(img, forehead, valid, [0.4, 0.26, 0.18])
    assert np.abs(a - b).max() < 1e-5
    assert np.array_equal(a[~valid], img[~valid])
    # the forehead's flat indices and the valid texels' (what the synthesizer caches) give the
    # masks' result exactly, on both paths
    for fs, want, rep in ((native, a, ra), (None, b, rb)):
        c, rc = st.transfer_tone(img, np.flatnonzero(forehead), valid, [0.4, 0.26, 0.18], fs,
                                 valid_index=np.flatnonzero(valid))
        assert np.array_equal(c, want) and rc.as_dict() == rep.as_dict()
    with pytest.raises(ValueError, match="no texels"):
        st.transfer_tone(img, np.zeros(0, np.int64), valid, [0.4, 0.26, 0.18])
    with pytest.raises(ValueError, match="mask"):
        native.apply_affine_color(img, valid[:50], np.eye(4, 3))
    with pytest.raises(ValueError, match="4 by 3"):
        native.apply_affine_color(img, valid, np.eye(3))
    bad = np.eye(4, 3)
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        native.apply_affine_color(img, valid, bad)

