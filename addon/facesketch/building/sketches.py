"""Sketch sets: the dataset faces rendered by Blender as pen line drawings with their 83
ground-truth landmarks, for training and evaluating the landmark detector (bpy-free).

``render_sketch_set(model_dir, split, out_dir)`` writes each subject of the ``split``
(``dataset/<split>_vertices.npy``) to an OBJ, samples ``variants`` drawing styles per subject,
renders them all with ``tools/blender/render_sketches.py`` (Blender in the background, split over
``jobs`` parallel processes) and writes ``out_dir/manifest.json``. Every image is an 8-bit
grayscale PNG with a landmark file beside it (INTERFACE.md format: image size and basename, the
perspective camera that drew it, 83 points in pixels, origin top-left, y down).

**Styles.** Each render's style is drawn from ``np.random.default_rng(SeedSequence([seed,
STYLE_CODE[style], subject, variant]))``, so a render does not depend on how many others are
drawn. Intervals are sampled uniformly; where a parameter has two intervals, each is chosen with
probability 1/2. ``line_px`` and ``smooth_px`` are given for a 1024-pixel image and scaled by
size / 1024 (the drawing keeps its look at every size; the style records both the nominal
``*_1024`` and the actual pixel values).

=================  =========================  ===========================================
parameter          ``train``                  ``heldout`` ("styles not used in training")
=================  =========================  ===========================================
size (px, square)  {512, 768, 1024}           {640, 1280}
distance_mm        450 .. 1000                450 .. 1000
field_fraction     0.50 .. 0.80               0.50 .. 0.80
yaw_deg            -5 .. 5                    -5 .. 5
pitch_deg          -5 .. 5                    -5 .. 5
roll_deg           -3 .. 3                    -3 .. 3
line_px_1024       1.5 .. 3.0                 0.8 .. 1.2  or  3.3 .. 4.5  (*)
crease_deg         130 .. 150                 120 .. 128  or  152 .. 160
smooth_px_1024     4 .. 10                    0 .. 2  or  12 .. 16
=================  =========================  ===========================================

The ``creases`` sampler (issue 15's renderer-made style-shifted held-out set) draws sizes
{640, 1024}, field_fraction 0.35 .. 0.50, crease_deg 160 .. 166 (many more crease lines),
the train line width and smoothing, and no outer lip border (``"lip_border": false`` in its
styles); the other ranges are the train ones.

(*) 0.8 .. 1.2 only for 1280-pixel images; 640-pixel ones draw from 3.3 .. 4.5.

``focal_px = field_fraction * size * distance_mm / 200``: a 200 mm wide field at the model
origin spans ``field_fraction`` of the image width. The principal point is the image centre.
The face is rotated about the model origin by R = Rz(roll) Rx(pitch) Ry(yaw) (model frame,
right-handed: yaw about +Y turns the face toward its left, pitch about +X tips the forehead
toward the camera, roll about the viewing axis +Z turns it counter-clockwise in the image), and
the camera sits at (0, 0, distance_mm) looking along -Z (``project_points``). Every style draws
the lip border and the two brows as edge-marked feature strokes (``feature_loops``); a
sampler with ``lip_border`` below 1 (``creases``) leaves the lip border out of that share of its
renders (recorded as ``"lip_border"`` in the style). Training with the lip border in half of the
renders was measured (issue 15) and not kept: 4.5 → 3.6 % on ``creases`` but 3.3 → 4.2 % on
``broken`` and one failure at confidence 1.0.

**Manifest** (``out_dir/manifest.json``)::

    {"format": "facesketch.sketch_set", "version": 1, "split": "train", "style": "train",
     "seed": 0, "variants": 2, "key": "<sha256>", "count": 200,
     "landmark_vertices": [83 ids], "blender": "Blender 3.4.1", "processes": 2,
     "wall_s": 65.3, "render_s_mean": 0.54, "retried": 3, "warnings": [],
     "items": [{"subject": 0, "subject_id": "mh1_000", "variant": 0,
                "image": "mh1_000_v0.png", "landmarks": "mh1_000_v0.json",
                "style": {"style": "train", "size": 768, "distance_mm": ..., "field_fraction": ...,
                          "focal_px": ..., "yaw_deg": ..., "pitch_deg": ..., "roll_deg": ...,
                          "line_px_1024": ..., "line_px": ..., "crease_deg": ...,
                          "smooth_px_1024": ..., "smooth_px": ..., "sampling_px": ...},
                "render": {"seconds": 0.49, "sampling_px": 7.5, "retries": 0,
                           "stray_px": 0}}, ...]}

``image`` and ``landmarks`` are relative to ``out_dir`` (the landmark file's ``image.path`` is
the PNG's basename); ``subject`` indexes the split's vertex array and subjects.json's subjects
of that split. ``line_px`` is never below MIN_LINE_PX (1 px: one Cycles sample per pixel
breaks thinner lines into dashes), which is why the heldout thin interval is drawn only for
1280-pixel images. ``sampling_px`` is Freestyle's stroke resampling step (its default 10 px,
scaled by size / 1024). ``render`` is what the renderer did: a render whose Bezier smoothing
flung ink out of the face is drawn again with half the sampling step (``retries``;
``stray_px`` = ink left outside the face, listed in ``warnings`` when not 0). ``key`` hashes
everything that determines the renders: the planned items and styles, the vertices' and
triangles' bytes, the landmark vertices, the feature loops and the source of the renderer
scripts. A manifest with the same key whose files are all present is returned as is (nothing
is rendered). The checks after rendering: every PNG is 8-bit grayscale of its style's size,
every landmark file is valid, names its PNG, has its 83 points inside the image, and agrees
with ``project_points`` of the subject's vertices to PROJECTION_TOLERANCE_PX (0.5 px).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shutil
import struct
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..core import landmark_file as _lf
from . import model_folder as _folder
from ..core.paths import REPO_DIR, model_dir as _model_dir

FORMAT = "facesketch.sketch_set"
VERSION = 1
SPLITS = ("train", "heldout")
NUM_LANDMARKS = 83
#: Reference image side for the nominal line width and smoothing.
REFERENCE_SIZE = 1024
#: The field (mm at the model origin) whose share of the image width is ``field_fraction``.
FIELD_MM = 200.0
#: Thinnest line drawn (px): one Cycles sample per pixel breaks thinner lines into dashes.
MIN_LINE_PX = 1.0
#: Freestyle's stroke resampling step at 1024 px (its default), scaled with the image size.
SAMPLING_PX_1024 = 10.0
#: The Blender scripts that draw the sketches (their source is part of the cache key).
RENDERER_DIR = REPO_DIR / "tools" / "blender"
RENDERER = RENDERER_DIR / "render_sketches.py"
RENDERER_SOURCES = ("render_sketches.py", "fs_sketch.py", "fs_scene.py")
#: Blender and the numpy reference projection must agree to this many pixels.
PROJECTION_TOLERANCE_PX = 0.5
MANIFEST = "manifest.json"

Interval = tuple[float, float]


@dataclass(frozen=True)
class StyleRanges:
    """The ranges one style sampler draws from (see the module docstring)."""

    name: str
    sizes: tuple[int, ...]
    distance_mm: Interval
    field_fraction: Interval
    yaw_deg: Interval
    pitch_deg: Interval
    roll_deg: Interval
    line_px_1024: tuple[Interval, ...]
    crease_deg: tuple[Interval, ...]
    smooth_px_1024: tuple[Interval, ...]
    #: Images smaller than this draw from line_px_1024[1:] only (the first interval is too
    #: thin for them: below MIN_LINE_PX); None: no restriction.
    thin_line_min_size: int | None = None
    #: Probability that the outer lip border is drawn as an edge-marked stroke (the brows always
    #: are); below 1 each style draws it (after every other parameter) and records
    #: ``"lip_border"``.
    lip_border: float = 1.0

    def sample(self, rng: np.random.Generator) -> dict:
        """One style: every parameter render_sketches.py needs, plus the sampled nominals."""
        size = int(self.sizes[int(rng.integers(len(self.sizes)))])
        distance = _uniform(rng, self.distance_mm)
        fraction = _uniform(rng, self.field_fraction)
        yaw = _uniform(rng, self.yaw_deg)
        pitch = _uniform(rng, self.pitch_deg)
        roll = _uniform(rng, self.roll_deg)
        thin = self.thin_line_min_size is not None and size < self.thin_line_min_size
        line = _pick(rng, self.line_px_1024[1:] if thin else self.line_px_1024)
        crease = _pick(rng, self.crease_deg)
        smooth = _pick(rng, self.smooth_px_1024)
        scale = size / REFERENCE_SIZE
        return {"style": self.name, "size": size, "distance_mm": distance,
                "field_fraction": fraction,
                "focal_px": fraction * size * distance / FIELD_MM,
                "yaw_deg": yaw, "pitch_deg": pitch, "roll_deg": roll,
                "line_px_1024": line, "line_px": max(MIN_LINE_PX, line * scale),
                "crease_deg": crease,
                "smooth_px_1024": smooth, "smooth_px": smooth * scale,
                "sampling_px": SAMPLING_PX_1024 * scale,
                **({} if self.lip_border >= 1 else
                   {"lip_border": bool(self.lip_border > 0 and rng.random() < self.lip_border)})}


def _uniform(rng: np.random.Generator, iv: Interval) -> float:
    return float(rng.uniform(iv[0], iv[1]))


def _pick(rng: np.random.Generator, ivs: tuple[Interval, ...]) -> float:
    """Uniform in one of the intervals, each chosen with equal probability."""
    k = int(rng.integers(len(ivs))) if len(ivs) > 1 else 0
    return _uniform(rng, ivs[k])


TRAIN = StyleRanges(
    name="train", sizes=(512, 768, 1024), distance_mm=(450.0, 1000.0),
    field_fraction=(0.5, 0.8), yaw_deg=(-5.0, 5.0), pitch_deg=(-5.0, 5.0), roll_deg=(-3.0, 3.0),
    line_px_1024=((1.5, 3.0),), crease_deg=((130.0, 150.0),), smooth_px_1024=((4.0, 10.0),))

HELDOUT = StyleRanges(
    name="heldout", sizes=(640, 1280), distance_mm=(450.0, 1000.0),
    field_fraction=(0.5, 0.8), yaw_deg=(-5.0, 5.0), pitch_deg=(-5.0, 5.0), roll_deg=(-3.0, 3.0),
    line_px_1024=((0.8, 1.2), (3.3, 4.5)), crease_deg=((120.0, 128.0), (152.0, 160.0)),
    smooth_px_1024=((0.0, 2.0), (12.0, 16.0)), thin_line_min_size=1280)

#: A style-shifted held-out renderer style (issue 15, evaluation only): about 3 times the
#: crease lines (lid folds, nasolabial folds, lip creases: lines that carry no landmark), no outer
#: lip border, a wider framing (the face fills 35-50 % of the width).
CREASES = StyleRanges(
    name="creases", sizes=(640, 1024), distance_mm=(450.0, 1000.0),
    field_fraction=(0.35, 0.5), yaw_deg=(-5.0, 5.0), pitch_deg=(-5.0, 5.0), roll_deg=(-3.0, 3.0),
    line_px_1024=((1.5, 3.0),), crease_deg=((160.0, 166.0),), smooth_px_1024=((4.0, 10.0),),
    lip_border=0.0)

#: The style samplers.
STYLES: dict[str, StyleRanges] = {"train": TRAIN, "heldout": HELDOUT, "creases": CREASES}
#: Mixed into the seed so the samplers draw different streams for the same seed.
STYLE_CODE = {"train": 1, "heldout": 2, "creases": 3}


def style_rng(style: str, seed: int, subject: int, variant: int) -> np.random.Generator:
    """The generator of one render's style."""
    if style not in STYLES:
        raise ValueError(f"unknown sketch style {style!r} (expected one of {', '.join(STYLES)})")
    return np.random.default_rng(
        np.random.SeedSequence([int(seed), STYLE_CODE[style], int(subject), int(variant)]))


