"""Automatic landmark detection on sketch images (Active Shape Model), bpy-free.

The detector is the native ``LandmarkDetector`` (C++): a Procrustes-aligned PCA shape model of
the 83 points, normalised gradient-profile models along the contour normals at 3 resolutions,
search from coarse to fine with the shape held within ±3σ, initialised from the extent of the
ink (or from initial points, e.g. the user's empties). It is trained at model-build time
(:mod:`facesketch.building.detector_training`), from sketches the project renders itself
(:mod:`facesketch.building.sketches`), and stored in the model file (section ``detector.``,
versioned with it).

Output: a landmark file (INTERFACE.md) without a camera (the README's defaults apply) plus a
``"detection"`` object: method, confidence 0..1, ``low_confidence`` flag, per-level iterations,
the ink box and the timings. A low-confidence result is still written (the user is expected to
adjust the points) but flagged; a picture that is not a line drawing at all is refused.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from . import landmark_file as _lf
from . import native as _native
from . import options as _options
from . import bundle as _bundle
from . import images as _images
from . import safeio as _safeio



def image_sides() -> tuple[int, int]:
    """(min, max) pixels per side that detection accepts (see the README): the C++ core's
    kMinDetectImageSide and kMaxDetectImageSide, read from the compiled module."""
    return _options.native_limits()["detect_image_side"]


def __getattr__(name):
    """``MIN_SIDE`` and ``MAX_SIDE`` (image_sides), read from the core on first use."""
    if name in ("MIN_SIDE", "MAX_SIDE"):
        return image_sides()[name == "MAX_SIDE"]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: Below this confidence the result carries ``"low_confidence": true``.
LOW_CONFIDENCE = 0.75
#: Files larger than this are refused before decoding (a sketch PNG is far smaller).
MAX_FILE_BYTES = 256 * 1024 * 1024


class DetectorMissing(RuntimeError):
    """The model file carries no trained detector."""


# ------------------------------------------------------------------------------- detection
class Detector:
    """A loaded detector (the model file is read once)."""

    def __init__(self, model: os.PathLike | str | None = None, statistical_model=None):
        self.fs = _native.load()
        self.model_file = None
        bundle = None
        if statistical_model is None:
            p = _bundle.resolve(model)
            # A bare model file (model building, tests) or a bundle / a model directory.
            if p.suffix == ".fsm" and p.is_file():
                self.model_file = p
            else:
                bundle = _bundle.ModelBundle.open(p)
                self.model_file = bundle.model_file
        m = statistical_model or self.fs.load_statistical_model(
            str(self.model_file), groups=[], vertex_pca=False, detector=True)
        if bundle is not None:
            bundle.check_model(m)
        if not m.has_detector:
            raise DetectorMissing(
                f"{self.model_file or 'the model'}: the model has no landmark detector; rebuild it "
                "with tools/facesketch build-model (Blender is needed to render its training "
                "sketches)")
        self.native = self.fs.LandmarkDetector(m.detector)
        self.num_landmarks = int(m.detector.num_landmarks)

    def detect(self, image_path: os.PathLike | str, initial: np.ndarray | None = None,
               observed: np.ndarray | None = None,
               initial_size: tuple[int, int] | None = None, initial_source: str = "") -> dict:
        """Landmark document for the sketch at ``image_path`` (raises ValueError on bad input).
        ``initial_size`` (width, height): the image the initial points were placed on, which
        must be this one's size (``initial_source`` names them in the error)."""
        path = _safeio.check_input_file(image_path, "image file", MAX_FILE_BYTES)
        t0 = time.perf_counter()
        try:
            w, h, _ = _images.read_image_size(path)  # the header only: refuse before decoding
            check_size(w, h, str(path))
            if initial_size is not None and tuple(initial_size) != (w, h):
                raise ValueError(f"{initial_source}: the initial landmarks are for a "
                                 f"{initial_size[0]}x{initial_size[1]} image, {path.name} is "
                                 f"{w}x{h}")
            img = _images.read_image(path)
        except RuntimeError as exc:  # facesketch Error: missing, not an image, undecodable
            raise ValueError(str(exc)) from None
        doc = self.detect_pixels(img, path.name, initial, observed)
        t = doc["detection"]["timings_ms"]
        t["read"] = round(1e3 * (time.perf_counter() - t0) - t["search"], 2)
        t["total"] = round(t["read"] + t["search"], 2)
        return doc

    def search_cost(self, r) -> float:
        """A result's profile cost: the mean of 1 − fit_weight over its points (profile cost
        over the training 90th percentile, ink support), as the native multi-start compares."""
        fw = self.native.fit_weight
        return 1.0 - float(np.mean([fw(float(c), int(k))
                                    for c, k in zip(r.point_cost, r.ink_support)]))

    def _template_detect(self, img: np.ndarray, flat: np.ndarray | None, kwargs: dict):
        """The search from template_start's placement (None without one), on the flattened
        picture when there is one."""
        q = template_start(self.native.model, img, flat=flat)
        pixels = img if flat is None else flat
        if q is None:
            return None
        try:
            r = self.native.detect(np.ascontiguousarray(pixels, np.float32),
                                   initial=np.ascontiguousarray(q, float),
                                   observed=[True] * self.num_landmarks,
                                   low_confidence_threshold=kwargs["low_confidence_threshold"])
        except ValueError:
            return None
        return r

    def detect_pixels(self, img: np.ndarray, name: str, initial: np.ndarray | None = None,
                      observed: np.ndarray | None = None) -> dict:
        """Landmark document for an H x W [x C] float image (0..1, top row first, an alpha
        channel composited over white); ``name`` is the ``image.path`` written and the prefix
        of error messages."""
        img = np.asarray(img, np.float32)
        h, w = img.shape[:2]
        check_size(w, h, name)
        kwargs = {"low_confidence_threshold": LOW_CONFIDENCE}
        if initial is not None:
            init = np.asarray(initial, float).reshape(self.num_landmarks, 2)
            obs = (np.isfinite(init).all(axis=1) if observed is None
                   else np.asarray(observed, bool) & np.isfinite(init).all(axis=1))
            kwargs.update(initial=np.ascontiguousarray(np.nan_to_num(init)),
                          observed=[bool(o) for o in obs])
        t1 = time.perf_counter()
        start = "points" if initial is not None else "ink"
        try:
            r = self.native.detect(img, **kwargs)
            low = bool(r.low_confidence)
            if low and initial is None:
                # a doubtful result from the ink box: try again on the picture with its paper
                # flattened (toned paper, shading and scan gradients no longer count as ink,
                # so the ink box is the drawing's), keep the more confident result
                flat = flatten_paper(img)
                r2 = None
                if flat is not None:  # None: the paper is white already, nothing would change
                    try:
                        r2 = self.native.detect(flat, **kwargs)
                    except ValueError:  # e.g. nothing left that reads as ink
                        pass
                if r2 is not None and r2.confidence > r.confidence + 1e-9:
                    r, start, low = r2, "ink (flattened paper)", bool(r2.low_confidence)
                if low:
                    # still doubtful: start from where the mean face's contours best match
                    # the whole picture's ink (hair, a neck or scan noise move the ink box)
                    # kept when its profile cost is lower by START_MARGIN (confidence, the
                    # share of inked landmarks on ink, is high anywhere in hair); a further
                    # guess, it counts as confident only RETRY_MARGIN above the threshold
                    r3 = self._template_detect(img, flat, kwargs)
                    if (r3 is not None
                            and self.search_cost(r3) < self.search_cost(r) - START_MARGIN):
                        r, start = r3, "whole-image template"
                        low = bool(r.confidence < LOW_CONFIDENCE + RETRY_MARGIN)
        except ValueError as exc:
            raise ValueError(f"{name}: {exc}") from None
        t2 = time.perf_counter()
        pts = np.asarray(r.points)
        if not np.isfinite(pts).all():
            raise ArithmeticError(f"{name}: the detector produced non-finite points")
        search = round(1e3 * (t2 - t1), 2)
        return {"format": _lf.FORMAT, "version": _lf.VERSION,
                "image": {"width": int(w), "height": int(h), "path": name},
                "points": [[round(float(x), 3), round(float(y), 3)] for x, y in pts],
                "detection": {
                    "method": "asm",
                    "confidence": round(float(r.confidence), 4),
                    "low_confidence": low,
                    "initialisation": start,
                    "iterations": [int(i) for i in r.iterations],
                    "ink_box": [round(float(v), 1) for v in r.ink_box],
                    "timings_ms": {"read": 0.0, "search": search, "total": search}}}


