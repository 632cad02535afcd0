"""The face's per-vertex uncertainty (issue 14 item 5) as mesh attributes: ``uncertainty_mm``
(a float per vertex, mm) and the colour attribute "FaceSketch Uncertainty" (a blue -> red heat
map, red at the face's largest std). Computed on a full Reconstruct only, never on a live
re-solve (core/uncertainty.py, a few ms): a live re-solve changes the shape, so it removes both
attributes and sets ``obj["facesketch_uncertainty_stale"]`` (:func:`mark_stale`) rather than
leave a map of the old shape looking current; the next Reconstruct puts them back."""

import numpy as np

from facesketch.core import native as _native
from facesketch.core import uncertainty as _uncertainty

FLOAT_ATTRIBUTE = "uncertainty_mm"
#: The object's custom properties: the mean std (mm) and "the attributes are gone: the shape
#: changed since" (True after a live re-solve, False after a Reconstruct).
MEAN_PROPERTY = "facesketch_uncertainty_mean_mm"
STALE_PROPERTY = "facesketch_uncertainty_stale"

#: Why the last set_uncertainty computed nothing (None when it did); the Reconstruct operator
#: reports it as a warning (take_warning).
_last_warning = None


def take_warning():
    """The last set_uncertainty's problem (then forgotten), or None."""
    global _last_warning
    w, _last_warning = _last_warning, None
    return w


def _errors() -> tuple:
    """What computing the uncertainty may raise on a bad model or a degenerate solve: bad input,
    the native core's error (e.g. "the posterior precision is not positive definite"),
    numpy's LinAlgError (a singular surface map) and arithmetic overflow."""
    errs = (ValueError, np.linalg.LinAlgError, ArithmeticError)
    try:
        return errs + (_native.load().Error,)
    except ImportError:
        return errs


def _remove(obj) -> None:
    mesh = obj.data
    fa = mesh.attributes.get(FLOAT_ATTRIBUTE)
    if fa is not None:
        mesh.attributes.remove(fa)
    ca = mesh.color_attributes.get(_uncertainty.ATTRIBUTE)
    if ca is not None:
        mesh.color_attributes.remove(ca)
    if MEAN_PROPERTY in obj:
        del obj[MEAN_PROPERTY]


def mark_stale(obj) -> None:
    """A live re-solve moved the face: drop the attributes of the old shape (cheap when they are
    already gone: two lookups) and flag it."""
    mesh = obj.data
    if (mesh.attributes.get(FLOAT_ATTRIBUTE) is not None
            or mesh.color_attributes.get(_uncertainty.ATTRIBUTE) is not None):
        _remove(obj)
        mesh.update()
    if obj.get(STALE_PROPERTY) is not True and (STALE_PROPERTY in obj or MEAN_PROPERTY in obj):
        obj[STALE_PROPERTY] = True


def set_uncertainty(obj, rec, request, solve) -> float | None:
    """Compute the uncertainty of the solved face and store it on ``obj``'s mesh; returns the
    mean std (mm), or None when it cannot be computed (the old attributes are removed and the
    reason is kept for take_warning; nothing is raised)."""
    global _last_warning
    _last_warning = None
    try:
        unc = _uncertainty.for_geometry(rec, solve)
    except _errors() as exc:
        _remove(obj)
        obj[STALE_PROPERTY] = True
        _last_warning = f"the face's uncertainty could not be computed: {exc}"
        print(f"FaceSketch: {_last_warning}")
        return None
    mesh = obj.data
    std = unc.vertex_std_mm
    if len(mesh.vertices) != len(std):
        _remove(obj)
        obj[STALE_PROPERTY] = True
        _last_warning = (f"the face's uncertainty has {len(std)} values for "
                         f"{len(mesh.vertices)} vertices: not shown")
        return None
    fa = mesh.attributes.get(FLOAT_ATTRIBUTE)
    if fa is not None and (fa.domain != 'POINT' or fa.data_type != 'FLOAT'):
        mesh.attributes.remove(fa)
        fa = None
    if fa is None:
        fa = mesh.attributes.new(FLOAT_ATTRIBUTE, 'FLOAT', 'POINT')
    fa.data.foreach_set("value", std.astype("float32"))
    ca = mesh.color_attributes.get(_uncertainty.ATTRIBUTE)
    if ca is not None and (ca.domain != 'POINT' or ca.data_type != 'FLOAT_COLOR'):
        mesh.color_attributes.remove(ca)
        ca = None
    if ca is None:
        ca = mesh.color_attributes.new(_uncertainty.ATTRIBUTE, 'FLOAT_COLOR', 'POINT')
    ca.data.foreach_set("color", _uncertainty.heat_colors(std).astype("float32").ravel())
    obj[MEAN_PROPERTY] = float(std.mean())
    obj[STALE_PROPERTY] = False
    mesh.update()
    return float(std.mean())
