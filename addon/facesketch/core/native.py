"""Access to the compiled core (``_facesketch``), wherever it was built or installed.

Inside the installable add-on the module sits in the package directory; in a checkout it is in
``build/python`` (or ``$FACESKETCH_NATIVE_DIR``).
"""

from __future__ import annotations

import importlib
import os
import sys

from .paths import PACKAGE_DIR, REPO_DIR

_module = None


class NativeModuleMissing(ImportError):
    """The compiled module is not built."""


def load():
    """Import and return the compiled module (cached)."""
    global _module
    if _module is not None:
        return _module
    candidates = [os.environ.get("FACESKETCH_NATIVE_DIR"), str(PACKAGE_DIR),
                  str(REPO_DIR / "build" / "python")]
    for c in candidates:
        if c and os.path.isdir(c) and c not in sys.path:
            sys.path.append(c)
    try:
        _module = importlib.import_module("_facesketch")
    except ImportError as exc:
        raise NativeModuleMissing(
            "the FaceSketch native module (_facesketch) is not built: run ./setup.sh "
            f"(looked in {', '.join(c for c in candidates if c)}): {exc}") from exc
    return _module