def sample_style(style: str, seed: int, subject: int, variant: int) -> dict:
    """The (deterministic) style of render ``variant`` of ``subject``."""
    rng = style_rng(style, seed, subject, variant)
    return STYLES[style].sample(rng)


# ---------------------------------------------------------------- geometry
def feature_loops(ids: Sequence[int], lip_border: bool = True) -> list[dict]:
    """Pen strokes along the lip border and the brows (landmarks83.json order), as drawn by
    tools/make_example.py: the outer lip ring closed (unless ``lip_border`` is False); each brow
    as two open strokes meeting at its outer end (upper edge inwards, lower edge outwards), its
    inner head left open."""
    ids = [int(i) for i in ids]
    brow_l, brow_r, mouth = ids[16:26], ids[26:36], ids[48:60]
    loops = [{"vertices": mouth, "closed": True}] if lip_border else []
    for b in (brow_l, brow_r):
        loops.append({"vertices": b[0:5], "closed": False})
        loops.append({"vertices": [b[0]] + b[9:4:-1], "closed": False})
    return loops


def model_rotation(yaw_deg: float, pitch_deg: float, roll_deg: float) -> np.ndarray:
    """R = Rz(roll) @ Rx(pitch) @ Ry(yaw) in the model frame (right-handed, about the origin)."""
    y, p, r = (math.radians(a) for a in (yaw_deg, pitch_deg, roll_deg))
    ry = np.array([[math.cos(y), 0.0, math.sin(y)], [0.0, 1.0, 0.0],
                   [-math.sin(y), 0.0, math.cos(y)]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(p), -math.sin(p)],
                   [0.0, math.sin(p), math.cos(p)]])
    rz = np.array([[math.cos(r), -math.sin(r), 0.0], [math.sin(r), math.cos(r), 0.0],
                   [0.0, 0.0, 1.0]])
    return rz @ rx @ ry


