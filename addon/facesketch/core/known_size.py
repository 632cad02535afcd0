"""A known measurement of the face fixes its size (issue 14), bpy-free.

Under perspective projection size and distance are exactly ambiguous: scaling the 3D landmarks
and the camera centre C together about any point leaves every projection unchanged (paper
section 5's estimate takes its size from the landmark prior). A measurement the user knows
picks the factor k; the landmarks are scaled about their centroid m, ``X' = m + k (X - m)``, so
the face stays where it was in the model frame (the surface methods that are not translation
invariant, e.g. ``linear``, need that), and the camera centre with them, ``C' = m + k (C - m)``:

* ``ipd_mm``: the interpupillary distance, measured between the centroids of the eight
  ``eye_left_*`` and the eight ``eye_right_*`` landmarks (the eye contour's centre is the pupil
  for a face looking ahead);
* ``face_width_mm``: the distance between ``outline_0`` and ``outline_14``, the outline's upper
  ends at eye level (the face's width at the temples, about 136 mm on the mean face).

With both, their scales are averaged (geometric mean). Under parallel projection there is no
camera centre; the parallel scale (px per mm) becomes scale / k.
"""

from __future__ import annotations

import math

import numpy as np

#: The landmarks of each measurement (names from data/landmarks83.json).
EYE_LEFT = tuple(f"eye_left_{i}" for i in range(8))
EYE_RIGHT = tuple(f"eye_right_{i}" for i in range(8))
FACE_WIDTH_PAIR = ("outline_0", "outline_14")


def ipd(landmarks: np.ndarray, names: list[str]) -> float:
    """Interpupillary distance (mm) of 83 by 3 landmarks (mm)."""
    idx = {n: i for i, n in enumerate(names)}
    left = landmarks[[idx[n] for n in EYE_LEFT]].mean(axis=0)
    right = landmarks[[idx[n] for n in EYE_RIGHT]].mean(axis=0)
    return float(np.linalg.norm(left - right))


def face_width(landmarks: np.ndarray, names: list[str]) -> float:
    """Face width (mm): outline_0 to outline_14 of 83 by 3 landmarks (mm)."""
    a, b = (names.index(n) for n in FACE_WIDTH_PAIR)
    return float(np.linalg.norm(landmarks[a] - landmarks[b]))


def scale_for(landmarks: np.ndarray, names: list[str], ipd_mm: float | None = None,
              face_width_mm: float | None = None) -> float | None:
    """The factor k that gives the landmarks the known measurement(s); None when none is known."""
    ks = []
    if ipd_mm is not None:
        ks.append(float(ipd_mm) / ipd(landmarks, names))
    if face_width_mm is not None:
        ks.append(float(face_width_mm) / face_width(landmarks, names))
    if not ks:
        return None
    return float(math.exp(np.mean(np.log(ks))))


def check_size(option, value, setting: str | None = None) -> float:
    """``value`` (mm) if within the option's limits (options.IPD_MM / FACE_WIDTH_MM), else
    ValueError naming the setting (``setting``, default the option's label and its --flag), the
    value and the range: "interpupillary distance (--ipd-mm) 30 mm is outside 40..90 mm"."""
    lo, hi = option.limits
    what = setting or f"{option.label.lower()} (--{option.name})"
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number of mm ({lo:g}..{hi:g}), got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(v) or not lo <= v <= hi:
        raise ValueError(f"{what} {v:g} mm is outside {lo:g}..{hi:g} mm")
    return v


def apply(landmarks: np.ndarray, names: list[str], ipd_mm: float | None = None,
          face_width_mm: float | None = None) -> tuple[np.ndarray, float, np.ndarray, dict | None]:
    """The landmarks (83 by 3 mm) scaled to the known measurement(s) about their centroid, the
    factor k, the centroid m (3, mm) and the report's ``known_size`` entry (None when nothing is
    known: the landmarks unchanged, k = 1). Map the camera centre with ``m + k (C - m)``."""
    m = landmarks.mean(axis=0)
    k = scale_for(landmarks, names, ipd_mm, face_width_mm)
    if k is None:
        return landmarks, 1.0, m, None
    out = m + k * (landmarks - m)
    info = {"scale": round(k, 6)}
    if ipd_mm is not None:
        info["ipd_mm"] = float(ipd_mm)
    if face_width_mm is not None:
        info["face_width_mm"] = float(face_width_mm)
    return out, k, m, info


