"""Per-reconstruction uncertainty (issue 14 item 5): the landmark posterior propagated to the
surface, written to report.json and uncertainty.npz."""

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent.parent
EXAMPLE = REPO / "data" / "example" / "sketch_landmarks.json"


@pytest.fixture(scope="module")
def lf():
    from facesketch.core import landmark_file

    return landmark_file.read(EXAMPLE)


def _unc(rec, lf, **settings):
    from facesketch.core import reconstruct, uncertainty

    s = reconstruct.Settings(**settings)
    r = rec.reconstruct(lf, s)
    return uncertainty.from_result(rec, lf, s, r), r


def test_pipeline_reports_and_writes_it(rec, lf, tmp_path):
    from facesketch.core import pipeline, uncertainty

    out = pipeline.run(rec, pipeline.Request(landmarks=lf, texture_size=None))
    rep = out.report["uncertainty"]
    assert rep["file"] == uncertainty.FILE_NAME and rep["placed"] == int(lf.observed.sum())
    assert 0 < rep["vertex_std_mm"]["mean"] <= rep["vertex_std_mm"]["max"] < 20
    assert "uncertainty" in out.report["timings_ms"]
    files = pipeline.files(out)
    files[uncertainty.FILE_NAME](tmp_path / "a.npz")
    files[uncertainty.FILE_NAME](tmp_path / "b.npz")
    # deterministic bytes (the outputs are compared byte for byte)
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    z = np.load(tmp_path / "a.npz")
    assert z["uncertainty_mm"].shape == (len(out.vertices),)
    assert z["vertex_axis_std_mm"].shape == (len(out.vertices), 3)
    assert z["landmark_std_mm"].shape == (83, 3)
    assert np.isfinite(z["uncertainty_mm"]).all() and (z["uncertainty_mm"] > 0).all()
    assert np.isclose(z["uncertainty_mm"].mean(), rep["vertex_std_mm"]["mean"], atol=1e-3)
    # Off on request, and not for a cartoon (the mesh is not the reconstruction).
    off = pipeline.run(rec, pipeline.Request(landmarks=lf, texture_size=None, uncertainty=False))
    assert "uncertainty" not in off.report and uncertainty.FILE_NAME not in pipeline.files(off)


def test_the_live_stage_never_computes_it(rec, lf, monkeypatch):
    """pipeline.geometry and the add-on's re-solve (session.Session.solve) never touch the
    uncertainty: with every entry point of it broken they still run; run() then fails."""
    from facesketch.core import pipeline, session, uncertainty

    def broken(*_a, **_k):
        raise AssertionError("the uncertainty was computed")

    for name in ("compute", "for_geometry", "for_surface", "from_result", "landmark_posterior"):
        monkeypatch.setattr(uncertainty, name, broken)
    monkeypatch.setattr(rec, "fs", type("BrokenFs", (), {
        "__getattr__": lambda self, n, real=rec.fs: (
            broken if n == "landmark_posterior" else getattr(real, n))})())
    req = pipeline.Request(landmarks=lf, texture_size=None)
    geom = pipeline.geometry(rec, req)
    assert geom.vertices.shape[1] == 3 and "uncertainty" not in geom.report
    solved = session.Session().solve(rec, req)
    assert np.array_equal(solved.vertices, geom.vertices)
    with pytest.raises(AssertionError, match="uncertainty was computed"):
        pipeline.run(rec, req)


def test_linear_propagation_is_exact(rec, lf):
    """For ``linear`` the landmark part equals a Monte-Carlo estimate: landmarks drawn from their
    posterior, each run through the linear fit, the pose removed like the prediction does."""
    from facesketch.core import reconstruct, surfaces, uncertainty

    s = reconstruct.Settings(method="linear")
    r = rec.reconstruct(lf, s)
    u = uncertainty.from_result(rec, lf, s, r)
    post = uncertainty.landmark_posterior(rec, lf, s, r.estimate)
    cov = np.asarray(post.covariance) * r.size_scale ** 2
    calib = rec.bundle.size_calibration
    if calib is not None:  # the calibrated size term and the posterior's scale (uncertainty.py)
        d = (r.landmarks3d - r.landmarks3d.mean(axis=0)).ravel()
        cov = (cov + calib["log_std"] ** 2 * np.outer(d, d)) * calib.get("posterior_scale", 1.0) ** 2
    w, v = np.linalg.eigh(cov)
    root = v * np.sqrt(np.clip(w, 0, None))
    rng = np.random.default_rng(1)
    q = uncertainty.motion_basis(r.vertices)
    n = 300
    acc = np.zeros(r.vertices.size)
    for _ in range(n):
        lm = r.landmarks3d + (root @ rng.standard_normal(len(w))).reshape(-1, 3)
        verts = np.asarray(rec.fs.linear_landmark_fit(rec.vertex_pca(), rec.landmark_vertices,
                                                      np.ascontiguousarray(lm),
                                                      surfaces.LINEAR_NOISE_MM2))
        e = (verts - r.vertices).ravel()
        e = e - q @ (q.T @ e)
        acc += e ** 2
    mc = np.sqrt((acc / n).reshape(-1, 3).sum(axis=1) / 3)
    pred = u.vertex_landmark_part_mm
    assert abs(mc.mean() / pred.mean() - 1) < 0.06
    assert np.corrcoef(mc, pred)[0, 1] > 0.97
    # The total adds the synthesis part: larger everywhere.
    assert (u.vertex_std_mm >= pred - 1e-12).all()