def project_points(vertices_mm: np.ndarray, style: dict) -> np.ndarray:
    """Pixel positions (origin top-left, y down) of model-frame points drawn with ``style``:
    rotated by model_rotation(), seen by a pinhole at (0, 0, distance_mm) looking along -Z with
    focal_px and the principal point at the image centre."""
    v = np.asarray(vertices_mm, np.float64) @ model_rotation(
        style["yaw_deg"], style["pitch_deg"], style["roll_deg"]).T
    c = style["size"] / 2.0
    depth = style["distance_mm"] - v[:, 2]
    f = style["focal_px"]
    return np.stack([c + f * v[:, 0] / depth, c - f * v[:, 1] / depth], axis=1)


# ---------------------------------------------------------------- planning
def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "subject"


def plan_items(subject_ids: Sequence[str], variants: int = 1, seed: int = 0,
               style: str = "train", subjects: Sequence[int] | None = None) -> list[dict]:
    """The manifest items: ``variants`` renders of each subject (all, or the ``subjects``
    indices), with their file names and styles."""
    if variants < 1:
        raise ValueError(f"variants must be >= 1, got {variants}")
    if style not in STYLES:
        raise ValueError(f"unknown sketch style {style!r} (expected one of {', '.join(STYLES)})")
    idx = range(len(subject_ids)) if subjects is None else [int(s) for s in subjects]
    items = []
    seen = set()
    for s in idx:
        if not 0 <= s < len(subject_ids):
            raise ValueError(f"subject index {s} out of range (0..{len(subject_ids) - 1})")
        sid = str(subject_ids[s])
        base = _safe(sid)
        if base in seen:
            base = f"{base}_{s}"
        seen.add(base)
        for v in range(variants):
            name = f"{base}_v{v}"
            items.append({"subject": s, "subject_id": sid, "variant": v,
                          "image": f"{name}.png", "landmarks": f"{name}.json",
                          "style": sample_style(style, seed, s, v)})
    return items


