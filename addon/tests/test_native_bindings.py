"""The pybind11 module: errors map to Python exceptions, arrays round-trip, maths holds."""

from facesketch.core import images  # noqa: E402
import numpy as np
import pytest


def test_bad_input_raises_value_error(native):
    with pytest.raises(ValueError, match="at least 2 samples"):
        native.pca(np.zeros((1, 4)))
    with pytest.raises(ValueError):
        native.polar_decomposition(np.full((3, 3), np.nan))
    v = np.random.default_rng(0).normal(size=(4, 3))
    with pytest.raises(ValueError, match="out of range"):
        native.DeformationGradientSolver(v, np.array([[0, 1, 9]], np.int32))


def test_io_failures_raise_the_module_error(native, tmp_path):
    bad = tmp_path / "bad.fsm"
    bad.write_bytes(b"not a model")
    with pytest.raises(native.Error, match="not a FaceSketch model file"):
        native.load_statistical_model(str(bad))
    assert issubclass(native.Error, RuntimeError)
    with pytest.raises(FileNotFoundError, match="no such image"):
        images.read_image(str(tmp_path / "missing.png"))


def test_the_blender_module_links_no_image_library(native):
    """facesketch._core (what Blender loads) needs only glibc, libstdc++, libm and libgcc_s."""
    import subprocess

    out = subprocess.run(["ldd", native.__file__], capture_output=True, text=True, check=True).stdout
    libs = {line.split()[0] for line in out.splitlines() if "=>" in line or line.strip().startswith("/")}
    allowed = ("linux-vdso", "libstdc++", "libm.", "libgcc_s", "libc.", "ld-linux", "/lib64/ld-linux")
    assert all(any(a in lib for a in allowed) for lib in libs), sorted(libs)


def test_polar_decomposition_properties(native):
    rng = np.random.default_rng(1)
    for _ in range(20):
        a = rng.normal(size=(3, 3))
        if np.linalg.det(a) < 0:
            a[:, 0] *= -1
        r, s = native.polar_decomposition(a)
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(r), 1.0)
        assert np.allclose(s, s.T) and np.linalg.eigvalsh(s).min() > 0
        assert np.allclose(r @ s, a, atol=1e-12)


def test_image_round_trip(native, tmp_path):
    img = np.random.default_rng(2).uniform(size=(8, 6, 3)).astype(np.float32)
    p = tmp_path / "x.png"
    images.write_image(img, str(p))
    back = images.read_image(str(p))
    assert back.shape == (8, 6, 3)
    assert np.abs(back - img).max() <= 1.0 / 255 + 1e-6


def test_gmm_history_never_decreases(native):
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.normal(c, 0.03, size=(40, 3)) for c in (0.2, 0.5, 0.8)])
    mix, hist, iters, converged = native.fit_gaussian_mixture(x, num_components=10, tolerance=0.0,
                                                              max_iterations=60)
    assert len(hist) >= 2 and np.all(np.diff(hist) >= -1e-9)
    assert np.isclose(mix.weights.sum(), 1.0)
