"""The landmark file of INTERFACE.md: reading, validating and writing (bpy-free).

```
{"format": "facesketch.landmarks", "version": 1,
 "image":  {"width": 1024, "height": 1024, "path": "sketch.png"},
 "camera": {"model": "perspective", "focal_length_px": 2800.0, "principal_point": [512, 512]},
 "points": [[x, y], [x, y], null, ...]}
```
Points are pixels from the image's top-left corner, x right, y down; ``null`` = not placed.
Without ``camera`` the paper's assumption holds: perspective, centre of projection at the image
centre, focal length ``DEFAULT_FOCAL_FACTOR`` x the larger image side (d = 22 mm over an 8 mm
field of view, see README).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import safeio as _safeio

FORMAT = "facesketch.landmarks"
VERSION = 1
NUM_LANDMARKS = 83
#: Default focal length in units of the larger image side: d = 22 mm over an 8 mm field.
DEFAULT_FOCAL_FACTOR = 22.0 / 8.0
PROJECTIONS = ("perspective", "parallel")
#: Largest image side accepted (matches the native image reader).
MAX_IMAGE_SIDE = 16384
#: Plausible focal lengths, in units of the larger image side (fisheye .. extreme telephoto).
MIN_FOCAL_FACTOR = 0.05
MAX_FOCAL_FACTOR = 1000.0
#: Points may lie this fraction of the image size beyond its border (a face cut by the frame);
#: further out they are refused.
OUTSIDE_MARGIN = 0.25


@dataclass
class LandmarkFile:
    """A validated landmark file."""

    width: int
    height: int
    points: np.ndarray            # 83 by 2, NaN where not placed
    observed: np.ndarray          # 83 bools
    projection: str = "perspective"
    focal_length_px: float = 0.0
    principal_point: tuple[float, float] = (0.0, 0.0)
    camera_in_file: bool = False
    image_path: str | None = None  # as written in the file (relative to it)
    source: str | None = None
    extra: dict = field(default_factory=dict)

    @property
    def placed(self) -> int:
        return int(self.observed.sum())

    def resolved_image_path(self) -> Path | None:
        if not self.image_path:
            return None
        p = Path(self.image_path)
        if not p.is_absolute() and self.source:
            p = Path(self.source).parent / p
        return p

    def to_json(self) -> dict:
        doc = {"format": FORMAT, "version": VERSION,
               "image": {"width": int(self.width), "height": int(self.height)},
               "points": [None if not o else [round(float(x), 3), round(float(y), 3)]
                          for (x, y), o in zip(self.points, self.observed)]}
        if self.image_path:
            doc["image"]["path"] = self.image_path
        if self.camera_in_file:
            cam = {"model": self.projection}
            if self.projection == "perspective":
                cam["focal_length_px"] = float(self.focal_length_px)
            cam["principal_point"] = [float(self.principal_point[0]), float(self.principal_point[1])]
            doc["camera"] = cam
        return doc


def _num(v, what: str, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{where}: {what} must be a number, got {json.dumps(v)[:40]}")
    try:
        f = float(v)
    except OverflowError:
        raise ValueError(f"{where}: {what} is out of range ({str(v)[:20]}...)") from None
    if not math.isfinite(f):
        raise ValueError(f"{where}: {what} is not finite ({v})")
    return f


def check_format(doc, where: str, fmt: str, version: int, what: str) -> None:
    """A FaceSketch JSON document of ``fmt`` and ``version`` (``what`` names it in messages:
    "landmark file", "sketch set manifest"); ValueError otherwise."""
    if not isinstance(doc, dict):
        raise ValueError(f"{where}: not a FaceSketch {what} (expected a JSON object)")
    if doc.get("format") != fmt:
        raise ValueError(f"{where}: not a FaceSketch {what} (format is "
                         f"{json.dumps(doc.get('format'))}, expected \"{fmt}\")")
    if doc.get("version") != version:
        raise ValueError(f"{where}: unsupported {what} version {json.dumps(doc.get('version'))}"
                         f" (this FaceSketch reads version {version})")


def parse(doc, where: str = "<landmarks>") -> LandmarkFile:
    """Validate a parsed JSON document; raises ValueError naming ``where`` and the problem."""
    check_format(doc, where, FORMAT, VERSION, "landmark file")
    image = doc.get("image")
    if not isinstance(image, dict):
        raise ValueError(f"{where}: missing \"image\" object with width and height")
    size = []
    for key in ("width", "height"):
        v = image.get(key)
        if isinstance(v, int) and not isinstance(v, bool) and v > MAX_IMAGE_SIDE:
            raise ValueError(f"{where}: image {key} exceeds {MAX_IMAGE_SIDE} pixels")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)) \
                or float(v) != int(v) or int(v) <= 0:
            raise ValueError(f"{where}: image {key} must be a positive integer, got {json.dumps(v)}")
        if int(v) > MAX_IMAGE_SIDE:
            raise ValueError(f"{where}: image {key} {int(v)} exceeds {MAX_IMAGE_SIDE} pixels")
        size.append(int(v))
    width, height = size
    path = image.get("path")
    if path is not None and not isinstance(path, str):
        raise ValueError(f"{where}: image path must be a string")
    pts = doc.get("points")
    if not isinstance(pts, list):
        raise ValueError(f"{where}: missing \"points\" list")
    if len(pts) != NUM_LANDMARKS:
        raise ValueError(f"{where}: expected {NUM_LANDMARKS} points, got {len(pts)}")
    points = np.full((NUM_LANDMARKS, 2), np.nan)
    observed = np.zeros(NUM_LANDMARKS, bool)
    for i, p in enumerate(pts):
        if p is None:
            continue
        if not isinstance(p, (list, tuple)) or len(p) != 2:
            raise ValueError(f"{where}: point {i} must be [x, y] or null, got {json.dumps(p)[:40]}")
        points[i] = [_num(p[0], f"point {i} x", where), _num(p[1], f"point {i} y", where)]
        mx, my = OUTSIDE_MARGIN * width, OUTSIDE_MARGIN * height
        if not (-mx <= points[i][0] <= width + mx and -my <= points[i][1] <= height + my):
            raise ValueError(f"{where}: point {i} ({points[i][0]:g}, {points[i][1]:g}) lies outside "
                             f"the {width}x{height} image (points are pixels from the top-left "
                             f"corner, y down)")
        observed[i] = True
    lf = LandmarkFile(width=width, height=height, points=points, observed=observed,
                      image_path=path, source=None)
    cam = doc.get("camera")
    lf.principal_point = (width / 2.0, height / 2.0)
    lf.focal_length_px = DEFAULT_FOCAL_FACTOR * max(width, height)
    if cam is not None:
        if not isinstance(cam, dict):
            raise ValueError(f"{where}: camera must be an object")
        model = cam.get("model", "perspective")
        if model not in PROJECTIONS:
            raise ValueError(f"{where}: unknown camera model {json.dumps(model)} "
                             f"(expected perspective or parallel)")
        lf.projection = model
        lf.camera_in_file = True
        if model == "perspective":
            if "focal_length_px" in cam:
                f = _num(cam["focal_length_px"], "camera focal_length_px", where)
                if f <= 0:
                    raise ValueError(f"{where}: camera focal_length_px must be > 0, got {f}")
                side = max(width, height)
                if not MIN_FOCAL_FACTOR * side <= f <= MAX_FOCAL_FACTOR * side:
                    raise ValueError(f"{where}: camera focal_length_px {f:g} is not plausible for a "
                                     f"{width}x{height} image (expected {MIN_FOCAL_FACTOR:g}..."
                                     f"{MAX_FOCAL_FACTOR:g} x {side})")
                lf.focal_length_px = f
        if "principal_point" in cam:
            pp = cam["principal_point"]
            if not isinstance(pp, (list, tuple)) or len(pp) != 2:
                raise ValueError(f"{where}: camera principal_point must be [x, y]")
            lf.principal_point = (_num(pp[0], "principal_point x", where),
                                  _num(pp[1], "principal_point y", where))
    check_geometry(lf, where)
    return lf


def check_geometry(lf: LandmarkFile, where: str) -> None:
    """At least 3 placed landmarks that are neither coincident nor collinear."""
    p = lf.points[lf.observed]
    if len(p) < 3:
        raise ValueError(f"{where}: only {len(p)} landmarks placed; at least 3 are needed")
    c = p - p.mean(axis=0)
    ev = np.linalg.eigvalsh(c.T @ c / len(p))
    if math.sqrt(max(ev[1], 0.0)) < 1e-6:
        raise ValueError(f"{where}: all placed landmarks are at the same point")
    if math.sqrt(max(ev[0], 0.0)) < 1e-3 * math.sqrt(ev[1]):
        raise ValueError(f"{where}: the placed landmarks are collinear")


#: A landmark file is a few kilobytes; anything much larger is refused before it is parsed.
MAX_FILE_BYTES = 4 * 1024 * 1024


def read(path: os.PathLike | str) -> LandmarkFile:
    """Read and validate a landmark file."""
    path = _safeio.check_input_file(path, "landmark file", MAX_FILE_BYTES)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a FaceSketch landmark file (not UTF-8 text)") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    except RecursionError:
        raise ValueError(f"{path}: not a FaceSketch landmark file (JSON nested too deeply)") from None
    except ValueError as exc:  # e.g. an integer of thousands of digits
        raise ValueError(f"{path}: not a FaceSketch landmark file ({exc})") from None
    lf = parse(doc, str(path))
    lf.source = str(path)
    return lf


def dumps(doc: dict) -> str:
    """A landmark document as JSON text with one point per line (readable, diff-friendly)."""
    head = {k: v for k, v in doc.items() if k != "points"}
    text = json.dumps(head, indent=1)[:-2]
    pts = ",\n  ".join(json.dumps(p) for p in doc["points"])
    return f'{text},\n "points": [\n  {pts}\n ]\n}}\n'


def write_text_file(path: os.PathLike | str, text: str, inputs=()) -> None:
    """Write a text file atomically (safeio.write_text: a unique temporary beside it, then
    renamed; missing folders created). A symbolic link is followed (its target is written; a
    dangling one into a missing folder is refused) and a device or pipe such as /dev/null is
    written directly: neither is ever replaced by a file. An output that is one of ``inputs``
    is refused."""
    from . import safeio

    safeio.write_text(path, text, inputs=inputs)


def write(lf: LandmarkFile, path: os.PathLike | str) -> None:
    """Write atomically (see write_text_file)."""
    write_text_file(path, json.dumps(lf.to_json(), indent=1) + "\n")
