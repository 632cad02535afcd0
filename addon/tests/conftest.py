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


@pytest.fixture(scope="session")
def model(native, model_dir):
    return native.load_statistical_model(str(model_dir / "model.fsm"))
