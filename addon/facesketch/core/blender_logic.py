"""The Blender add-on's logic, bpy-free (tested with pytest in addon/tests/test_addon_logic.py).

Frames and mappings
-------------------
*Model frame*: millimetres, +Y up, the face looks toward +Z (INTERFACE.md).

*Blender frame*: metres, +Z up, the face looks toward -Y. ``model_to_blender`` maps
(x, y, z) mm -> (x, -z, y) / 1000 m; ``blender_to_model`` is its inverse. Mesh data of the
face objects is in this frame.

*Sketch plane*: the sketch is an image empty (``empty_display_type = 'IMAGE'``) whose local XY
plane holds the image; ``import_sketch`` rotates it by +90 deg about X so the image faces the
front view (local +Y = world +Z up, local +Z = world -Y, toward the viewer). Blender draws an
image empty of display size ``S`` with its larger side ``S`` long and its offset in units of
the drawn width/height; the add-on uses offset (-0.5, -0.5), i.e. the image centred on the
origin. For a W x H image the local coordinates of pixel (u, v) (INTERFACE.md pixels: origin at
the top-left corner, x right, y down; a pixel's centre is at +0.5) are

    k = S / max(W, H)                 (metres per pixel)
    x = (u - W / 2) * k
    y = (H / 2 - v) * k

and the inverse ``u = W/2 + x/k``, ``v = H/2 - y/k``. Landmark empties are kept at local
``z = LANDMARK_LIFT * S`` (in front of the image and of the face, so they are never hidden);
the pixel of an empty is the orthographic projection of its location onto the plane (local z
ignored). In sketch-local coordinates the model frame is a uniform scale and a translation
away: local = s * model_m + t, which is how the face is placed over the sketch.
"""

from __future__ import annotations

import json
import math
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import landmark_file as _lf
from .detect import LOW_CONFIDENCE  # noqa: F401  (the panel's warning threshold)
from . import paths as _paths
from .options import MODEL_BUILD_HINT, SKIN_TONES, enum_id  # noqa: F401  (options.py owns them)

# ---- names (INTERFACE.md "Blender add-on")
LANDMARK_COLLECTION = "FaceSketch Landmarks"
FACE_OBJECT = "FaceSketch Face"
CARTOON_OBJECT = "FaceSketch Cartoon"
SKETCH_OBJECT = "FaceSketch Sketch"
CS_FACE_OBJECT = "FaceSketch CS-Face"


def texture_image_name(object_name: str) -> str:
    """The packed image that holds an object's texture: ``"<object name> Texture"``."""
    return object_name + " Texture"


FACE_IMAGE = texture_image_name(FACE_OBJECT)        # "FaceSketch Face Texture"
CARTOON_IMAGE = texture_image_name(CARTOON_OBJECT)  # "FaceSketch Cartoon Texture"

#: Larger side of the sketch image empty, metres (a face drawn at ~60% of the image height is
#: then roughly life size).
SKETCH_SIZE_M = 0.3
#: Landmark empties sit this many display sizes in front of the image plane.
LANDMARK_LIFT = 0.5
#: The back of the face sits this many display sizes in front of the image plane.
FACE_LIFT = 0.01
#: The cartoon is placed this many face widths to the right of the human face.
CARTOON_GAP = 1.25
#: A landmark may lie at most this fraction of the image size outside the image.
FIT_MARGIN = 0.1
#: Fraction of the image height the initial (mean-face) landmarks span.
INITIAL_FILL = 0.55

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".tga", ".exr", ".hdr",
                    ".webp")

REGION_COLORS = {  # sRGB 0..1, for Object.color and the UI
    "eye_left": (0.20, 0.55, 1.00), "eye_right": (0.10, 0.80, 1.00),
    "brow_left": (0.95, 0.60, 0.10), "brow_right": (1.00, 0.80, 0.20),
    "nose": (0.30, 0.85, 0.30), "mouth": (0.95, 0.25, 0.30), "outline": (0.75, 0.40, 0.95),
}
REGION_DISPLAY = {"eye_left": "SPHERE", "eye_right": "SPHERE", "brow_left": "CUBE",
                  "brow_right": "CUBE", "nose": "CONE", "mouth": "SPHERE",
                  "outline": "PLAIN_AXES"}


# ---- enums: identifiers are the CLI words upper-cased with _ for - (options.enum_id); the
# choices themselves are registered in options.py
def cli_word(identifier: str) -> str:
    """The command line's word of an enum identifier (the inverse of options.enum_id)."""
    return identifier.lower().replace("_", "-")