def build_jobs(items: Sequence[dict], obj_paths: dict[int, str], out_dir: os.PathLike | str,
               landmark_vertices: Sequence[int]) -> dict:
    """The JOBS.json document of render_sketches.py for ``items`` (``obj_paths`` maps a subject
    index to its OBJ; outputs go to ``out_dir``)."""
    ids = [int(i) for i in landmark_vertices]
    if len(ids) != NUM_LANDMARKS:
        raise ValueError(f"expected {NUM_LANDMARKS} landmark vertices, got {len(ids)}")
    out = Path(out_dir).resolve()
    jobs = []
    for it in items:
        st = it["style"]
        loops = feature_loops(ids, lip_border=st.get("lip_border", True))
        jobs.append({"obj": str(obj_paths[it["subject"]]),
                     "out": str(out / it["image"]), "landmarks_out": str(out / it["landmarks"]),
                     "size": int(st["size"]), "distance_mm": float(st["distance_mm"]),
                     "focal_px": float(st["focal_px"]), "yaw_deg": float(st["yaw_deg"]),
                     "pitch_deg": float(st["pitch_deg"]), "roll_deg": float(st["roll_deg"]),
                     "line_px": float(st["line_px"]), "crease_deg": float(st["crease_deg"]),
                     "smooth_px": float(st["smooth_px"]),
                     "sampling_px": float(st["sampling_px"]), "loops": loops})
    return {"landmark_vertices": ids, "jobs": jobs}


