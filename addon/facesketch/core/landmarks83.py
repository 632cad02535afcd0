"""The 83 facial landmarks (BU-3DFE layout) on the face template.

bpy-free, numpy only. ``build_landmarks83`` picks one template vertex per landmark from the open
data (deterministic); ``data/landmarks83.json`` (INTERFACE.md) is its committed output.

Layout, per region (left = the subject's left = +X; right-side points are the exact mirror
images, through ``Template.mirror``, of the left-side points):

- ``eye_left``/``eye_right`` 8: along the lid contour, 0 = outer corner, 1..3 upper lid,
  4 = inner corner, 5..7 lower lid (back toward the outer corner). The mpfb2 Rigify ``lid.T``/
  ``lid.B`` bone chains (exactly 8 vertices per eye).
- ``brow_left``/``brow_right`` 10: around the brow, 0..4 upper edge outer -> inner, 5..9 lower
  edge inner -> outer. Upper edge: the Rigify ``brow.T`` chain; lower edge: the ``brow.B``
  chain (the part of it above the eye), with the inner end and one mid point per edge
  interpolated between rig points.
- ``nose`` 12: 0 right upper bridge side, 1 right lower bridge side, 2 right alar top, 3 right
  alar wing (most lateral), 4 right nostril base (subalare), 5 subnasale (midline), 6..10 the
  left counterparts of 4..0 (nostril base up to the upper bridge side), 11 nose tip (midline).
- ``mouth`` 20: 0..11 outer lip contour (vermilion border), 0 right corner, 1..5 upper lip from
  right to left (3 = midline top, 2/4 = the Cupid's-bow peaks), 6 left corner, 7..11 lower lip
  from left to right (9 = midline bottom); then 12..19 the inner lip contour (the mouth opening
  of the base mesh), 12 right inner corner, 13..15 upper (14 midline), 16 left inner corner,
  17..19 lower (18 midline).
- ``outline`` 15: the face contour as seen from the front, 0 at the right temple (eye height)
  down the right cheek and jaw, 7 = chin (midline), up the left side to 14 at the left temple.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

REGIONS = [("eye_left", 8), ("eye_right", 8), ("brow_left", 10), ("brow_right", 10),
           ("nose", 12), ("mouth", 20), ("outline", 15)]

N_LANDMARKS = sum(n for _, n in REGIONS)  # 83


def save_landmarks83_json(entries: list[dict], path: os.PathLike) -> None:
    """Write ``data/landmarks83.json`` (INTERFACE.md), one landmark per line."""
    _validate(entries, path)
    lines = [json.dumps({"name": e["name"], "region": e["region"],
                         "template_vertex": int(e["template_vertex"]),
                         "hm08_vertex": int(e["hm08_vertex"])}) for e in entries]
    text = '{"version": 1,\n "landmarks": [\n  ' + ",\n  ".join(lines) + "\n ]}\n"
    Path(path).write_text(text)


def load_landmarks83_json(path: os.PathLike) -> list[dict]:
    """Read and validate ``data/landmarks83.json``; ValueError naming the path otherwise."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: cannot read landmarks file: {exc}") from None
    if not isinstance(doc, dict) or doc.get("version") != 1:
        ver = doc.get("version") if isinstance(doc, dict) else None
        raise ValueError(f"{path}: unsupported landmarks83 version {ver!r}")
    entries = doc.get("landmarks")
    _validate(entries, path)
    return entries


def _validate(entries, path) -> None:
    if not isinstance(entries, list) or len(entries) != N_LANDMARKS:
        n = len(entries) if isinstance(entries, list) else None
        raise ValueError(f"{path}: expected {N_LANDMARKS} landmarks, found {n}")
    i = 0
    for region, n in REGIONS:
        for j in range(n):
            e = entries[i]
            if not isinstance(e, dict) or e.get("region") != region:
                got = e.get("region") if isinstance(e, dict) else e
                raise ValueError(f"{path}: landmark {i} should be in region {region!r}, "
                                 f"found {got!r} (region counts must be "
                                 + ", ".join(f"{r} {c}" for r, c in REGIONS) + ")")
            for key in ("template_vertex", "hm08_vertex"):
                if not isinstance(e.get(key), int) or e[key] < 0:
                    raise ValueError(f"{path}: landmark {i} has no valid {key!r}")
            if not isinstance(e.get("name"), str):
                raise ValueError(f"{path}: landmark {i} has no name")
            i += 1
    names = [e["name"] for e in entries]
    if len(set(names)) != len(names):
        raise ValueError(f"{path}: landmark names are not unique")


def mirror_permutation(entries: list[dict]) -> np.ndarray:
    """p such that landmark p[i] is the mirror image of landmark i (layout of this module)."""
    starts, s = {}, 0
    for region, n in REGIONS:
        starts[region] = s
        s += n
    p = np.arange(N_LANDMARKS)
    for a, b in (("eye_left", "eye_right"), ("brow_left", "brow_right")):
        n = dict(REGIONS)[a]
        for j in range(n):
            p[starts[a] + j] = starts[b] + j
            p[starts[b] + j] = starts[a] + j
    # nose: 0..4 <-> 10..6, 5 and 11 on the midline
    local = {"nose": [10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0, 11],
             # outer lip: 0 <-> 6, 1 <-> 5, 2 <-> 4, 3 self, 7 <-> 11, 8 <-> 10, 9 self;
             # inner lip: 12 <-> 16, 13 <-> 15, 14 self, 17 <-> 19, 18 self
             "mouth": [6, 5, 4, 3, 2, 1, 0, 11, 10, 9, 8, 7,
                       16, 15, 14, 13, 12, 19, 18, 17],
             "outline": [14 - j for j in range(15)]}
    for region, perm in local.items():
        for j, q in enumerate(perm):
            p[starts[region] + j] = starts[region] + q
    if len(entries) != N_LANDMARKS:
        raise ValueError(f"expected {N_LANDMARKS} landmarks, got {len(entries)}")
    return p
