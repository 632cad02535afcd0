"""Properties of the ICT-FaceKit -> template registration and mode transfer."""

import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np
import pytest

DATA = Path(os.environ.get("FACESKETCH_DATA")
            or Path(__file__).resolve().parents[2].parent / "shared" / "data")
if not (DATA / "ict_facekit" / "identity_deltas_f32.npy").is_file() or \
        not (DATA / "makehuman" / "base.obj").is_file():
    if os.environ.get("FACESKETCH_REQUIRE_MODEL") == "1":  # under CTest a missing prerequisite fails
        raise RuntimeError(f"open data not found at {DATA} (set $FACESKETCH_DATA)")
    pytest.skip(f"open data not found in {DATA}", allow_module_level=True)

from facesketch.building import ict  # noqa: E402
from facesketch.building import template as T  # noqa: E402


@pytest.fixture(scope="module")
def template():
    return T.build_template(DATA)


@pytest.fixture(scope="module")
def run(template):
    t0 = time.perf_counter()
    tr = ict.register_ict(template, DATA)
    return tr, time.perf_counter() - t0


@pytest.fixture(scope="module")
def transfer(run):
    return run[0]


@pytest.fixture(scope="module")
def ict_data():
    return ict.load_ict(DATA)


def test_load_ict(ict_data):
    neutral, deltas, tris, lm = ict_data
    assert neutral.shape == (26719, 3)
    assert deltas.shape == (100, 26719, 3)
    assert tris.shape[1] == 3 and tris.max() < ict.ICT_FACE_VERTICES
    assert lm.shape == (68,)
    # multi-PIE convention: 36 (subject's right outer eye corner) has x < 0, 45 x > 0
    assert neutral[lm[36], 0] < 0 < neutral[lm[45], 0]


def test_landmark_table_is_mirror_consistent(template):
    pairs = {36: 45, 37: 44, 38: 43, 39: 42, 40: 47, 41: 46, 17: 26, 19: 24, 21: 22,
             31: 35, 32: 34, 48: 54}
    pairs.update({b: a for a, b in pairs.items()})
    idx = {int(h): i for i, h in enumerate(template.hm08_vertices)}
    by_pie = {p: h for h, p, _ in ict.LANDMARKS}
    for h, p, _ in ict.LANDMARKS:
        m = int(template.hm08_vertices[template.mirror[idx[h]]])
        assert m == (by_pie[pairs[p]] if p in pairs else h), (h, p)


def test_similarity_scale(transfer):
    # ICT cm -> template mm: 10 x a factor near 1; a proper rotation
    assert 8.0 < transfer.scale < 12.0
    r = transfer.rotation
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-9) and np.linalg.det(r) > 0


def test_landmark_errors(transfer):
    s = transfer.stats
    assert s["landmark_rms_nonrigid_mm"] < s["landmark_rms_similarity_mm"]
    assert s["landmark_rms_nonrigid_mm"] < 2.0
    assert s["landmark_rms_similarity_mm"] < 6.0
    assert s["surface_distance_covered_mm"]["median"] < 1.0
    assert s["surface_distance_covered_mm"]["max"] <= ict.MAX_CORR_DIST_MM


def test_modes_shape_finite(transfer, template):
    m = transfer.modes
    assert m.shape == (100, len(template.vertices), 3) and m.dtype == np.float64
    assert np.isfinite(m).all()
    assert transfer.covered.sum() > 0.8 * len(template.vertices)


def test_mode_magnitude_matches_ict(transfer):
    s = transfer.stats
    ratio = np.asarray(s["mode_rms_mm_all"]) / np.asarray(s["ict_corr_rms_x_scale_mm_all"])
    assert np.all((ratio > 0.7) & (ratio < 1.3))


def test_modes_zero_where_uncovered(transfer):
    fade = transfer.fade
    assert np.all((fade >= 0) & (fade <= 1)) and np.all(fade[transfer.covered] == 1)
    assert np.all(transfer.modes[:, fade == 0] == 0)
    # harmonic extension obeys the maximum principle: no blow-up at uncovered vertices
    unc = ~transfer.covered
    if unc.any():
        for k in range(5):
            mk = transfer.modes[k]
            assert np.abs(mk[unc]).max() <= np.abs(mk[transfer.covered]).max() + 1e-9


def test_modes_fade_out_with_synthetic_gap(transfer, template, ict_data):
    # pretend ICT does not cover the forehead: the modes must fall smoothly to exactly 0
    x = transfer.fitted_vertices
    covered = transfer.covered & (x[:, 1] < 40.0)
    fade, ext = ict.coverage_operators(x, template.triangles, covered)
    t2 = dataclasses.replace(transfer, covered=covered, fade=fade, _ext=ext,
                             corr_bary=np.where(covered[:, None], transfer.corr_bary, 0.0))
    m = t2.transfer_delta(np.asarray(ict_data[1][0, :ict.ICT_FACE_VERTICES], np.float64))
    far = fade == 0
    assert far.sum() > 50
    assert np.all(m[far] == 0)
    assert np.allclose(m[covered], transfer.modes[0][covered])
    band = (~covered) & ~far
    assert band.any()
    assert np.abs(m[band]).max() <= np.abs(m[covered]).max() + 1e-9


def test_transfer_is_linear(transfer, ict_data):
    d = ict_data[1]
    a = np.asarray(d[3], np.float64)
    b = np.asarray(d[17], np.float64)
    ta, tb, tab = (transfer.transfer_delta(v) for v in (a, b, a + b))
    assert np.allclose(tab, ta + tb, atol=1e-9)
    assert np.allclose(transfer.transfer_delta(2.5 * a), 2.5 * ta, atol=1e-9)
    assert np.allclose(ta, transfer.modes[3], atol=1e-9)


def test_deterministic_and_fast(run, template):
    tr, seconds = run
    assert seconds < 10.0
    again = ict.register_ict(template, DATA)
    assert np.array_equal(again.modes, tr.modes)
    assert np.array_equal(again.fitted_vertices, tr.fitted_vertices)


def test_report(transfer, tmp_path):
    path = tmp_path / "ict_registration.json"
    ict.save_registration_report(transfer, path)
    doc = json.loads(path.read_text())
    for key in ("landmark_rms_similarity_mm", "landmark_rms_nonrigid_mm",
                "surface_distance_covered_mm", "n_uncovered", "similarity"):
        assert key in doc