def split_jobs(doc: dict, parts: int) -> list[dict]:
    """JOBS.json documents for ``parts`` processes: round-robin, so each gets a mix of sizes."""
    parts = max(1, min(int(parts), len(doc["jobs"]) or 1))
    return [{"landmark_vertices": doc["landmark_vertices"], "jobs": doc["jobs"][k::parts]}
            for k in range(parts)]


def renderer_source(renderer_dir: os.PathLike | str = RENDERER_DIR) -> bytes:
    """The renderer scripts' source (part of the cache key)."""
    d = Path(renderer_dir)
    parts = []
    for name in RENDERER_SOURCES:
        p = d / name
        if not p.is_file():
            raise FileNotFoundError(f"{p}: sketch renderer script not found (it is part of the "
                                    "FaceSketch checkout, not of the add-on zip)")
        parts.append(name.encode() + b"\0" + p.read_bytes())
    return b"\0\0".join(parts)


def sketch_set_key(split: str, style: str, seed: int, variants: int, items: Sequence[dict],
                   vertices: np.ndarray, triangles: np.ndarray,
                   landmark_vertices: Sequence[int], source: bytes) -> str:
    """sha256 of everything that determines the renders (``vertices``: the split's array)."""
    h = hashlib.sha256()

    def add(tag: str, data: bytes) -> None:
        h.update(tag.encode() + b"\0" + len(data).to_bytes(8, "little") + data)

    ids = [int(i) for i in landmark_vertices]
    head = {"format": FORMAT, "version": VERSION, "split": split, "style": style,
            "seed": int(seed), "variants": int(variants), "landmark_vertices": ids,
            "loops": feature_loops(ids), "items": list(items)}
    add("head", json.dumps(head, sort_keys=True).encode())
    for tag, a in (("vertices", vertices), ("triangles", triangles)):
        a = np.ascontiguousarray(a)
        add(tag, f"{a.dtype.str}{a.shape}".encode() + a.tobytes())
    add("renderer", source)
    return h.hexdigest()


# ---------------------------------------------------------------- checking
def png_info(path: os.PathLike | str) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) from a PNG's header; ValueError if not a PNG."""
    with open(path, "rb") as f:
        head = f.read(26)
    if len(head) < 26 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        raise ValueError(f"{path}: not a PNG file")
    w, h, depth, ctype = struct.unpack(">IIBB", head[16:26])
    return w, h, depth, ctype


def check_item(out_dir: Path, item: dict, vertices: np.ndarray | None = None,
               landmark_vertices: Sequence[int] | None = None) -> list[str]:
    """Problems with one rendered item (empty when fine): the PNG is 8-bit grayscale of the
    style's size, its landmark file is valid, names it, and every point lies inside the image;
    with ``vertices`` (the subject's) the points match project_points() to
    PROJECTION_TOLERANCE_PX."""
    st = item["style"]
    img, lmf = out_dir / item["image"], out_dir / item["landmarks"]
    problems = []
    if not img.is_file():
        return [f"{img}: not written"]
    if not lmf.is_file():
        return [f"{lmf}: not written"]
    try:
        w, h, depth, ctype = png_info(img)
    except ValueError as exc:
        return [str(exc)]
    if (w, h) != (st["size"], st["size"]) or (depth, ctype) != (8, 0):
        problems.append(f"{img}: {w}x{h} {depth}-bit colour type {ctype}, expected "
                        f"{st['size']}x{st['size']} 8-bit grayscale")
    try:
        lf = _lf.read(lmf)
    except ValueError as exc:
        return problems + [str(exc)]
    if lf.image_path != item["image"] or (lf.width, lf.height) != (w, h):
        problems.append(f"{lmf}: image {lf.image_path} {lf.width}x{lf.height} does not match "
                        f"{img.name}")
    p = lf.points
    in_image = (p >= 0) & (p[:, :1] < lf.width) & (p[:, 1:] < lf.height)
    if lf.placed != NUM_LANDMARKS or not in_image.all():
        problems.append(f"{lmf}: a landmark lies outside the {lf.width}x{lf.height} image")
    if vertices is not None and landmark_vertices is not None:
        ref = project_points(np.asarray(vertices)[list(landmark_vertices)], st)
        err = float(np.nanmax(np.linalg.norm(p - ref, axis=1)))
        if not err < PROJECTION_TOLERANCE_PX:
            problems.append(f"{lmf}: landmarks differ from the reference projection by "
                            f"{err:.3f} px (>= {PROJECTION_TOLERANCE_PX} px)")
    return problems


