"""Reconstruction core on the real model: paper sections 5 and 6.1 round trips."""

import numpy as np
import pytest


@pytest.fixture(scope="module")
def heldout(model_dir):
    return np.load(model_dir / "dataset" / "heldout_vertices.npy")


def _file(rec, points3d, distance, f=None, camera=True, noise=0.0, seed=0, observed=None):
    from facesketch.core import landmark_file

    f = f or 0.7 * 1024 * distance / 200
    cam = rec.fs.Camera(rec.fs.Projection.PERSPECTIVE, f, (512.0, 512.0), 1024, 1024)
    uv = np.asarray(rec.fs.LandmarkEstimator.project(points3d, cam, np.array([0, 0, distance]), 0.0))
    uv = uv + np.random.default_rng(seed).normal(0, noise, uv.shape)
    pts = [None if observed is not None and not observed[i] else list(map(float, p))
           for i, p in enumerate(uv)]
    doc = {"format": "facesketch.landmarks", "version": 1, "image": {"width": 1024, "height": 1024},
           "points": pts}
    if camera:
        doc["camera"] = {"model": "perspective", "focal_length_px": f, "principal_point": [512, 512]}
    return landmark_file.parse(doc, "test")


def _shape_error(fs, a, b):
    """Mean distance after similarity alignment (size is not observable, see README)."""
    return float(np.linalg.norm(np.asarray(fs.similarity_transform(a, b, True).apply(a)) - b,
                                axis=1).mean())


def _rigid_error(fs, a, b):
    return float(np.linalg.norm(np.asarray(fs.similarity_transform(a, b, False).apply(a)) - b,
                                axis=1).mean())


def test_meshik_reproduces_training_subjects_from_their_own_landmarks(rec, model_dir):
    from facesketch.core import reconstruct

    tv = np.load(model_dir / "dataset" / "train_vertices.npy")
    m = rec.model
    for i in (0, 50, 99):
        s = reconstruct.Settings(gender=reconstruct.GENDERS[m.subject_gender[i]],
                                 ethnicity=reconstruct.ETHNICITIES[m.subject_ethnicity[i]])
        v, info = rec.surface(tv[i][rec.landmark_vertices], "meshik", s)
        err = _rigid_error(rec.fs, v, tv[i])
        assert err < 1.2, (i, err)
        assert err < 0.3 * _rigid_error(rec.fs, rec.mean, tv[i])
        e = info["energy"]
        assert all(b <= a for a, b in zip(e, e[1:]))  # Gauss–Newton energy never increases
        assert info["landmark_rms_mm"] < 0.1


def test_estimated_landmarks_match_the_truth_and_perspective_beats_parallel(rec, heldout):
    persp, par = [], []
    for i in range(8):
        x = heldout[i][rec.landmark_vertices]
        lf = _file(rec, x, distance=420.0, noise=0.5, seed=i)
        persp.append(_shape_error(rec.fs, np.asarray(rec.landmarks3d(lf).landmarks), x))
        par.append(_shape_error(rec.fs, np.asarray(rec.landmarks3d(lf, "parallel").landmarks), x))
    assert np.mean(persp) < 2.5
    assert np.mean(persp) < np.mean(par)


def test_missing_landmarks_degrade_gracefully(rec, heldout):
    from facesketch.core import reconstruct

    x = heldout[3][rec.landmark_vertices]
    truth = heldout[3]
    rng = np.random.default_rng(5)
    errors = []
    for keep in (83, 60, 30, 10, 3):
        observed = np.zeros(83, bool)
        observed[rng.choice(83, keep, replace=False)] = True
        lf = _file(rec, x, 600.0, observed=observed)
        r = rec.reconstruct(lf, reconstruct.Settings())
        assert np.isfinite(r.vertices).all()
        assert r.report["landmarks3d"]["placed"] == keep
        errors.append(_shape_error(rec.fs, r.vertices, truth))
    mean_face = _shape_error(rec.fs, rec.mean, truth)
    assert errors[0] < mean_face
    assert max(errors) < 2.0 * mean_face  # never wild: fewer points drift toward the mean face


def test_solver_is_reused_and_matches_a_fresh_solve(rec, heldout, native):
    from facesketch.core import reconstruct

    s = reconstruct.Settings(gender="male", ethnicity="asian")
    targets = heldout[1][rec.landmark_vertices]
    a, _ = rec.surface(targets, "meshik", s)
    fresh = native.SurfaceSolver(rec.mean, rec.triangles, rec.landmark_vertices)
    b = np.asarray(fresh.solve(native.eigen_surfaces(rec.model.deformation_group("male_asian")),
                               targets).vertices)
    assert np.abs(a - b).max() < 1e-8


def test_methods_rank_as_in_the_paper_with_true_landmarks(rec, heldout, model_dir):
    import json

    from facesketch.core import reconstruct

    held = [s for s in json.loads((model_dir / "dataset" / "subjects.json").read_text())["subjects"]
            if s["split"] == "heldout"]
    err = {m: [] for m in reconstruct.METHODS}
    for i in range(10):
        s = reconstruct.Settings(gender=held[i]["gender"], ethnicity=held[i]["ethnicity"])
        for m in reconstruct.METHODS:
            v, _ = rec.surface(heldout[i][rec.landmark_vertices], m, s)
            err[m].append(_rigid_error(rec.fs, v, heldout[i]))
    mean = {m: np.mean(e) for m, e in err.items()}
    assert mean["meshik"] < mean["rbf"] < mean["mean"]
    assert mean["meshik"] < 0.5 * mean["mean"]