# ---- model frame <-> Blender frame
def model_to_blender(v_mm) -> np.ndarray:
    v = np.asarray(v_mm, np.float64).reshape(-1, 3)
    return np.column_stack([v[:, 0], -v[:, 2], v[:, 1]]) / 1000.0


def blender_to_model(v_m) -> np.ndarray:
    v = np.asarray(v_m, np.float64).reshape(-1, 3)
    return np.column_stack([v[:, 0], v[:, 2], -v[:, 1]]) * 1000.0


#: Blender-frame metres -> model-frame metres (the rotation part of blender_to_model).
BLENDER_TO_MODEL_ROT = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])


# ---- the sketch plane
@dataclass(frozen=True)
class SketchPlane:
    """The pixel <-> sketch-local mapping of an image empty (see the module docstring)."""

    width: int
    height: int
    display_size: float = SKETCH_SIZE_M
    offset: tuple[float, float] = (-0.5, -0.5)

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        if not self.display_size > 0:
            raise ValueError(f"display size must be positive, got {self.display_size}")

    @property
    def metres_per_pixel(self) -> float:
        return self.display_size / max(self.width, self.height)

    def _origin_px(self) -> tuple[float, float]:
        """The pixel at local (0, 0): with offset (-0.5, -0.5) the image centre."""
        return (-self.offset[0] * self.width, (1.0 + self.offset[1]) * self.height)

    def pixels_to_local(self, px, z: float = 0.0) -> np.ndarray:
        p = np.asarray(px, np.float64).reshape(-1, 2)
        k = self.metres_per_pixel
        ox, oy = self._origin_px()
        return np.column_stack([(p[:, 0] - ox) * k, (oy - p[:, 1]) * k, np.full(len(p), z)])

    def local_to_pixels(self, local) -> np.ndarray:
        q = np.asarray(local, np.float64)
        q = q.reshape(-1, q.shape[-1])
        k = self.metres_per_pixel
        ox, oy = self._origin_px()
        return np.column_stack([ox + q[:, 0] / k, oy - q[:, 1] / k])

    @property
    def landmark_z(self) -> float:
        return LANDMARK_LIFT * self.display_size

    def corners_local(self) -> np.ndarray:
        return self.pixels_to_local([[0, 0], [self.width, 0], [self.width, self.height],
                                     [0, self.height]])


def apply_matrix(m, pts) -> np.ndarray:
    m = np.asarray(m, np.float64)
    p = np.asarray(pts, np.float64).reshape(-1, 3)
    return p @ m[:3, :3].T + m[:3, 3]


# ---- sketch image checks
def check_sketch_path(path) -> Path:
    """A sketch path that exists and looks like an image (ValueError otherwise)."""
    p = Path(path)
    if not str(path):
        raise ValueError("no sketch file given")
    if not p.is_file():
        raise ValueError(f"{p}: no such sketch image file")
    if p.suffix.lower() not in IMAGE_EXTENSIONS:
        raise ValueError(f"{p}: not an image file (expected one of {', '.join(IMAGE_EXTENSIONS)})")
    return p


def check_image_size(path, size) -> tuple[int, int]:
    w, h = int(size[0]), int(size[1])
    if w <= 0 or h <= 0:
        raise ValueError(f"{path}: not a readable image (Blender could not load its pixels)")
    return w, h


# ---- landmarks <-> pixels
def initial_landmarks_px(landmarks_mm, width: int, height: int,
                         fill: float = INITIAL_FILL) -> np.ndarray:
    """The mean face's landmarks projected orthographically (x right, y up) into the image,
    scaled so they span ``fill`` of the image height (or 85% of its width if narrower) and
    centred on the image."""
    lm = np.asarray(landmarks_mm, np.float64).reshape(-1, 3)
    xy = lm[:, :2]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    span = np.maximum(hi - lo, 1e-9)
    k = min(fill * height / span[1], 0.85 * width / span[0])
    c = (lo + hi) / 2.0
    return np.column_stack([width / 2.0 + (xy[:, 0] - c[0]) * k,
                            height / 2.0 - (xy[:, 1] - c[1]) * k])


