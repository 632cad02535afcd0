"""FaceSketch for Blender: a textured 3D face from a single 2D face sketch (Sucontphunt & Neumann).

This package is the Blender glue only (properties, preferences, operators, panels, handlers).
The logic is the ``facesketch`` runtime library, which Blender installs from the wheels the
extension carries (one per Python ABI); the model bundle ships in ``model/``. When the runtime
cannot load (no wheel for this Blender's Python, a broken install), the extension still
registers: its preferences and its sidebar tab say what is wrong instead of failing Blender's
start-up or other add-ons (``fallback``).
"""

_MODULES = ("properties", "preferences", "operators", "cs_face_wrap", "panels", "handlers")
_registered: list = []


def _runtime_problem() -> str | None:
    """None when the facesketch runtime and its compiled core import, else why not."""
    import sys

    try:
        from facesketch.core import native
    except ImportError as exc:
        from . import fallback

        return fallback.missing_runtime_message(exc)
    try:
        native.load()
    except ImportError as exc:
        return str(exc)
    except Exception as exc:  # noqa: BLE001 - any failure to load must not break Blender
        return f"the FaceSketch runtime failed to load on Python {sys.version.split()[0]}: {exc}"
    return None


def register():
    import importlib

    problem = _runtime_problem()
    if problem is None:
        mods = [importlib.import_module(f"{__name__}.{m}") for m in _MODULES]
    else:
        from . import fallback

        fallback.PROBLEM = problem
        print(f"FaceSketch: {problem}")
        mods = [fallback]
    for m in mods:
        m.register()
        _registered.append(m)


def unregister():
    while _registered:
        _registered.pop().unregister()
