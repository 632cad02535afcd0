"""The calibrated size prior (issue 14 item 3): fitted at build on the training subjects
(leave-one-out), stored in the bundle (format version 3), applied when no size is known."""

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent.parent
EXAMPLE = REPO / "data" / "example" / "sketch_landmarks.json"


def _bundle_copy(src: Path, dst: Path, edit) -> Path:
    """A bundle folder at ``dst`` whose files are symlinks to ``src``'s, with ``edit(doc)``
    applied to its manifest."""
    dst.mkdir(parents=True)
    for p in src.iterdir():
        if p.name != "bundle.json":
            os.symlink(p.resolve(), dst / p.name)
    doc = json.loads((src / "bundle.json").read_text())
    edit(doc)
    (dst / "bundle.json").write_text(json.dumps(doc))
    return dst


@pytest.fixture(scope="module")
def calibration(model):
    from facesketch.building import size_calibration
    from facesketch.core import native

    return size_calibration.fit(native.load(), model)


@pytest.fixture(scope="module")
def bundles(model_dir, calibration, tmp_path_factory):
    """(uncalibrated version 2, calibrated version 3) bundles of the built model."""
    src = model_dir / "bundle"
    root = tmp_path_factory.mktemp("bundles")

    def old(doc):
        doc["version"] = 2
        doc.pop("size_calibration", None)

    def new(doc):
        doc["version"] = 3
        doc["size_calibration"] = calibration

    return _bundle_copy(src, root / "v2", old), _bundle_copy(src, root / "v3", new)


def test_the_fit_is_deterministic_and_a_plausible_correction(native, model, calibration):
    from facesketch.building import size_calibration

    again = size_calibration.fit(native, model)
    assert again == calibration
    assert calibration["version"] == 1 and calibration["subjects"] == model.num_subjects
    # The paper prior under-estimates the size by a few per cent: the factor is > 1, and it
    # undoes the measured bias exactly (estimate x factor has geometric-mean ratio 1).
    assert 1.0 < calibration["factor"] < 1.1
    assert math.isclose(calibration["factor"] * (1 + calibration["bias_before"]), 1.0, abs_tol=1e-5)
    assert 0.0 < calibration["log_std"] < 0.2


def test_the_fit_is_leave_one_out(native, model, calibration, monkeypatch):
    """Each subject is estimated with a prior that does not contain it: its own landmarks are
    never in the PCA the estimator is built from."""
    from facesketch.building import size_calibration

    lm = np.asarray(model.subject_landmarks)
    seen = []
    real = native.pca

    def spy(samples, *a, **k):
        seen.append(np.asarray(samples).copy())
        return real(samples, *a, **k)

    class Fs:
        def __getattr__(self, name):
            return spy if name == "pca" else getattr(native, name)

    size_calibration.fit(Fs(), model)
    assert len(seen) == len(lm)
    for j, s in enumerate(seen):
        assert len(s) == len(lm) - 1
        assert not (np.abs(s - lm[j]).max(axis=1) == 0).any()


def test_check_calibration_rejects_malformed_entries():
    from facesketch.core import known_size

    ok = {"version": 1, "factor": 1.02, "log_std": 0.04}
    assert known_size.check_calibration(ok) is ok
    assert known_size.check_calibration(None) is None
    for bad in ({"version": 2, "factor": 1.0, "log_std": 0.0}, {"factor": 1.0, "log_std": 0.0},
                {"version": 1, "factor": float("nan"), "log_std": 0.0},
                {"version": 1, "factor": 3.0, "log_std": 0.0},
                {"version": 1, "factor": 1.0, "log_std": -1.0},
                {"version": 1, "factor": True, "log_std": 0.0}, [1, 2]):
        with pytest.raises(ValueError, match="size_calibration"):
            known_size.check_calibration(bad)
    # Crafted values a finite check lets through: they overflow (scale ** 2) or write NaN into
    # report.json. Each is refused naming the field; the version must be the integer 1.
    crafted = {"posterior_scale": [1e200, 101.0, 0.0, -1.0, float("inf")],
               "surface_scale": [1e300, 100.5, 0.0, "2"],
               "log_std": [1e200, 1.5, -1e-9, float("nan")],
               "factor": [1e200, 0.0, 0.49, 2.01]}
    for field, values in crafted.items():
        for v in values:
            with pytest.raises(ValueError, match=f"where.json: {field}"):
                known_size.check_calibration(dict(ok, **{field: v}), "where.json")
    for v in (1.0, "1", True):
        with pytest.raises(ValueError, match="where.json: expected version 1"):
            known_size.check_calibration(dict(ok, version=v), "where.json")
    # The edges of the sane ranges are accepted.
    edge = {"version": 1, "factor": 2.0, "log_std": 1.0, "posterior_scale": 100.0,
            "surface_scale": 100}
    assert known_size.check_calibration(edge) is edge
    assert known_size.check_calibration(dict(ok, factor=0.5, log_std=0)) is not None