def check_fit(lf: _lf.LandmarkFile, width: int, height: int, where: str) -> None:
    """Landmarks must belong to this sketch: same image size, points inside the image."""
    if (lf.width, lf.height) != (width, height):
        raise ValueError(f"{where}: the landmarks are for a {lf.width}x{lf.height} image, the "
                         f"sketch is {width}x{height}")
    p = lf.points[lf.observed]
    mx, my = FIT_MARGIN * width, FIT_MARGIN * height
    bad = np.nonzero((p[:, 0] < -mx) | (p[:, 0] > width + mx) | (p[:, 1] < -my)
                     | (p[:, 1] > height + my))[0]
    if len(bad):
        i = int(np.nonzero(lf.observed)[0][bad[0]])
        raise ValueError(f"{where}: landmark {i} ({lf.points[i][0]:g}, {lf.points[i][1]:g}) lies "
                         f"outside the {width}x{height} sketch")


def landmark_file_from_points(points_px, placed, width: int, height: int,
                              camera: dict | None = None, image_path: str | None = None,
                              where: str = "<scene landmarks>") -> _lf.LandmarkFile:
    """A validated INTERFACE.md landmark file from the scene's landmarks."""
    pts = np.asarray(points_px, np.float64).reshape(-1, 2)
    placed = np.asarray(placed, bool).reshape(-1)
    if len(pts) != _lf.NUM_LANDMARKS or len(placed) != _lf.NUM_LANDMARKS:
        raise ValueError(f"{where}: expected {_lf.NUM_LANDMARKS} landmarks, found {len(pts)}")
    doc = {"format": _lf.FORMAT, "version": _lf.VERSION,
           "image": {"width": int(width), "height": int(height)},
           "points": [[float(x), float(y)] if o else None for (x, y), o in zip(pts, placed)]}
    if image_path:
        doc["image"]["path"] = image_path
    if camera:
        doc["camera"] = camera
    lf = _lf.parse(doc, where)
    # parse() keeps full precision; to_json() rounds to 0.001 px.
    return lf


def detection_to_plane_pixels(doc: dict, width: int, height: int) -> np.ndarray:
    """The detected points (83 by 2 pixels of the detected image) in pixels of the sketch as
    Blender shows it (``width`` x ``height``): scaled if Blender reports another size, so the
    empties land on the drawing either way. ValueError for non-finite points."""
    pts = np.asarray(doc["points"], np.float64).reshape(-1, 2)
    if len(pts) != _lf.NUM_LANDMARKS or not np.isfinite(pts).all():
        raise ValueError("the detector returned an invalid point list")
    w, h = doc["image"]["width"], doc["image"]["height"]
    if (w, h) != (width, height):
        pts = pts * np.array([width / w, height / h])
    return pts


def camera_dict(lf: _lf.LandmarkFile) -> dict | None:
    """The file's camera, to keep it through load -> save (None when it had none)."""
    if not lf.camera_in_file:
        return None
    cam = {"model": lf.projection, "principal_point": [float(lf.principal_point[0]),
                                                       float(lf.principal_point[1])]}
    if lf.projection == "perspective":
        cam["focal_length_px"] = float(lf.focal_length_px)
    return cam


# ---- mirror
def midline_indices(perm) -> np.ndarray:
    perm = np.asarray(perm)
    return np.nonzero(perm == np.arange(len(perm)))[0]


def mirror_axis_x(points, perm) -> float:
    """The vertical symmetry axis (x, in the points' units): the mean over all landmarks of
    the midpoint of each landmark and its mirror partner."""
    p = np.asarray(points, np.float64)
    perm = np.asarray(perm)
    return float(np.mean((p[:, 0] + p[perm, 0]) / 2.0))


def mirror_points(points, moved, perm, axis_x: float) -> np.ndarray:
    """Points (N x 2+, x first) with the partner of every moved landmark set to its mirror image
    about the vertical line x = axis_x (other coordinates copied). Midline landmarks (their own
    partner) are left alone; when both a landmark and its partner moved, the first listed wins."""
    out = np.array(points, np.float64, copy=True)
    perm = np.asarray(perm)
    done = set()
    for i in moved:
        i = int(i)
        j = int(perm[i])
        if j == i or i in done:
            continue
        out[j] = out[i]
        out[j, 0] = 2.0 * axis_x - out[i, 0]
        done.update((i, j))
    return out


