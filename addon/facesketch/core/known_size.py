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
