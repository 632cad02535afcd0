"""The held-out evaluation (facesketch.evaluation.evaluate) in quick mode, and its error measure."""

import json
import math

import numpy as np
import pytest


@pytest.fixture(scope="module")
def quick_run(model_dir, tmp_path_factory):
    from facesketch.evaluation import evaluate

    out = tmp_path_factory.mktemp("evaluation")
    doc = evaluate.evaluate(model=model_dir, out=out, quick=True, figures_dir=None, progress=None)
    return out, doc


def test_outputs_written(quick_run):
    out, doc = quick_run
    on_disk = json.loads((out / "results.json").read_text())
    assert on_disk["format"] == "facesketch.evaluation"
    assert on_disk["protocol"]["subjects"] == 5
    assert on_disk["protocol"]["noise_px"] == [1.0]
    table = (out / "table.md").read_text()
    assert "| meshik |" in table and "| meshik (parallel) |" in table
    assert "1px known" in table


def test_results_structure_and_values(quick_run):
    from facesketch.evaluation import evaluate

    _, doc = quick_run
    res = doc["results"]
    assert set(res) == set(evaluate.METHODS) | {evaluate.PARALLEL}
    for m in evaluate.METHODS:
        assert set(res[m]["1px"]) == set(evaluate.CAMERAS)
    assert set(res[evaluate.PARALLEL]["1px"]) == {"camera_known"}
    for m, by_noise in res.items():
        for cams in by_noise.values():
            for r in cams.values():
                for key in ("mean_mm", "median_mm", "median_subject_mm"):
                    assert math.isfinite(r[key]) and r[key] > 0, (m, key)
                assert math.isfinite(r["std_mm"]) and r["std_mm"] >= 0
                assert len(r["per_subject_mm"]) == 5
                assert all(v > 0 for v in r["per_subject_mm"])
                assert set(r["per_region_mm"]) == set(evaluate.REGIONS)
                assert all(math.isfinite(v) and v > 0 for v in r["per_region_mm"].values())
                sim = r["similarity_aligned"]
                assert 0 < sim["mean_mm"] and math.isfinite(sim["mean_mm"])
    assert [g["name"] for g in doc["goals"]] == ["meshik / rbf", "meshik / mean", "meshik mean error"]
    assert all(isinstance(g["pass"], bool) for g in doc["goals"])
    assert sum(doc["region_vertices"].values()) == 2041
    assert all(s["landmarks_inside_image"] for s in doc["subjects"])


def test_meshik_beats_mean_face(quick_run):
    _, doc = quick_run
    for cam in ("camera_known", "camera_unknown"):
        mesh = doc["results"]["meshik"]["1px"][cam]["mean_mm"]
        mean = doc["results"]["mean"]["1px"][cam]["mean_mm"]
        assert mesh < mean, (cam, mesh, mean)


def test_error_of_truth_against_itself_is_zero(model_dir):
    from facesketch.evaluation import evaluate
    from facesketch.core import reconstruct

    rec = reconstruct.Reconstructor(model_dir)
    truth = np.load(model_dir / "dataset" / "heldout_vertices.npy")[0]
    d, _ = evaluate.aligned_errors(rec.fs, truth, truth, False)
    assert d.shape == (truth.shape[0],)
    assert d.max() < 1e-6
    # a rigid motion of the truth is removed exactly
    a = 0.3
    rot = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    moved = truth @ rot.T + np.array([12.0, -7.0, 40.0])
    d, _ = evaluate.aligned_errors(rec.fs, moved, truth, False)
    assert d.max() < 1e-6
    # a scaled copy is not removed by the rigid error, but is by the similarity diagnostic
    scaled = 1.05 * (truth - truth.mean(axis=0)) + truth.mean(axis=0)
    rigid, _ = evaluate.aligned_errors(rec.fs, scaled, truth, False)
    sim, t = evaluate.aligned_errors(rec.fs, scaled, truth, True)
    assert rigid.mean() > 1.0
    assert sim.max() < 1e-6 and abs(t.scale - 1 / 1.05) < 1e-9


def test_similarity_never_has_a_larger_rms_than_rigid(model_dir):
    """Both alignments are least-squares optimal and a similarity includes every rigid motion,
    so its root-mean-square error can only be smaller (the mean error can be larger)."""
    from facesketch.evaluation import evaluate
    from facesketch.core import reconstruct

    rec = reconstruct.Reconstructor(model_dir)
    truth = np.load(model_dir / "dataset" / "heldout_vertices.npy")[0]
    rng = np.random.default_rng(5)
    for _ in range(10):
        noisy = truth * rng.uniform(0.9, 1.1) + rng.normal(0, 2.0, truth.shape)
        rigid, _ = evaluate.aligned_errors(rec.fs, noisy, truth, False)
        sim, _ = evaluate.aligned_errors(rec.fs, noisy, truth, True)
        assert np.sqrt((sim ** 2).mean()) <= np.sqrt((rigid ** 2).mean()) + 1e-9


def test_the_landmark_files_carry_the_pixel_noise(quick_run):
    _, doc = quick_run
    measured = doc["protocol"]["measured_noise_rms_px"]["1px"]
    assert 0.85 < measured < 1.15, measured


def test_protocol_is_deterministic_and_nested():
    from facesketch.evaluation import evaluate

    a, b = evaluate.draw_protocol(30), evaluate.draw_protocol(30)
    assert all(np.array_equal(x["unit_noise"], y["unit_noise"]) for x, y in zip(a, b))
    assert all(450 <= p["distance_mm"] <= 900 for p in a)
    assert all(abs(c) <= 15 for p in a for c in p["centre_mm"][:2])
    five = evaluate.draw_protocol(5)
    assert [p["distance_mm"] for p in five] == [p["distance_mm"] for p in a[:5]]