def mirror_deltas(previous, current, moved, perm) -> np.ndarray:
    """Points where the partner of every moved landmark moved by the mirror image of its move
    (x negated, the other coordinates kept): the sketch's own asymmetry is preserved. Partners
    that moved themselves, and midline landmarks, are left as they are."""
    prev = np.asarray(previous, np.float64)
    out = np.array(current, np.float64, copy=True)
    perm = np.asarray(perm)
    moved_set = {int(i) for i in moved}
    for i in moved_set:
        j = int(perm[i])
        if j == i or j in moved_set:
            continue
        d = out[i] - prev[i]
        d[0] = -d[0]
        out[j] = prev[j] + d
    return out


class MoveTracker:
    """Which landmarks moved since the last look (for the mirror and live update handlers).

    ``changed(current)`` returns the indices whose position differs from the remembered one by
    more than ``tol`` and remembers ``current``; ``remember(current)`` just remembers (after the
    handler itself moved partners, or after undo / file load)."""

    def __init__(self, tol: float = 1e-7):
        self.tol = tol
        self.last: np.ndarray | None = None

    def reset(self) -> None:
        self.last = None

    def remember(self, current) -> None:
        self.last = np.array(current, np.float64, copy=True)

    def changed(self, current) -> np.ndarray:
        cur = np.asarray(current, np.float64)
        if self.last is None or self.last.shape != cur.shape:
            self.remember(cur)
            return np.zeros(0, int)
        d = np.abs(cur - self.last).reshape(len(cur), -1).max(axis=1)
        idx = np.nonzero(d > self.tol)[0]
        self.remember(cur)
        return idx


# ---- placing the face over the sketch
def fit_scale_translation_2d(source, target) -> tuple[float, np.ndarray, float]:
    """s, t minimising sum |s * source + t - target|^2 (2D, no rotation), and the RMS residual."""
    a = np.asarray(source, np.float64).reshape(-1, 2)
    b = np.asarray(target, np.float64).reshape(-1, 2)
    if len(a) < 2:
        raise ValueError("at least 2 landmarks are needed to place the face")
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    da, db = a - ca, b - cb
    den = float((da * da).sum())
    if den <= 0:
        raise ValueError("the face's landmarks are degenerate")
    s = float((da * db).sum()) / den
    if not s > 0:
        raise ValueError("the landmarks do not fit the face (they are mirrored or collapsed)")
    t = cb - s * ca
    rms = float(np.sqrt(((s * a + t - b) ** 2).sum(axis=1).mean()))
    return s, t, rms


@dataclass
class Placement:
    """Mesh data (Blender frame, metres) -> sketch-local: local = s * R (v) + t."""

    scale: float
    translation: np.ndarray  # 3
    rms_local: float

    def matrix(self) -> np.ndarray:
        """4x4 mesh-data -> sketch-local matrix (multiply by the sketch's world matrix)."""
        m = np.eye(4)
        m[:3, :3] = self.scale * BLENDER_TO_MODEL_ROT
        m[:3, 3] = self.translation
        return m

    def shifted(self, dx_local: float) -> "Placement":
        t = np.array(self.translation, np.float64)
        t[0] += dx_local
        return Placement(self.scale, t, self.rms_local)


def place_face(vertices_mm, landmark_vertices, targets_local_xy, placed, plane: SketchPlane
               ) -> Placement:
    """Scale and translate the face (model frame) so its landmark vertices, seen from the front,
    fall on the placed landmark targets (sketch-local x, y); its back sits just in front of the
    image plane."""
    v = np.asarray(vertices_mm, np.float64) / 1000.0  # model frame, metres
    placed = np.asarray(placed, bool)
    lm = v[np.asarray(landmark_vertices)][placed]
    tg = np.asarray(targets_local_xy, np.float64).reshape(-1, 2)[placed]
    s, t2, rms = fit_scale_translation_2d(lm[:, :2], tg)
    tz = FACE_LIFT * plane.display_size - s * float(v[:, 2].min())
    return Placement(s, np.array([t2[0], t2[1], tz]), rms)


def face_width_local(vertices_mm, placement: Placement) -> float:
    v = np.asarray(vertices_mm, np.float64)
    return placement.scale * float(v[:, 0].max() - v[:, 0].min()) / 1000.0


# ---- meshes and images
def mesh_arrays(vertices_mm, triangles, uv):
    """Flat float32/int32 arrays for foreach_set: co, loop vertex_index, loop_start,
    loop_total, per-loop uv."""
    f = np.asarray(triangles, np.int64)
    co = model_to_blender(vertices_mm).astype(np.float32).ravel()
    loops = f.astype(np.int32).ravel()
    starts = (np.arange(len(f)) * 3).astype(np.int32)
    totals = np.full(len(f), 3, np.int32)
    uvs = np.asarray(uv, np.float32)[f.ravel()].ravel()
    return co, loops, starts, totals, uvs