#: A result from a further start (template_start) counts as confident only this far above
#: LOW_CONFIDENCE (as the native search's alternative ink boxes: more guesses, more chances to
#: fit stray ink).
RETRY_MARGIN = 0.15
#: The template start replaces the result when its search_cost is lower by this much (the native
#: multi-start's margin between its starts).
START_MARGIN = 0.03

#: Paper at least this light everywhere counts as white (flatten_paper returns None).
FLAT_PAPER = 0.97


def flatten_paper(img: np.ndarray, blocks: int = 32) -> np.ndarray:
    """The luminance of an H x W [x C] picture (0..1; alpha over white) divided by its paper:
    the 90th percentile of each of about ``blocks`` x ``blocks`` tiles (a tile is mostly paper
    in a line drawing), the largest of each tile's 3 x 3 neighbours (a tile full of lines
    borrows its neighbours' paper), bilinearly interpolated between the tile centres. Returns
    an H x W float32 image in which the paper is 1 wherever its tone or lighting varies, or
    None when the paper is white already (every tile's paper ≥ FLAT_PAPER)."""
    a = np.asarray(img, np.float32)
    if a.ndim == 3:
        c = a.shape[2]
        lum = (a[..., 0] if c < 3 else
               0.2126 * a[..., 0] + 0.7152 * a[..., 1] + 0.0722 * a[..., 2])
        if c in (2, 4):
            al = np.clip(a[..., c - 1], 0, 1)
            lum = al * lum + (1 - al)
    else:
        lum = a
    lum = np.nan_to_num(lum, nan=1.0)
    h, w = lum.shape
    t = max(4, int(np.ceil(max(h, w) / blocks)))
    ny, nx = -(-h // t), -(-w // t)
    pad = np.pad(lum, ((0, ny * t - h), (0, nx * t - w)), mode="edge")
    tiles = pad.reshape(ny, t, nx, t).transpose(0, 2, 1, 3).reshape(ny, nx, t * t)
    paper = np.percentile(tiles, 90, axis=2)
    q = np.pad(paper, 1, mode="edge")
    paper = np.max([q[i:i + ny, j:j + nx] for i in range(3) for j in range(3)], axis=0)
    if paper.min() >= FLAT_PAPER:
        return None
    cy = (np.arange(ny) + 0.5) * t
    cx = (np.arange(nx) + 0.5) * t
    y = np.arange(h) + 0.5
    x = np.arange(w) + 0.5
    rows = np.stack([np.interp(y, cy, paper[:, j]) for j in range(nx)], axis=1)  # h by nx
    bg = np.stack([np.interp(x, cx, rows[i]) for i in range(h)], axis=0)
    return np.clip(lum / np.maximum(bg, 1e-3), 0.0, 1.0).astype(np.float32)


def check_size(width: int, height: int, where: str) -> None:
    """Refuse images the detector does not take (ValueError naming ``where``)."""
    min_side, max_side = image_sides()
    if min(width, height) < min_side or max(width, height) > max_side:
        raise ValueError(f"{where}: the image is {width}x{height} pixels; detection needs "
                         f"{min_side} to {max_side} pixels per side")


def write(doc: dict, out: os.PathLike | str, inputs=()) -> Path:
    """Write a detection document atomically (one point per line); ``image.path`` is made
    relative to the output file when possible. An output that is one of ``inputs`` is refused
    before anything is written."""
    out = Path(out)
    _lf.write_text_file(out, _lf.dumps(doc), inputs=inputs)
    return out


def relative_image_path(image: Path, out: Path) -> str:
    """The image's path as the landmark file beside ``out`` refers to it."""
    try:
        return os.path.relpath(image.resolve(), out.resolve().parent)
    except ValueError:  # another drive
        return str(image.resolve())


def detect_file(image: os.PathLike | str, out: os.PathLike | str | None = None,
                model: os.PathLike | str | None = None, initial: os.PathLike | str | None = None,
                detector: Detector | None = None) -> dict:
    """Detect in ``image``; with ``initial`` (a landmark file) start from its points; with
    ``out`` write the landmark file there."""
    if out is not None:  # refuse `--out SKETCH.png` before the (slow) detection
        from . import safeio

        safeio.check_not_input(safeio.resolve_output(out), [image, initial])
    det = detector or Detector(model)
    if initial is None:
        doc = det.detect(image)
    else:
        lf = _lf.read(initial)
        doc = det.detect(image, lf.points, lf.observed, (lf.width, lf.height), str(initial))
    if out is not None:
        doc["image"]["path"] = relative_image_path(Path(image), Path(out))
        write(doc, out, inputs=[image, initial])
    return doc


# ------------------------------------------------------------------------------- evaluation
def interocular(points: np.ndarray) -> float:
    """Distance between the eye centres (the means of each eye's 8 points)."""
    p = np.asarray(points, float)
    return float(np.linalg.norm(p[0:8].mean(axis=0) - p[8:16].mean(axis=0)))


# ------------------------------------------------------------------ a start from the whole image
#: Side of the coarse ink grid template_start matches on (cells along the longer image side).
TEMPLATE_GRID = 128
#: Face sizes tried (the mean shape's larger extent, a share of the longer image side).
TEMPLATE_SCALES = tuple(float(s) for s in np.geomspace(0.18, 0.95, 14))
#: A placement's score is its normalised cross-correlation × (its window's share of all the
#: picture's ink) ** this: a face holds most of a sketch's ink, a small look-alike (the mouth
#: and chin as a tiny face) little of it.
TEMPLATE_INK_POWER = 0.5


def _blur_cells(a: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur (σ in cells, zero outside) of a small 2-D array: separable shifted sums."""
    r = max(1, int(np.ceil(3 * sigma)))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    n, m = a.shape
    p = np.pad(a, r)
    rows = sum(k[i] * p[i:i + n, :] for i in range(2 * r + 1))
    return sum(k[i] * rows[:, i:i + m] for i in range(2 * r + 1))


_UNSET = object()


def ink_grid(img: np.ndarray, grid: int = TEMPLATE_GRID,
             flat=_UNSET) -> tuple[np.ndarray, float] | None:
    """(G_y by G_x share of ink pixels per cell, cell side in pixels) of a picture (H x W [x C],
    0..1), its paper flattened first: a pixel is ink when (paper − luminance) / contrast ≥ 0.35
    (paper: the median; contrast: to the 0.05 % darkest). Cells with less than 4 % ink (scan
    noise, grain) count as empty. None for a picture without contrast. ``flat``: what
    flatten_paper(img) returned when the caller has it already (None: the paper is white)."""
    if flat is _UNSET:
        flat = flatten_paper(img)
    lum = flat if flat is not None else _luminance(img)
    hist = np.bincount(np.clip(lum[::2, ::2] * 1023, 0, 1023).astype(np.int32).ravel(),
                       minlength=1024).cumsum()
    paper = (np.searchsorted(hist, 0.5 * hist[-1]) + 0.5) / 1024
    contrast = paper - (np.searchsorted(hist, max(1.0, 0.0005 * hist[-1])) + 0.5) / 1024
    if contrast < 0.1:
        return None
    h, w = lum.shape
    t = max(1, int(np.ceil(max(h, w) / grid)))
    ny, nx = -(-h // t), -(-w // t)
    pad = np.zeros((ny * t, nx * t), np.uint8)
    np.less_equal(lum, paper - 0.35 * contrast, out=pad[:h, :w].view(bool))
    d = pad.reshape(ny, t, nx, t).sum(axis=(1, 3), dtype=np.int32) / float(t * t)
    return np.where(d >= 0.04, np.minimum(d, 0.3), 0.0), float(t)


def _box_sum(a: np.ndarray, hy: int, hx: int) -> np.ndarray:
    """Sum of ``a`` over the (2hy+1) x (2hx+1) window centred at every cell (zero outside)."""
    p = np.pad(a, ((hy + 1, hy), (hx + 1, hx)))
    c = p.cumsum(0).cumsum(1)
    n, m = a.shape
    y1, x1 = slice(2 * hy + 1, 2 * hy + 1 + n), slice(2 * hx + 1, 2 * hx + 1 + m)
    return c[y1, x1] - c[:n, x1] - c[y1, :m] + c[:n, :m]


def _luminance(img: np.ndarray) -> np.ndarray:
    """H x W luminance of an H x W [x C] picture (0..1; alpha over white)."""
    a = np.nan_to_num(np.asarray(img, np.float32), nan=1.0)
    if a.ndim == 2:
        return a
    c = a.shape[2]
    lum = a[..., 0] if c < 3 else 0.2126 * a[..., 0] + 0.7152 * a[..., 1] + 0.0722 * a[..., 2]
    if c in (2, 4):
        al = np.clip(a[..., c - 1], 0, 1)
        lum = al * lum + (1 - al)
    return lum


def template_start(model, img: np.ndarray, flat=_UNSET) -> np.ndarray | None:
    """Initial points (#L by 2 pixels) from the whole picture, not its ink box (issue 15, item
    2): the mean shape (in the training pose's rotation) drawn as its contours into a coarse grid,
    blurred and made zero-mean over its box, is matched to the picture's (blurred) ink grid
    (ink_grid) at every position and TEMPLATE_SCALES face size; a placement scores its normalised
    cross-correlation × (its window's share of the ink) ** TEMPLATE_INK_POWER, its box at most a
    quarter outside the picture; the best placement's points.
    Hair, a neck or scan noise around the face do not move it the way they move the ink box.
    None when the picture has no contrast. ``flat``: as for ink_grid."""
    g = ink_grid(img, flat=flat)
    if g is None:
        return None
    d, cell = g
    d = _blur_cells(d, 0.8)
    ny, nx = d.shape
    nl = int(model.num_landmarks)
    x = np.asarray(model.shape.mean, float).reshape(nl, 2)
    th = float(model.pose_rotation)
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    x = x @ rot.T
    x = x - 0.5 * (x.min(0) + x.max(0))
    x /= (x.max(0) - x.min(0)).max()
    nb = np.asarray(model.neighbours, int)
    fd = np.fft.rfft2(d, s=(2 * ny, 2 * nx))
    d2 = d * d
    total = max(float(d.sum()), 1e-9)
    best = (-np.inf, None)
    for s in TEMPLATE_SCALES:
        size = s * max(nx, ny)
        q = x * size
        ext = np.ceil(0.5 * (q.max(0) - q.min(0))).astype(int) + 1  # half box (x, y)
        hx, hy = int(ext[0]), int(ext[1])
        if 2 * hx + 1 > nx or 2 * hy + 1 > ny:
            continue
        tpl = np.zeros((2 * hy + 1, 2 * hx + 1))
        u = np.linspace(0.0, 1.0, 16)[:, None, None]  # every contour segment i -> next neighbour
        seg = (1 - u) * q[None] + u * q[nb[:, 1]][None]
        tpl[np.rint(seg[..., 1]).astype(int) + hy, np.rint(seg[..., 0]).astype(int) + hx] = 1.0
        tpl = _blur_cells(tpl, 0.8)
        tpl -= tpl.mean()
        tn = float(np.linalg.norm(tpl))
        # correlation at every centre (cy, cx): sum over the window of d * tpl
        ft = np.fft.rfft2(tpl[::-1, ::-1], s=(2 * ny, 2 * nx))
        corr = np.fft.irfft2(fd * ft, s=(2 * ny, 2 * nx))[hy:hy + ny, hx:hx + nx]
        n = tpl.size
        s1, s2 = _box_sum(d, hy, hx), _box_sum(d2, hy, hx)
        var = np.maximum(s2 - s1 * s1 / n, 1e-9)
        ncc = corr / (tn * np.sqrt(var))
        # the whole face box inside the picture (a margin of a quarter of the box allowed)
        valid = np.zeros_like(ncc, bool)
        valid[max(0, hy // 2):ny - hy // 2, max(0, hx // 2):nx - hx // 2] = True
        ncc = ncc * np.clip(s1 / total, 0.0, 1.0) ** TEMPLATE_INK_POWER
        ncc = np.where(valid & (s1 > 0), ncc, -np.inf)
        k = int(np.argmax(ncc))
        if ncc.flat[k] > best[0]:
            cy, cx = divmod(k, nx)
            best = (float(ncc.flat[k]), (q + np.array([cx, cy]) + 0.5) * cell)
    return best[1]