def test_fewer_landmarks_more_noise_more_uncertainty(rec, lf):
    from facesketch.core import uncertainty

    full, _ = _unc(rec, lf)
    import dataclasses

    obs = lf.observed.copy()
    obs[40:70] = False
    pts = np.where(obs[:, None], lf.points, np.nan)
    fewer = dataclasses.replace(lf, observed=obs, points=pts)
    part, _ = _unc(rec, fewer)
    assert part.report["placed"] == int(obs.sum())
    assert part.vertex_landmark_part_mm.mean() > full.vertex_landmark_part_mm.mean()
    assert part.landmark_std_mm[40:70].mean() > full.landmark_std_mm[40:70].mean()
    from facesketch.core import reconstruct

    s = reconstruct.Settings()
    r = rec.reconstruct(lf, s)
    noisy = uncertainty.compute(rec, lf, s, r.estimate, r.landmarks3d, r.vertices,
                                r.size_scale, pixel_noise_px=4.0)
    assert noisy.vertex_landmark_part_mm.mean() > full.vertex_landmark_part_mm.mean()
    with pytest.raises(ValueError, match="pixel noise"):
        uncertainty.compute(rec, lf, s, r.estimate, r.landmarks3d, r.vertices, pixel_noise_px=0)


def test_a_known_size_removes_the_size_uncertainty(rec, lf):
    free, _ = _unc(rec, lf)
    known, r = _unc(rec, lf, ipd_mm=63.0)
    assert "known_size" in r.report and known.report["size_log_std"] == "known size"
    assert known.vertex_std_mm.mean() < free.vertex_std_mm.mean()


def test_motion_basis_spans_rigid_motions():
    from facesketch.core import uncertainty

    p = np.random.default_rng(2).normal(size=(50, 3)) * 40
    q = uncertainty.motion_basis(p)
    assert q.shape == (150, 6)
    np.testing.assert_allclose(q.T @ q, np.eye(6), atol=1e-10)
    # a small rotation + translation of the points lies in the span
    a = 1e-3
    rot = np.array([[1, -a, 0], [a, 1, 0], [0, 0, 1]])
    moved = (p - p.mean(0)) @ rot.T + p.mean(0) + [1, 2, 3]
    d = (moved - p).ravel()
    assert np.linalg.norm(d - q @ (q.T @ d)) < 1e-5 * np.linalg.norm(d)
    qs = uncertainty.motion_basis(p, scale=True)
    d = (0.01 * (p - p.mean(0))).ravel()
    assert np.linalg.norm(d - qs @ (qs.T @ d)) < 1e-9 * np.linalg.norm(d)
    assert np.linalg.norm(d - q @ (q.T @ d)) > 0.5 * np.linalg.norm(d)


def test_heat_colors():
    from facesketch.core import uncertainty

    c = uncertainty.heat_colors(np.array([0.0, 1.0, 2.0]))
    assert c.shape == (3, 4) and (c >= 0).all() and (c <= 1).all()
    assert c[0, 2] > c[0, 0] and c[2, 0] > c[2, 2]   # blue = certain, red = uncertain


def test_the_calibration_check_runs_on_a_held_out_set(rec):
    from facesketch.evaluation import evaluate, uncertainty as unc_eval

    maps = {}
    out = unc_eval.calibration(evaluate.uncertainty_protocol(), rec, "heldout", ("linear",),
                               n_subjects=3, maps=maps)
    r = out["linear"]
    assert r["subjects"] == 3
    assert 0 < r["within_1sigma"] < r["within_2sigma"] <= 1
    assert r["z_rms"] > 0 and r["predicted_std_mm"] > 0 and r["actual_rms_error_mm"] > 0
    pred, err = maps[("heldout", "linear")]
    assert pred.shape == err.shape == (len(rec.mean),)
    # where on the face the error is: the prediction follows it
    assert r["corr_vertex"] > 0.5


def test_the_evaluation_gets_its_protocol_explicitly(rec, tmp_path):
    """evaluate passes the calibration exactly what it uses (a Protocol, not its module), and
    the heat map is drawn through it."""
    from facesketch.evaluation import evaluate, uncertainty as unc_eval

    protocol = evaluate.uncertainty_protocol()
    assert isinstance(protocol, unc_eval.Protocol)
    assert protocol.heldout_sets == tuple(evaluate.HELDOUT_SETS)
    doc = unc_eval.run(protocol, rec=rec, n_subjects=2, methods=("linear",), progress=None,
                       figure=tmp_path / "uncertainty_heatmap.png")
    assert set(doc["sets"]) == {s for n in evaluate.HELDOUT_SETS for s in (n, n + "_known_ipd")}
    assert doc["figure"] == str(tmp_path / "uncertainty_heatmap.png")
    assert (tmp_path / "uncertainty_heatmap.png").stat().st_size > 10_000