def canonical_triangles(tris) -> set:
    return {tuple(sorted(t)) for t in np.asarray(tris).tolist()}


def check_topology(n_vertices: int, polygons, template_triangles, where: str) -> None:
    """A mesh on the template topology: the template's vertex count and triangles (order and
    orientation free). ``polygons`` is a list of vertex-index sequences."""
    nv = int(np.asarray(template_triangles).max()) + 1
    if n_vertices != nv:
        raise ValueError(f"{where}: not on the template topology: it has {n_vertices} vertices, "
                         f"the template {nv}")
    polys = list(polygons)
    if any(len(p) != 3 for p in polys):
        raise ValueError(f"{where}: not on the template topology: it has non-triangle faces")
    if len(polys) != len(template_triangles) or \
            canonical_triangles(polys) != canonical_triangles(template_triangles):
        raise ValueError(f"{where}: not on the template topology: its {len(polys)} faces are not "
                         f"the template's {len(template_triangles)} triangles")


def image_to_blender_pixels(img) -> np.ndarray:
    """H x W x C (top row first, 0..1) -> flat RGBA float32, bottom row first (Image.pixels)."""
    a = np.asarray(img, np.float32)
    if a.ndim == 2:
        a = a[..., None]
    if a.shape[2] == 1:
        a = np.repeat(a, 3, axis=2)
    a = a[..., :3]
    rgba = np.concatenate([a, np.ones(a.shape[:2] + (1,), np.float32)], axis=2)
    return np.ascontiguousarray(rgba[::-1]).ravel()


def blender_pixels_to_image(flat, width: int, height: int, channels: int = 4,
                            rgb: bool = True) -> np.ndarray:
    """Image.pixels (flat, bottom row first) -> H x W x 3 float32, top row first; with
    ``rgb=False`` every channel is kept (H x W x C: the detector composites alpha over white)."""
    a = np.asarray(flat, np.float32).reshape(height, width, channels)[::-1]
    if not rgb:
        return np.ascontiguousarray(a)
    if channels < 3:
        a = np.repeat(a[..., :1], 3, axis=2)
    return np.ascontiguousarray(a[..., :3])


# ---- paths
#: The model bundle's folder inside the installed extension.
EXTENSION_BUNDLE_DIR = "model"


def resolve_model_dir(preference: str, extension_dir) -> Path:
    """The model bundle to use (paths.model_dir): the add-on preference, else the bundle inside
    the installed extension, else $FACESKETCH_MODEL; when none exists, the extension's (for the
    error)."""
    return _paths.model_dir(preference, bundled=Path(extension_dir) / EXTENSION_BUNDLE_DIR)


#: The remedies the bundle's own messages end with (the command line's words); the add-on says
#: its own instead (MODEL_BUILD_HINT), so a message gives one remedy, once.
_BUNDLE_REMEDY = re.compile(r"\s*[;,]\s*(?:reinstall or rebuild|rebuild or reinstall) the bundle\s*$")


def model_message(message: str) -> str:
    """A bundle error as the add-on reports it: the problem, then one remedy (MODEL_BUILD_HINT)."""
    text = _BUNDLE_REMEDY.sub("", str(message).strip()).rstrip(" ;.")
    return f"{text}; {MODEL_BUILD_HINT}"


def check_model_dir(d):
    """The opened model bundle at ``d`` (a ModelBundle); BundleError (a ValueError) naming the
    file and saying how to get a good one."""
    from . import bundle as _bundle

    try:
        return _bundle.ModelBundle.open(d)
    except _bundle.BundleError as exc:
        raise _bundle.BundleError(model_message(exc)) from None


# ---- choices checked, not clamped (SKIN_TONES: options.py)
def check_skin_tone(index) -> int:
    """A skin-tone number, or ValueError naming the value and the range (never clamped)."""
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or \
            not 0 <= int(index) < SKIN_TONES:
        raise ValueError(f"skin tone {index!r} does not exist: the tones are numbered "
                         f"0..{SKIN_TONES - 1}")
    return int(index)


