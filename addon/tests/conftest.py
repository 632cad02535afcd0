"""Shared fixtures: the add-on package on sys.path, the native module, data and model dirs."""

import os
import sys
from pathlib import Path

import pytest

ADDON = Path(__file__).resolve().parent.parent
REPO = ADDON.parent
# The built package (build/python/facesketch: the sources plus the compiled modules), as CMake
# sets PYTHONPATH for CTest; running pytest by hand from the checkout finds it too.
BUILT = Path(os.environ.get("FACESKETCH_BUILD_DIR", REPO / "build")) / "python"
if str(BUILT) not in sys.path:
    sys.path.insert(0, str(BUILT))


def _require(what: str):
    """Missing prerequisites fail under CTest (FACESKETCH_REQUIRE_MODEL=1), skip otherwise."""
    if os.environ.get("FACESKETCH_REQUIRE_MODEL") == "1":
        pytest.fail(what)
    pytest.skip(what)


@pytest.fixture(scope="session")
def native():
    from facesketch.core import native as _native

    try:
        return _native.load()
    except _native.NativeModuleMissing as exc:
        _require(str(exc))


@pytest.fixture(scope="session")
def data_dir():
    from facesketch.core.paths import data_dir as _dd

    d = _dd()
    if not (d / "makehuman" / "base.obj").is_file():
        _require(f"open data not found at {d}")
    return d


@pytest.fixture(scope="session")
def model_dir(native):
    from facesketch.core.paths import model_dir as _md

    d = _md()
    if not (d / "model.fsm").is_file() or not (d / "bundle" / "bundle.json").is_file():
        _require(f"model not built at {d} (run tools/facesketch build-model)")
    return d


@pytest.fixture(scope="module")
def rec(model_dir):
    """A Reconstructor of the built model, one per test module (a module may register options
    or cache state on it)."""
    from facesketch.core import reconstruct

    return reconstruct.Reconstructor(model_dir)


@pytest.fixture(scope="module")
def lm3(rec):
    """The 3D landmarks of the example sketch (data/example/sketch_landmarks.json), default
    settings (#83 by 3 mm)."""
    from facesketch.core import landmark_file, reconstruct

    return rec.reconstruct(landmark_file.read(REPO / "data" / "example" / "sketch_landmarks.json"),
                           reconstruct.Settings()).landmarks3d


@pytest.fixture(scope="module")
def detector(model_dir):
    """The landmark detector of the built model (core.detect.Detector)."""
    from facesketch.core import detect

    try:
        return detect.Detector(model_dir)
    except detect.DetectorMissing as exc:
        _require(str(exc))


@pytest.fixture(scope="module")
def hm(rec):
    """The head model of the built model (core.head.HeadModel)."""
    from facesketch.core import head

    return head.head_model(rec)


@pytest.fixture(scope="module")
def heldout_recon(rec, model_dir):
    """The 30 held-out faces reconstructed (MeshIK) from their true 3D landmarks (#V by 3 mm
    each)."""
    import json

    import numpy as np

    from facesketch.core import reconstruct as rc

    held = np.load(model_dir / "dataset" / "heldout_vertices.npy")
    subs = [s for s in json.loads((model_dir / "dataset" / "subjects.json").read_text())
            ["subjects"] if s["split"] == "heldout"]
    return [rec.surface(np.ascontiguousarray(v[rec.landmark_vertices]), "meshik",
                        rc.Settings(gender=s["gender"], ethnicity=s["ethnicity"]))[0]
            for v, s in zip(held, subs)]


@pytest.fixture(scope="session")
def model(native, model_dir):
    return native.load_statistical_model(str(model_dir / "model.fsm"))