def load_sketch_set(out_dir: os.PathLike | str) -> dict:
    """Read and validate ``out_dir/manifest.json``; raises ValueError naming the problem
    (FileNotFoundError when there is none)."""
    path = Path(out_dir) / MANIFEST
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no sketch set manifest")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a FaceSketch sketch set manifest ({exc})") from None
    _lf.check_format(doc, str(path), FORMAT, VERSION, "sketch set manifest")
    items = doc.get("items")
    if not isinstance(items, list):
        raise ValueError(f"{path}: missing \"items\" list")
    for k, it in enumerate(items):
        if not isinstance(it, dict) or not all(
                key in it for key in ("subject", "subject_id", "image", "landmarks", "style")):
            raise ValueError(f"{path}: item {k} lacks subject, subject_id, image, landmarks "
                             "or style")
    return doc


def _cached(out_dir: Path, key: str) -> dict | None:
    try:
        doc = load_sketch_set(out_dir)
    except (OSError, ValueError):
        return None
    if doc.get("key") != key:
        return None
    for it in doc["items"]:
        if not (out_dir / it["image"]).is_file() or not (out_dir / it["landmarks"]).is_file():
            return None
    return doc


# ---------------------------------------------------------------- Blender
def blender_env(blender: str) -> dict:
    """The environment to start ``blender`` in: Blender's own folder first on PATH. Debian's
    Blender embeds the system libpython, which takes its home from the first ``python3`` on PATH;
    with pyenv's ``versions/*/bin`` first (as pyenv's shims of ctest or cmake put it) it would
    load pyenv's standard library and lose Debian's numpy."""
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(blender).resolve().parent), env.get("PATH", "")])
    return env


def find_blender(blender: os.PathLike | str | None = None) -> str:
    """``blender``, else ``$BLENDER``, else ``blender`` on PATH; FileNotFoundError if none."""
    cand = str(blender) if blender else os.environ.get("BLENDER") or shutil.which("blender")
    if not cand:
        raise FileNotFoundError("Blender not found: pass blender=..., set $BLENDER or put "
                                "blender on PATH")
    path = cand if os.sep in cand else shutil.which(cand)
    if not path or not os.path.isfile(path) or not os.access(path, os.X_OK):
        raise FileNotFoundError(f"{cand}: Blender executable not found")
    return path


def blender_version(blender: str) -> str:
    """The first line of ``blender --version`` (e.g. "Blender 3.4.1"), or "" when it fails."""
    try:
        r = subprocess.run([blender, "--version"], capture_output=True, text=True, timeout=60,
                           env=blender_env(blender))
    except (OSError, subprocess.SubprocessError):
        return ""
    return next((ln.strip() for ln in r.stdout.splitlines() if ln.startswith("Blender")), "")


def _tail(path: Path, n: int = 3000) -> str:
    try:
        return path.read_text(encoding="utf-8", errors="replace")[-n:].strip()
    except OSError:
        return ""