def template_mesh_problem(name: str, obj_type: str, n_vertices: int, n_polygons: int,
                          template_vertices: int, template_triangles: int) -> str | None:
    """Why an object cannot be a cartoon face (cheap: counts only; Make Cartoon checks the
    triangles themselves), or None."""
    if obj_type != 'MESH':
        return (f"'{name}' is not a mesh: choose a cartoon face made from FaceSketch's face "
                "(Cartoon > Import or New)")
    if n_vertices != template_vertices or n_polygons != template_triangles:
        return (f"'{name}' is not on the topology of FaceSketch's face (it has {n_vertices} "
                f"vertices and {n_polygons} faces, FaceSketch's face {template_vertices} and "
                f"{template_triangles}): choose one made with Cartoon > Import or New")
    return None


# ---- Refine: starting from the landmarks
#: Refine starts from the landmarks as they are when their median distance to the face the
#: detector finds in the ink is within this fraction of that face's size (its landmarks'
#: larger extent); the search's capture range on the held-out sketches is about 5-6%.
REFINE_CAPTURE = 0.05


@dataclass
class RefineStart:
    points: np.ndarray        # 83 x 2 pixels to start the search from
    moved_px: float           # median distance the landmarks were moved first (0: not moved)
    distance_px: float        # median distance from the landmarks to the ink's face


def refine_start(points, placed, ink_points, ink_low_confidence: bool) -> RefineStart:
    """Where Refine starts. Landmarks close to the face found in the ink start as they are.
    Far ones (e.g. Place Landmarks' average face, which is drawn at a fixed size in the middle)
    are first scaled and moved as a whole onto the ink's face, keeping their shape; the search
    then snaps them. Far landmarks and an unsure ink face: ValueError saying what to do."""
    p = np.asarray(points, np.float64).reshape(-1, 2)
    q = np.asarray(ink_points, np.float64).reshape(-1, 2)
    use = np.asarray(placed, bool) & np.isfinite(p).all(axis=1)
    if use.sum() < 3:
        raise ValueError("Refine needs at least 3 placed landmarks: place or drag them first, or "
                         "use Detect Landmarks")
    size = float(np.max(q.max(axis=0) - q.min(axis=0)))
    d = float(np.median(np.linalg.norm(p[use] - q[use], axis=1)))
    if d <= REFINE_CAPTURE * size:
        return RefineStart(p, 0.0, d)
    if ink_low_confidence:
        raise ValueError(f"the landmarks are {d:.0f} px from the face in the sketch, too far to "
                         f"refine (at most {REFINE_CAPTURE * size:.0f} px), and the face is not "
                         "clear enough to move them there: drag them roughly onto the drawing "
                         "first, then Refine")
    s, t, _ = fit_scale_translation_2d(p[use], q[use])
    moved = s * p + t
    return RefineStart(moved, float(np.median(np.linalg.norm(moved[use] - p[use], axis=1))), d)


# ---- throttling
class Throttle:
    """At most one run per ``interval`` seconds; ``settle`` seconds of quiet means the drag
    ended. The clock is injectable for tests."""

    def __init__(self, interval: float = 0.04, settle: float = 0.5, clock=time.perf_counter):
        self.interval = interval
        self.settle = settle
        self.clock = clock
        self.pending = False        # a change not yet solved
        self.stale_texture = False  # solved since the last texture synthesis
        self.last_run = -math.inf
        self.last_change = -math.inf

    def request(self) -> None:
        self.pending = True
        self.last_change = self.clock()

    def due(self) -> bool:
        return self.pending and self.clock() - self.last_run >= self.interval

    def ran(self) -> None:
        self.pending = False
        self.stale_texture = True
        self.last_run = self.clock()

    def settled(self) -> bool:
        return (not self.pending and self.stale_texture
                and self.clock() - self.last_change >= self.settle)

    def textured(self) -> None:
        self.stale_texture = False

    def next_delay(self) -> float | None:
        """Seconds until the timer should run again (None: stop it)."""
        now = self.clock()
        if self.pending:
            return max(0.0, self.interval - (now - self.last_run))
        if self.stale_texture:
            return max(0.0, self.settle - (now - self.last_change))
        return None


