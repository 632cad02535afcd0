"""Access to the compiled core, ``facesketch._core`` (and ``facesketch._imageio``).

``_core`` sits inside the ``facesketch`` package: in the installed wheel, in the Blender
extension (which installs that wheel) and in a source build (``build/python/facesketch``, a
mirror of the source package that CMake fills). Nothing here edits ``sys.path``.
"""

from __future__ import annotations

import importlib
import sys

_module = None


class NativeModuleMissing(ImportError):
    """The compiled module is missing or cannot be loaded (wrong Python, not built)."""


def _abi() -> str:
    return f"cp{sys.version_info[0]}{sys.version_info[1]}"


def load():
    """Import and return ``facesketch._core`` (cached). Raises NativeModuleMissing naming the
    Python version and the package folder when it is not there or does not load."""
    global _module
    if _module is not None:
        return _module
    pkg = importlib.import_module("facesketch")
    try:
        _module = importlib.import_module("facesketch._core")
    except ImportError as exc:
        where = ", ".join(getattr(pkg, "__path__", []))
        raise NativeModuleMissing(
            f"the FaceSketch native module facesketch._core for Python {sys.version_info[0]}."
            f"{sys.version_info[1]} ({_abi()}) is not in {where}: install the facesketch wheel "
            f"for this Python, or build it with ./setup.sh ({exc})") from exc
    return _module


def load_imageio():
    """``facesketch._imageio`` (OpenImageIO), or None where it is not built (wheels, Blender)."""
    try:
        return importlib.import_module("facesketch._imageio")
    except ImportError:
        return None