def run_blender_jobs(docs: Sequence[dict], work_dir: os.PathLike | str,
                     blender: str | None = None, threads: int = 0,
                     progress: Callable[[str], None] | None = None,
                     renderer: os.PathLike | str = RENDERER) -> list[list[dict]]:
    """Run one Blender process of render_sketches.py per JOBS document, all at once. Returns,
    per document, each job's result (``render_s``, ``total_s``, ``sampling_px``, ``retries``,
    ``stray_px``, ...). Raises RuntimeError naming the failed renders and the tail of
    Blender's stderr."""
    blender = find_blender(blender)
    work = Path(work_dir)
    total = sum(len(d["jobs"]) for d in docs)
    lock = threading.Lock()
    done = [0]
    procs = []
    for k, doc in enumerate(docs):
        jf = work / f"jobs_{k}.json"
        jf.write_text(json.dumps(doc), encoding="utf-8")
        report = work / f"report_{k}.json"
        err = open(work / f"blender_{k}.stderr", "w", encoding="utf-8")
        cmd = [blender, "--background", "--factory-startup", "--python-exit-code", "1",
               "--python", str(renderer), "--", "--jobs", str(jf), "--report", str(report)]
        if threads > 0:
            cmd += ["--threads", str(threads)]
        try:
            p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, text=True, bufsize=1,
                                 env=blender_env(blender))
        except OSError as exc:
            err.close()
            for q, *_ in procs:
                q.kill()
            raise RuntimeError(f"{blender}: cannot start Blender: {exc}") from exc
        procs.append((p, err, report, []))

    def pump(p, lines):
        for line in p.stdout:
            line = line.rstrip("\n")
            lines.append(line)
            del lines[:-200]
            m = re.match(r"render_sketches: job \d+/\d+ ok (\d+) px render ([0-9.]+) s .* (\S+)$",
                         line)
            if m and progress:
                with lock:
                    done[0] += 1
                    if done[0] % 25 == 0 or done[0] == total:  # a line every 25 renders
                        progress(f"sketches: {done[0]}/{total} {Path(m.group(3)).name} "
                                 f"({m.group(1)} px, {m.group(2)} s)")

    pumps = [threading.Thread(target=pump, args=(p, lines), daemon=True)
             for p, _, _, lines in procs]
    for t in pumps:
        t.start()
    failures = []
    results = []
    for (p, err, report, lines), t in zip(procs, pumps):
        rc = p.wait()
        t.join()
        err.close()
        try:
            results.append(json.loads(report.read_text(encoding="utf-8"))["jobs"])
        except (OSError, ValueError, KeyError):
            results.append(None)
        if rc != 0 or results[-1] is None:
            failures.append((rc, err.name, lines, results[-1]))
    if failures:
        msgs = []
        for rc, errf, lines, res in failures:
            bad = [r.get("out") for r in res or [] if r.get("failed")]
            tail = _tail(Path(errf))
            out = "\n".join(ln for ln in lines[-15:] if "Fra:" not in ln)
            msgs.append(f"Blender exited with status {rc}"
                        + (f"; failed renders: {', '.join(map(str, bad))}" if bad else "")
                        + f"; stderr tail:\n{tail}\nstdout tail:\n{out}")
        raise RuntimeError(f"sketch rendering failed ({len(failures)} of {len(procs)} Blender "
                           "processes):\n" + "\n---\n".join(msgs))
    return results


