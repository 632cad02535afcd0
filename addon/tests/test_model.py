"""Properties of the built dataset and statistical model (paper section 4)."""

from facesketch.core import images  # noqa: E402
import json
import subprocess

import numpy as np
import pytest

from conftest import REPO


@pytest.fixture(scope="module")
def info(model_dir):
    out = subprocess.run([str(REPO / "tools" / "facesketch"), "info", "--json", "--model",
                          str(model_dir)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.fixture(scope="module")
def subjects(model_dir):
    return json.loads((model_dir / "dataset" / "subjects.json").read_text())["subjects"]


@pytest.fixture(scope="module")
def build_settings(model_dir):
    """The settings the model was built with: one of build-model's configurations (issue 14:
    the paper's 100 subjects, the default, or the 600-subject wide population)."""
    from facesketch.building import dataset

    s = json.loads((model_dir / "dataset" / "subjects.json").read_text())["settings"]
    assert s in [c.as_dict() for c in dataset.CONFIGS.values()]
    return s


def test_info_reports_the_interface_fields(info, build_settings):
    assert 1900 <= info["template"]["vertices"] <= 2200
    assert info["template"]["triangles"] == 3940
    s = info["subjects"]
    n, nf = build_settings["train_count"], build_settings["train_female"]
    assert (s["train"], s["heldout"], s["female"], s["male"]) == (n, 30, nf, n - nf)
    assert sum(s["by_ethnicity"].values()) == n
    assert min(s["by_ethnicity"].values()) >= 30
    assert info["landmark_pca"]["explained_variance"] >= 0.95
    assert len(info["skin_tones"]) == 10
    assert all(0.0 <= c <= 1.0 for t in info["skin_tones"] for c in t)
    assert info["model_file"].endswith("model.fsm")


def test_skin_tone_bases_are_ordered_light_to_dark_and_spread(info):
    lum = [0.2126 * r + 0.7152 * g + 0.0722 * b for r, g, b in info["skin_tones"]]
    assert lum == sorted(lum, reverse=True)
    assert lum[0] - lum[-1] > 0.2  # European to African skins


def test_landmark_pca_reconstructs_training_subjects(model):
    p = model.landmark_pca
    x = np.asarray(model.subject_landmarks)
    comps = np.asarray(p.components)
    assert np.allclose(comps @ comps.T, np.eye(p.num_components), atol=1e-9)
    rec = (x - p.mean) @ comps.T @ comps + p.mean
    residual = ((rec - x) ** 2).sum() / (len(x) - 1)
    assert residual <= 0.05 * p.total_variance + 1e-9
    # Per subject: the retained components capture most of every subject's deviation.
    dev = np.linalg.norm(x - p.mean, axis=1)
    err = np.linalg.norm(rec - x, axis=1)
    assert np.median(err / dev) < 0.3


def test_subject_landmarks_are_the_landmark_vertices(model, model_dir):
    v = np.load(model_dir / "dataset" / "train_vertices.npy")
    lm = np.asarray(model.subject_landmarks).reshape(len(v), -1, 3)
    assert np.array_equal(lm, v[:, model.landmark_vertices])
    assert np.allclose(np.asarray(model.mean_vertices), v.mean(axis=0))


def test_deformation_pca_per_group(model, build_settings):
    groups = {d.group: d for d in model.deformation}
    assert "all" in groups
    for g in ("female", "male"):
        for e in ("european", "african", "asian"):
            d = groups[f"{g}_{e}"]
            assert len(d.subjects) >= 10
            for p in (d.log_rotation, d.stretch):
                assert p.explained_variance >= build_settings["deformation_variance"]
                c = np.asarray(p.components)
                assert np.allclose(c @ c.T, np.eye(len(c)), atol=1e-8)
    nf = model.num_triangles
    assert groups["all"].log_rotation.dimension == 3 * nf
    assert groups["all"].stretch.dimension == 6 * nf


def test_subject_recovered_from_its_own_deformation_gradients(native, model, model_dir):
    v = np.load(model_dir / "dataset" / "train_vertices.npy")
    mean = np.asarray(model.mean_vertices)
    tri = np.asarray(model.triangles)
    solver = native.DeformationGradientSolver(mean, tri)
    for i in (0, 42, 99):
        g = native.deformation_gradients(mean, v[i], tri)
        lr, st = native.deformation_features(g)
        x = solver.solve(native.compose_deformation_gradients(lr, st))
        x += v[i].mean(axis=0) - x.mean(axis=0)
        assert np.abs(x - v[i]).max() < 1e-6


def test_eigen_surfaces_are_mean_plus_scaled_eigenvectors(native, model):
    d = model.deformation_group("female_asian")
    e = native.eigen_surfaces(d, 5)
    assert e.count == 6
    assert np.allclose(e.log_rotation[0], d.log_rotation.mean)
    step = e.stretch[3] - d.stretch.mean
    assert np.isclose(np.linalg.norm(step), np.sqrt(d.stretch.variances[2]))


def test_skin_tone_likelihood_rows_are_probabilities(model, subjects, build_settings):
    psi = np.asarray(model.skin_tone_likelihood)
    assert psi.shape == (build_settings["train_count"], 10)
    assert (psi >= 0).all() and np.allclose(psi.sum(axis=1), 1.0)
    # Dark (African) subjects are most likely under the darkest bases, light ones under light.
    train = [s for s in subjects if s["split"] == "train"]
    best = psi.argmax(axis=1)
    african = np.array([s["ethnicity"] == "african" for s in train])
    assert best[african].mean() > best[~african].mean()


def test_dataset_labels_and_split(subjects, model_dir, build_settings):
    train = [s for s in subjects if s["split"] == "train"]
    held = [s for s in subjects if s["split"] == "heldout"]
    assert len(train) == build_settings["train_count"] and len(held) == 30
    ages = np.array([s["age_years"] for s in train])
    assert ages.min() < 25 and ages.max() > 70
    hv = np.load(model_dir / "dataset" / "heldout_vertices.npy")
    tv = np.load(model_dir / "dataset" / "train_vertices.npy")
    d = np.linalg.norm((hv[:, None] - tv[None]).reshape(len(hv), len(tv), -1), axis=2)
    assert d.min() > 1.0  # no held-out subject duplicates a training subject
    for s in subjects:
        assert (model_dir / "dataset" / s["texture"]).is_file()
        assert len(s["landmarks3d"]) == 83


def test_textures_carry_tone_spread(native, model_dir, subjects):
    tones = np.array([s["forehead_rgb"] for s in subjects if s["split"] == "train"])
    assert tones.std(axis=0).min() > 0.02
    img = images.read_image(str(model_dir / "mean_texture.png"))
    assert img.shape[:2] == (512, 512)


def test_corrupted_model_is_rejected(native, model_dir, tmp_path):
    raw = (model_dir / "model.fsm").read_bytes()
    p = tmp_path / "cut.fsm"
    p.write_bytes(raw[: len(raw) // 3])
    with pytest.raises(native.Error, match="truncated"):
        native.load_statistical_model(str(p))
    other = bytearray(raw)
    other[8] = 99
    p.write_bytes(bytes(other))
    with pytest.raises(native.Error, match="version 99"):
        native.load_statistical_model(str(p))