def test_calibrate_scales_about_the_centroid():
    from facesketch.core import known_size

    x = np.random.default_rng(0).normal(size=(83, 3)) * 30
    same, c, m, info = known_size.calibrate(x, None)
    assert same is x and c == 1.0 and info["calibrated"] is False and "rebuild" in info["note"]
    y, c, m, info = known_size.calibrate(x, {"version": 1, "factor": 1.05, "log_std": 0.03})
    assert c == 1.05 and info == {"calibrated": True, "factor": 1.05, "log_std": 0.03}
    np.testing.assert_allclose(y.mean(axis=0), x.mean(axis=0), atol=1e-9)
    np.testing.assert_allclose(y - m, 1.05 * (x - m), atol=1e-9)


def test_bundle_versions(bundles, tmp_path, model_dir):
    from facesketch.core import bundle

    v2, v3 = bundles
    assert bundle.ModelBundle.open(v2).size_calibration is None
    assert bundle.ModelBundle.open(v3).size_calibration["factor"] > 1.0
    missing = _bundle_copy(model_dir / "bundle", tmp_path / "missing",
                           lambda d: (d.update(version=3), d.pop("size_calibration", None)))
    with pytest.raises(bundle.BundleError, match="size_calibration"):
        bundle.ModelBundle.open(missing)
    bad = _bundle_copy(model_dir / "bundle", tmp_path / "bad",
                       lambda d: d.update(version=3, size_calibration={"version": 1, "factor": -2,
                                                                       "log_std": 0.1}))
    with pytest.raises(bundle.BundleError, match="factor"):
        bundle.ModelBundle.open(bad)
    # A crafted value is refused when the bundle opens, naming the manifest and the field.
    for i, (field, v) in enumerate((("posterior_scale", 1e200), ("surface_scale", 1e300),
                                    ("log_std", 1e200), ("log_std", 1e5), ("version", 1.0))):
        entry = {"version": 1, "factor": 1.02, "log_std": 0.04, field: v}
        crafted = _bundle_copy(model_dir / "bundle", tmp_path / f"crafted{i}",
                               lambda d, e=entry: d.update(version=3, size_calibration=e))
        with pytest.raises(bundle.BundleError,
                           match=rf"{crafted / 'bundle.json'}: size_calibration: .*{field}"):
            bundle.ModelBundle.open(crafted)
    # Version 3 requires the entry to be an object; null is not "no calibration".
    null = _bundle_copy(model_dir / "bundle", tmp_path / "null",
                        lambda d: d.update(version=3, size_calibration=None))
    with pytest.raises(bundle.BundleError, match="size_calibration"):
        bundle.ModelBundle.open(null)
    # Versions < 3 define no size_calibration: an entry in their manifest is ignored, not used.
    old_with = _bundle_copy(model_dir / "bundle", tmp_path / "v2with",
                            lambda d: d.update(version=2, size_calibration={
                                "version": 1, "factor": 1.9, "log_std": 0.1}))
    assert bundle.ModelBundle.open(old_with).size_calibration is None
    future = _bundle_copy(model_dir / "bundle", tmp_path / "future", lambda d: d.update(version=4))
    with pytest.raises(bundle.BundleError, match="version"):
        bundle.ModelBundle.open(future)