# ---------------------------------------------------------------- the calibrated size prior
#: The version of the bundle manifest's ``size_calibration`` entry (building/size_calibration.py
#: fits it at model build; issue 14 item 3).
CALIBRATION_VERSION = 1
#: The physically sane range of each calibration field (inclusive, except that the two scales
#: must be > 0: _POSITIVE). ``factor``: the size correction (a prior more than
#: 2x off is a broken model); ``log_std``: the spread of log(true / estimated size) (1 is a factor
#: e, faces vary by a few per cent); the uncertainty's scales (uncertainty.py) widen a
#: covariance (100x would mean the model is useless). Anything outside is a corrupt or crafted
#: manifest: it would overflow (``scale ** 2``) or write NaN into report.json.
CALIBRATION_BOUNDS = {"factor": (0.5, 2.0), "log_std": (0.0, 1.0),
                      "posterior_scale": (0.0, 100.0), "surface_scale": (0.0, 100.0)}
#: The fields that must be > their lower bound (not >=): a zero scale is no covariance.
_POSITIVE = ("posterior_scale", "surface_scale")


def check_calibration(entry, where: str = "size_calibration") -> dict | None:
    """A manifest's ``size_calibration`` entry validated (None when absent). Raises ValueError
    naming ``where`` and the field when it is malformed: not a dict, a version other than the
    integer CALIBRATION_VERSION, or a field that is not a finite number within
    CALIBRATION_BOUNDS (``posterior_scale`` and ``surface_scale`` may be absent: 1)."""
    if entry is None:
        return None
    version = entry.get("version") if isinstance(entry, dict) else entry
    if (not isinstance(entry, dict) or type(version) is not int
            or version != CALIBRATION_VERSION):
        raise ValueError(f"{where}: expected version {CALIBRATION_VERSION} (an integer), "
                         f"got {version!r}")
    for key, (lo, hi) in CALIBRATION_BOUNDS.items():
        optional = key in ("posterior_scale", "surface_scale")
        v = entry.get(key, 1.0) if optional else entry.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"{where}: {key} must be a finite number, got {v!r}")
        low_ok = v > lo if key in _POSITIVE else v >= lo
        if not (low_ok and v <= hi):
            rel = ">" if key in _POSITIVE else ">="
            raise ValueError(f"{where}: {key} = {v!r} is outside the sane range "
                             f"({rel} {lo:g} and <= {hi:g})")
    return entry


def calibrate(landmarks: np.ndarray, calibration: dict | None) -> tuple[np.ndarray, float, np.ndarray, dict]:
    """Without a known size: the landmarks (83 by 3 mm) scaled about their centroid m by the
    bundle's calibration factor c (``size_calibration``; 1 when the bundle has none), c, m and
    the report's ``size_prior`` entry. Map the camera centre with ``m + c (C - m)``."""
    m = landmarks.mean(axis=0)
    if calibration is None:
        return landmarks, 1.0, m, prior_entry(None)
    c = float(calibration["factor"])
    return m + c * (landmarks - m), c, m, prior_entry(calibration)


#: Why a parallel projection gets no calibrated size (sized_landmarks3d; issue 14 item 3).
PARALLEL_NOTE = ("the size calibration was fitted for a perspective camera; under parallel "
                 "projection the prior's size is used uncorrected")


def prior_entry(calibration: dict | None, projection: str = "perspective") -> dict:
    """The report's ``size_prior`` entry for a bundle's calibration (None: none) and projection
    (the factor is not applied under parallel projection: PARALLEL_NOTE)."""
    if calibration is None:
        return {"calibrated": False,
                "note": "the model bundle has no size calibration (format version < 3): the "
                        "prior's size, uncorrected; rebuild the model for it"}
    if projection == "parallel":
        return {"calibrated": False, "note": PARALLEL_NOTE}
    return {"calibrated": True, "factor": float(calibration["factor"]),
            "log_std": float(calibration["log_std"])}