# ---------------------------------------------------------------- sketch sets
def load_split(model_dir: os.PathLike | str | None, split: str):
    """(subject ids, vertices #N by #V by 3 mm, triangles, uv, landmark vertex ids) of a split
    of the built dataset: ``dataset/subjects.json`` (ids, split labels, the 83 landmark
    vertices), ``dataset/<split>_vertices.npy`` and the template topology and UVs of
    ``mean_face.obj``. Needs neither bpy nor the native module."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r} (expected train or heldout)")
    from ..core.obj import read_obj

    d = _model_dir(model_dir)
    folder = _folder.of(d)
    need = [folder.subjects_file, folder.vertices_file(split), folder.mean_face_file]
    for p in need:
        if not p.is_file():
            raise FileNotFoundError(f"{p}: not found; build the model with "
                                    "`tools/facesketch build-model`")
    doc = json.loads(need[0].read_text(encoding="utf-8"))
    ids = [s["subject_id"] for s in doc["subjects"] if s.get("split") == split]
    lm_ids = [int(i) for i in doc.get("landmark_vertices", [])]
    verts = np.load(need[1])
    if len(ids) != len(verts):
        raise ValueError(f"{ds}: subjects.json lists {len(ids)} {split} subjects but "
                         f"{split}_vertices.npy holds {len(verts)}")
    _, tris, uv = read_obj(need[2])
    if verts.ndim != 3 or verts.shape[2] != 3 or tris.max() >= verts.shape[1]:
        raise ValueError(f"{need[1]}: not #N by #V by 3 vertices of mean_face.obj's topology")
    if len(lm_ids) != NUM_LANDMARKS or max(lm_ids) >= verts.shape[1]:
        raise ValueError(f"{need[0]}: landmark_vertices must hold {NUM_LANDMARKS} vertex ids")
    return ids, verts, tris, uv, lm_ids


def _write_manifest(path: Path, doc: dict) -> None:
    _lf.write_text_file(path, json.dumps(doc, indent=1) + "\n")


def render_sketch_set(model_dir: os.PathLike | str | None, split: str,
                      out_dir: os.PathLike | str, variants: int = 1, seed: int = 0,
                      blender: os.PathLike | str | None = None, jobs: int = 2,
                      progress: Callable[[str], None] | None = None,
                      style: str | None = None, subjects: Sequence[int] | None = None,
                      threads: int = 0) -> dict:
    """Render ``variants`` sketches of every subject of ``split`` ("train" or "heldout") into
    ``out_dir`` and return the manifest (also written to ``out_dir/manifest.json``).

    ``style`` selects the sampler (default: the split's name); ``subjects`` restricts the
    render to these subject indices; ``jobs`` parallel Blender processes share the renders,
    each with ``threads`` Cycles threads (0: Blender's default). A cached set with the same key
    is returned without starting Blender. Raises FileNotFoundError when Blender is not found
    and RuntimeError (with Blender's stderr tail) when rendering or a check fails."""
    style = style or split
    if style not in STYLES:
        raise ValueError(f"unknown sketch style {style!r} (expected one of {', '.join(STYLES)})")
    out = Path(out_dir)
    subject_ids, verts, tris, uv, lm_ids = load_split(model_dir, split)
    items = plan_items(subject_ids, variants, seed, style, subjects)
    key = sketch_set_key(split, style, seed, variants, items, verts, tris, lm_ids,
                         renderer_source())
    cached = _cached(out, key)
    if cached is not None:
        if progress:
            progress(f"sketches: {out} is up to date ({len(cached['items'])} renders)")
        return cached

    blender = find_blender(blender)
    out.mkdir(parents=True, exist_ok=True)
    old = out / MANIFEST
    stale = []
    if old.is_file():
        try:
            stale = load_sketch_set(out)["items"]
        except ValueError:
            stale = []
        old.unlink()
    keep = {name for it in items for name in (it["image"], it["landmarks"])}
    for it in stale:
        for name in (it.get("image"), it.get("landmarks")):
            if name and name not in keep and (out / name).is_file():
                (out / name).unlink()

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="facesketch-sketches-") as tmp:
        tmp = Path(tmp)
        from ..core.obj import write_obj

        obj_paths = {}
        for s in sorted({it["subject"] for it in items}):
            obj_paths[s] = str(tmp / f"subject_{s:04d}.obj")
            write_obj(obj_paths[s], verts[s], tris, uv)
        doc = build_jobs(items, obj_paths, out, lm_ids)
        if progress:
            progress(f"sketches: rendering {len(items)} {style}-style sketches of {split} "
                     f"subjects with {min(jobs, len(items))} Blender process(es)")
        parts = split_jobs(doc, jobs)
        results = run_blender_jobs(parts, tmp, blender, threads, progress)
    wall = time.perf_counter() - t0

    # item i went to process i % len(parts), as its (i // len(parts))-th job
    renders = [results[i % len(parts)][i // len(parts)] for i in range(len(items))]
    problems = []
    warnings = []
    for it, res in zip(items, renders):
        problems += check_item(out, it, verts[it["subject"]], lm_ids)
        if res.get("stray_px"):
            warnings.append(f"{it['image']}: {res['stray_px']} ink pixels outside the face "
                            f"after {res.get('retries')} re-render(s)")
    if problems:
        raise RuntimeError(f"sketch set {out}: {len(problems)} problem(s):\n" +
                           "\n".join(problems[:20]))
    done_items = []
    for it, res in zip(items, renders):
        done_items.append(dict(it, render={
            "seconds": round(float(res["render_s"]), 3),
            "sampling_px": float(res["sampling_px"]), "retries": int(res["retries"]),
            "stray_px": int(res["stray_px"])}))
    secs = [r["render_s"] for r in renders]
    manifest = {"format": FORMAT, "version": VERSION, "split": split, "style": style,
                "seed": int(seed), "variants": int(variants), "key": key, "count": len(items),
                "landmark_vertices": lm_ids, "blender": blender_version(blender),
                "processes": len(parts), "wall_s": round(wall, 2),
                "render_s_mean": round(float(np.mean(secs)), 3) if secs else None,
                "retried": sum(1 for r in renders if r["retries"]),
                "warnings": warnings, "items": done_items}
    _write_manifest(out / MANIFEST, manifest)
    if progress:
        progress(f"sketches: wrote {out / MANIFEST} ({len(items)} renders, {wall:.1f} s)")
    return manifest