def test_reconstruct_applies_the_factor_and_leaves_a_known_size_alone(bundles):
    from facesketch.core import landmark_file, reconstruct

    v2, v3 = bundles
    old, new = reconstruct.Reconstructor(v2), reconstruct.Reconstructor(v3)
    lf = landmark_file.read(EXAMPLE)
    factor = new.bundle.size_calibration["factor"]
    for method in ("meshik", "linear"):
        s = reconstruct.Settings(method=method)
        a, b = old.reconstruct(lf, s), new.reconstruct(lf, s)
        m = a.landmarks3d.mean(axis=0)
        np.testing.assert_allclose(b.landmarks3d, m + factor * (a.landmarks3d - m), atol=1e-9)
        assert a.report["size_prior"]["calibrated"] is False
        assert b.report["size_prior"] == {"calibrated": True, "factor": factor,
                                          "log_std": new.bundle.size_calibration["log_std"]}
        ca = np.array(a.report["landmarks3d"]["camera_centre_mm"])
        cb = np.array(b.report["landmarks3d"]["camera_centre_mm"])
        np.testing.assert_allclose(cb, m + factor * (ca - m), atol=2e-3)
        assert not np.allclose(a.vertices, b.vertices)
        # A known size fixes the scale: the calibration changes nothing, bit for bit.
        for known in ({"ipd_mm": 63.0}, {"face_width_mm": 140.0}):
            ks = reconstruct.Settings(method=method, **known)
            ka, kb = old.reconstruct(lf, ks), new.reconstruct(lf, ks)
            assert np.array_equal(ka.landmarks3d, kb.landmarks3d)
            assert np.array_equal(ka.vertices, kb.vertices)
            assert "size_prior" not in kb.report and kb.report["known_size"] == ka.report["known_size"]


def test_the_live_solve_uses_the_calibration_too(bundles):
    """The add-on's re-solve goes through sized_landmarks3d: the same calibrated landmarks."""
    from facesketch.core import landmark_file, reconstruct

    _v2, v3 = bundles
    rec = reconstruct.Reconstructor(v3)
    lf = landmark_file.read(EXAMPLE)
    s = reconstruct.Settings()
    _est, lm3, _c, k, info = rec.sized_landmarks3d(lf, s)
    assert info is None and k == rec.bundle.size_calibration["factor"]
    assert np.array_equal(lm3, rec.reconstruct(lf, s).landmarks3d)


def test_bundle_writer_checks_the_fitted_entry(model_dir, tmp_path, monkeypatch):
    """A build never writes a calibration the runtime would refuse to open."""
    from facesketch.building import bundle_writer, size_calibration
    from facesketch.core import bundle

    np.save(tmp_path / "v.npy", np.zeros((2, 3)))
    monkeypatch.setattr(size_calibration, "fit", lambda fs, model: {
        "version": 1, "factor": 1.01, "log_std": 0.04, "posterior_scale": 1.2,
        "bias_before": -0.01})
    monkeypatch.setattr(size_calibration, "fit_surface", lambda *a: 1e300)
    model_file = model_dir / "bundle" / bundle.MODEL_FILE
    with pytest.raises(ValueError, match="fitted size_calibration: surface_scale"):
        bundle_writer._size_calibration(model_file, tmp_path / "v.npy")
    monkeypatch.setattr(size_calibration, "fit_surface", lambda *a: 2.0)
    assert bundle_writer._size_calibration(model_file, tmp_path / "v.npy")["surface_scale"] == 2.0


def test_parallel_projection_gets_no_factor(bundles):
    """The factor was fitted for a perspective camera (size_calibration.py): a parallel
    projection keeps the prior's size, and the report says why."""
    from facesketch.core import known_size, landmark_file, reconstruct

    v2, v3 = bundles
    old, new = reconstruct.Reconstructor(v2), reconstruct.Reconstructor(v3)
    lf = landmark_file.read(EXAMPLE)
    s = reconstruct.Settings(projection="parallel")
    a, b = old.reconstruct(lf, s), new.reconstruct(lf, s)
    assert np.array_equal(a.landmarks3d, b.landmarks3d) and b.size_scale == 1.0
    assert b.report["size_prior"] == {"calibrated": False, "note": known_size.PARALLEL_NOTE}
    _est, _lm3, _c, k, _info = new.sized_landmarks3d(lf, s)
    assert k == 1.0
    assert new.reconstruct(lf, reconstruct.Settings()).size_scale > 1.0