def median_ms(samples) -> float:
    s = sorted(samples)
    n = len(s)
    return float(s[n // 2] if n % 2 else (s[n // 2 - 1] + s[n // 2]) / 2.0) * 1000.0


# ---- landmark names by position (the key stays ``fs_index``; landmarks83.json's ids are kept
# in ``fs_name``). Blender's convention: .L is the subject's left (+X, the image's right side).
def _eye(side):
    return (f"eye.corner.outer.{side}", f"eye.upper.{side}.3", f"eye.upper.{side}.2",
            f"eye.upper.{side}.1", f"eye.corner.inner.{side}", f"eye.lower.{side}.1",
            f"eye.lower.{side}.2", f"eye.lower.{side}.3")


def _brow(side):
    return (f"brow.end.outer.{side}", f"brow.upper.{side}.3", f"brow.upper.{side}.2",
            f"brow.upper.{side}.1", f"brow.end.inner.{side}") + tuple(
        f"brow.lower.{side}.{k}" for k in range(1, 6))


LANDMARK_NAMES = (
    _eye("L") + _eye("R") + _brow("L") + _brow("R")
    + ("nose.bridge.R.1", "nose.bridge.R.2", "nose.bridge.R.3", "nose.wing.R", "nose.nostril.R",
       "nose.base", "nose.nostril.L", "nose.wing.L", "nose.bridge.L.3", "nose.bridge.L.2",
       "nose.bridge.L.1", "nose.tip")
    + ("mouth.corner.R", "mouth.outer.upper.R.2", "mouth.outer.upper.R.1", "mouth.outer.upper.mid",
       "mouth.outer.upper.L.1", "mouth.outer.upper.L.2", "mouth.corner.L",
       "mouth.outer.lower.L.2", "mouth.outer.lower.L.1", "mouth.outer.lower.mid",
       "mouth.outer.lower.R.1", "mouth.outer.lower.R.2",
       "mouth.inner.corner.R", "mouth.inner.upper.R", "mouth.inner.upper.mid",
       "mouth.inner.upper.L", "mouth.inner.corner.L", "mouth.inner.lower.L",
       "mouth.inner.lower.mid", "mouth.inner.lower.R")
    + tuple(f"outline.R.{k}" for k in range(7, 0, -1)) + ("outline.chin",)
    + tuple(f"outline.L.{k}" for k in range(1, 8)))
assert len(LANDMARK_NAMES) == 83 and len(set(LANDMARK_NAMES)) == 83


def landmark_name(index: int) -> str:
    """The positional name of landmark ``index`` (e.g. ``mouth.outer.upper.L.2``)."""
    return LANDMARK_NAMES[index]


def mirror_name(name: str) -> str:
    """The name of the mirror partner: .L <-> .R (midline names are their own partner)."""
    parts = name.split(".")
    return ".".join({"L": "R", "R": "L"}.get(p, p) for p in parts)


# ---- imported sketch size limits (as the CLI: detect.MAX_SIDE per side, images.MAX_SAMPLES)
def check_sketch_header(path) -> tuple[int, int] | None:
    """(width, height) from the image file's header, ValueError when it is over the CLI's
    limits; None when this installation cannot read the header (the size is then checked on
    the loaded image by ``check_image_size``)."""
    from . import images

    try:
        w, h, c = images.read_image_size(str(path))
    except ValueError as exc:
        if "reads PNG only" in str(exc):
            return None
        raise
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the image header ({exc})") from None
    check_sketch_limits(path, w, h, c)
    return int(w), int(h)


def check_sketch_limits(path, w: int, h: int, c: int = 1) -> None:
    from . import images
    from .detect import MAX_SIDE

    if max(w, h) > MAX_SIDE or w * h * c > images.MAX_SAMPLES:
        raise ValueError(f"{path}: the sketch is {w}x{h} pixels; at most {MAX_SIDE} pixels per "
                         f"side and {images.MAX_SAMPLES} samples (width x height x channels) are "
                         "accepted: scale it down first")


# ---- what the panel says about live update
def live_status(live_update: bool, has_face: bool, model_loaded: bool,
                has_cartoon: bool = False, cartoon_follows: bool = True) -> tuple[str, str] | None:
    """(text, icon) for the Reconstruct panel, or None when there is nothing to say."""
    if not live_update:
        return None
    if not has_face:
        return ("Press Reconstruct to start live update", 'INFO')
    if not model_loaded:
        return ("Live update paused: press Reconstruct", 'ERROR')
    if has_cartoon:
        return (("The cartoon follows when you stop dragging" if cartoon_follows else
                 "The cartoon does not follow: Make Cartoon again"), 'INFO')
    return ("Live: drag a landmark", 'CHECKMARK')
