"""ICT-FaceKit's 57 expression blendshapes on FaceSketch's face and full hm08 head.

Model-build time (:func:`facesketch.building.expression_table.build_expression_table`, numpy +
scipy; its parameters ``LOWER_LID_SHARE``, ``LID_RADIUS_MM``, ``HEAD_FADE_START_MM``,
``HEAD_RADIUS_MM``, ``HELPER_NEIGHBOURS`` live there) and runtime (this module, numpy only: it
runs inside Blender's Python).

Build (all in the template/model frame: mm, +Y up, face toward +Z; rows = any requested list of
hm08 base-mesh vertices):

1. **Face** (the template's hm08 vertices): ICT's deltas (cm) through the project's ICT ->
   template registration, :meth:`facesketch.building.ict.IctTransfer.transfer_delta` (closest-point
   interpolation, harmonic extension over the uncovered eye/mouth rims, similarity scale and
   rotation). Pass the ``IctTransfer`` that ``build-model`` computed (``dataset.build`` calls
   :func:`~facesketch.building.ict.register_ict` once); without one it is recomputed (~2 s).
2. **Lid contact** (eyeBlink_L/R). The template's eyes are more open than ICT's (12.5 vs ~9 mm
   at mid-lid), so the transferred blink leaves ~30 % of the opening. A contact correction
   (linear in the closed-pose positions) closes it: the lid margin is the edge loop through the 8 lid landmarks; each
   margin vertex is paired with the point at the same arc-length fraction on the opposite lid;
   the upper lid takes ``1 - LOWER_LID_SHARE`` of the remaining gap and the lower lid the rest;
   the margin corrections are carried over the lid by a harmonic extension (combinatorial
   Laplacian: it depends on the topology only) that is 0 beyond ``LID_RADIUS_MM`` of the
   margin. The same operator is stored in the table so :func:`for_face` re-closes the lids of
   any face on the template topology.
3. **Head** (hm08 body vertices outside the template: scalp, neck, ears, the mouth cavity and
   eye sockets). The hm08 head within ``HEAD_RADIUS_MM`` (edge-path distance) of the template is
   registered to ICT's skin (face area, head and neck, mouth socket: ICT polygons [0:13226],
   so the mouth cavity's floor follows the jaw) by the same
   non-rigid ICP as the face (:func:`facesketch.building.ict._nonrigid_fit`), the template vertices
   pinned to their own fitted positions. Covered vertices (closest point < 5 mm, normals agree,
   not on ICT's boundary) take ICT's deltas there; the rest get the harmonic extension with
   the template's and covered values as boundary values. Everything outside the template is
   then multiplied by a smoothstep fade in the distance to the template: 1 up to
   ``HEAD_FADE_START_MM``, exactly 0 from ``HEAD_RADIUS_MM`` on, so the back of the head, the
   shoulders and the body never move.
4. **Parts** (hm08 helper geometry the proxies are fitted to): each ICT part's motion is fitted by
   least squares as an affine field ``d(p) = A p + b`` (exact for the rigid motions of the jaw
   and the eyes) and applied about the matching hm08 helper's own centre:
   helper-l/r-eye (and the joint-l/r-eye cubes) <- ICT's left/right sclera (centres by sphere
   fits), helper-upper-teeth <- ICT's upper teeth, helper-lower-teeth and
   helper-tongue <- ICT's lower teeth (so both follow jawOpen). The eyelash helpers and every
   other helper follow the 4 nearest hm08 body vertices (inverse-distance weights); the other
   joint cubes stay still. (ICT's eyeLook* shapes move the lids only, never the eyeballs: eye
   rotation is left to a rig.)
5. **Symmetry.** Outside the template, every row is averaged with the mirror image
   (``hm08.mirror``, x negated) of its mirror expression (:func:`mirror_name`), so the head,
   mouth cavity and parts are exactly L/R symmetric; their residual asymmetry (up to 1.7 mm
   inside the mouth for cheekPuff) was the head registration's, not ICT's. The face rows keep
   ICT's own small asymmetry (at most 0.62 mm between an _L/_R pair).

Every step except the lid contact is linear in ICT's delta. The table stores only the non-zero
rows, as float16 (|error| <= 0.02 mm for the 42 mm of jawOpen): see :func:`save_table`.

:func:`for_face` adapts a table to a reconstructed face: deltas scaled by the face's size
relative to the template (RMS distance of its face rows from their centroid), then the lid
contact re-applied on the new face. Use it for every reconstructed face: with the template's
deltas as they are, eyeBlink closes held-out eyes by as little as 27 %; with it, >= 84 %. No
per-vertex rotation: reconstructed faces are in the template's frame and pose, and their local
frames differ from the template's by a few degrees. The lid operators are kept only when the
table's rows hold every template vertex.
"""

from __future__ import annotations

import io
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import safeio as _safeio

FORMAT = "facesketch.expressions"
VERSION = 1
N_EXPRESSIONS = 57
#: Largest |delta| (mm) a valid table may hold (ICT's largest, jawOpen, is ~42 mm).
MAX_DELTA_MM = 200.0
#: Largest uncompressed member of a table file (bytes), checked before anything is read.
MAX_MEMBER_BYTES = 256 << 20
#: hm08 vertex indices are below this: the base mesh's vertex count (so a crafted table cannot make
#: the loader allocate more than 57 x 19158 x 3 floats, 13 MB).
MAX_HM08_VERTICES = 19158

#: hm08 body vertices are [0, 13380); helpers and joint cubes follow (basemesh_vertex_groups).
HM08_BODY_VERTICES = 13380
#: The 8 lid landmarks of each eye (landmarks83 layout: 0 outer corner, 1..3 upper lid,
#: 4 inner corner, 5..7 lower lid).
EYE_REGIONS = {"L": "eye_left", "R": "eye_right"}

_LID_KEYS = ("rows", "margin", "partner", "partner_w", "share", "ext")


@dataclass
class LidOperator:
    """The lid-contact correction of one eye, in the table's row indices.

    ``margin`` [M] rows of the lid margin loop; ``partner`` [M, 2] rows and ``partner_w`` [M]
    the weight of ``partner[:, 0]``: each margin vertex's point on the opposite lid; ``share``
    [M] the fraction of the gap that vertex moves; ``rows`` [R] the rows the correction reaches
    and ``ext`` [R, M] the harmonic extension of the margin corrections onto them.
    """

    rows: np.ndarray
    margin: np.ndarray
    partner: np.ndarray
    partner_w: np.ndarray
    share: np.ndarray
    ext: np.ndarray

    def correction(self, closed: np.ndarray) -> np.ndarray:
        """[R, 3] displacement that closes the lid given the closed-pose positions (V by 3)."""
        p = closed[self.margin]
        q = (self.partner_w[:, None] * closed[self.partner[:, 0]]
             + (1.0 - self.partner_w[:, None]) * closed[self.partner[:, 1]])
        return self.ext @ (self.share[:, None] * (q - p))


@dataclass
class ExpressionTable:
    """``names`` [57] ARKit-style names (ICT's order); ``deltas`` float32 [57, V, 3] mm, model
    frame, row k = hm08 vertex ``hm08_vertices[k]``; ``neutral`` float32 [V, 3] the rows'
    positions on the unmorphed base mesh (model frame) the deltas were made for; ``face_rows``
    the rows that are template vertices; ``lids`` the lid-contact operators (``"L"``, ``"R"``;
    absent when the rows do not hold the whole lid)."""

    names: list
    deltas: np.ndarray
    hm08_vertices: np.ndarray
    neutral: np.ndarray
    face_rows: np.ndarray
    lids: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)

    def index(self, name: str) -> int:
        return self.names.index(name)


# ---------------------------------------------------------------------------------------------
# build (numpy + scipy)


def mirror_name(name: str) -> str:
    """The expression that mirrors ``name``: ``_L`` <-> ``_R``, ``jawLeft`` <-> ``jawRight``,
    ``mouthLeft`` <-> ``mouthRight``; a symmetric expression mirrors itself."""
    for a, b in (("_L", "_R"), ("_R", "_L")):
        if name.endswith(a):
            return name[: -len(a)] + b
    for a, b in (("Left", "Right"), ("Right", "Left")):
        if name.endswith(a):
            return name[: -len(a)] + b
    return name


# ---------------------------------------------------------------------------------------------
# runtime (numpy only)


def for_face(table: ExpressionTable, neutral_vertices, face_vertices) -> np.ndarray:
    """The table's deltas adapted to a face: float32 [57, V, 3] mm.

    ``neutral_vertices`` [V, 3]: the rows' positions the table was made for (``table.neutral``
    when None); ``face_vertices`` [V, 3]: the same rows on the reconstructed face / head. The
    deltas are scaled by the face's size over the neutral's (RMS distance of the face rows from
    their centroid), then the lids of eyeBlink_L/R are re-closed on the new face."""
    neutral = table.neutral if neutral_vertices is None else neutral_vertices
    neutral = np.asarray(neutral, np.float64)
    face = np.asarray(face_vertices, np.float64)
    v = table.deltas.shape[1]
    if neutral.shape != (v, 3) or face.shape != (v, 3):
        raise ValueError(f"neutral and face vertices must be {v} by 3, got {neutral.shape} and "
                         f"{face.shape}")
    if not (np.isfinite(neutral).all() and np.isfinite(face).all()):
        raise ValueError("neutral and face vertices must be finite")
    rows = table.face_rows if len(table.face_rows) >= 3 else np.arange(v)

    def size(p):
        q = p[rows]
        return float(np.sqrt(((q - q.mean(0)) ** 2).sum(1).mean()))

    s0 = size(neutral)
    if s0 <= 0:
        raise ValueError("neutral vertices are degenerate")
    scale = size(face) / s0
    out = table.deltas.astype(np.float64) * scale
    for side, op in table.lids.items():
        name = f"eyeBlink_{side}"
        if name in table.names:
            k = table.names.index(name)
            out[k, op.rows] += op.correction(face + out[k])
    return out.astype(np.float32)


def _npz_bytes(arrays: dict) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def save_table(path: os.PathLike | str, table: ExpressionTable) -> None:
    """Write the table atomically as an ``.npz`` (no pickles): ``format``, ``version``,
    ``names`` (fixed-width unicode), ``hm08_vertices`` int32, ``neutral`` float32, ``face_rows``,
    ``rows`` (the non-zero rows, int32) with ``deltas`` float16 [57, len(rows), 3], and the lid
    operators (``lid_<side>_<key>``)."""
    d = np.asarray(table.deltas, np.float32)
    nz = np.flatnonzero(np.abs(d).max(axis=(0, 2)) > 0)
    arrays = {"format": np.array(FORMAT), "version": np.array(VERSION, np.int32),
              "names": np.array([str(n) for n in table.names]),
              "hm08_vertices": np.asarray(table.hm08_vertices, np.int32),
              "neutral": np.asarray(table.neutral, np.float32),
              "face_rows": np.asarray(table.face_rows, np.int32),
              "rows": nz.astype(np.int32), "deltas": d[:, nz].astype(np.float16),
              "lids": np.array(sorted(table.lids))}
    for side, op in table.lids.items():
        for key in _LID_KEYS:
            val = getattr(op, key)
            arrays[f"lid_{side}_{key}"] = (np.asarray(val, np.int32) if key in (
                "rows", "margin", "partner") else np.asarray(val, np.float32))
    _safeio.write_bytes(path, _npz_bytes(arrays))


def load_table(path: os.PathLike | str) -> ExpressionTable:
    """Read and validate a table written by :func:`save_table`; any violation raises
    ``ValueError`` naming the file."""
    p = Path(path)

    def bad(why: str):
        return ValueError(f"{p}: not a valid FaceSketch expression table ({why})")

    try:
        with zipfile.ZipFile(p) as zf:
            for info in zf.infolist():
                if info.file_size > MAX_MEMBER_BYTES:
                    raise bad(f"member {info.filename!r} is too large")
        npz = np.load(p, allow_pickle=False)
    except ValueError as exc:
        if str(exc).startswith(str(p)):
            raise
        raise bad(str(exc)) from None
    except (OSError, zipfile.BadZipFile, EOFError, RuntimeError, KeyError,
            NotImplementedError) as exc:
        raise bad(f"cannot read it: {exc}") from None
    try:
        with npz:
            return _validate_table(npz, bad)
    except ValueError as exc:
        if str(exc).startswith(str(p)):
            raise
        raise bad(str(exc)) from None
    except (OSError, zipfile.BadZipFile, EOFError, RuntimeError, KeyError, TypeError,
            IndexError, NotImplementedError, OverflowError, MemoryError) as exc:
        raise bad(f"{type(exc).__name__}: {exc}") from None


def _get(npz, key, bad, kind, ndim):
    if key not in npz.files:
        raise bad(f"missing {key!r}")
    a = npz[key]
    if a.dtype.kind not in kind or a.ndim != ndim:
        raise bad(f"{key!r} has dtype {a.dtype} and {a.ndim} dimensions")
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        raise bad(f"{key!r} has non-finite values")
    return a


def _validate_table(npz, bad) -> ExpressionTable:
    fmt = _get(npz, "format", bad, "U", 0)
    if str(fmt) != FORMAT:
        raise bad(f"format {str(fmt)[:40]!r}, expected {FORMAT!r}")
    ver = _get(npz, "version", bad, "iu", 0)
    if int(ver) != VERSION:
        raise bad(f"version {int(ver)}, this FaceSketch reads version {VERSION}")
    names = [str(n) for n in _get(npz, "names", bad, "U", 1)]
    if len(names) != N_EXPRESSIONS:
        raise bad(f"{len(names)} names, expected {N_EXPRESSIONS}")
    if len(set(names)) != len(names):
        raise bad("duplicate expression names")
    if any(not n or len(n) > 64 or not n.isprintable() for n in names):
        raise bad("an expression name is empty, too long or not printable")
    hm08 = _get(npz, "hm08_vertices", bad, "iu", 1).astype(np.int64)
    v = len(hm08)
    if v == 0 or hm08.min() < 0 or hm08.max() >= MAX_HM08_VERTICES:
        raise bad("hm08_vertices empty or out of range")
    if len(np.unique(hm08)) != v:
        raise bad("duplicate hm08_vertices")
    neutral = _get(npz, "neutral", bad, "f", 2)
    if neutral.shape != (v, 3):
        raise bad(f"neutral has shape {neutral.shape}, expected ({v}, 3)")
    if np.abs(neutral).max() > 1e5:
        raise bad("neutral positions are not in millimetres")

    def index_array(key, ndim, n_max):
        a = _get(npz, key, bad, "iu", ndim).astype(np.int64)
        if a.size and (a.min() < 0 or a.max() >= n_max):
            raise bad(f"{key!r} indices out of range 0..{n_max - 1}")
        return a

    face_rows = index_array("face_rows", 1, v)
    rows = index_array("rows", 1, v)
    if len(np.unique(rows)) != len(rows):
        raise bad("duplicate rows")
    packed = _get(npz, "deltas", bad, "f", 3)
    if packed.shape != (N_EXPRESSIONS, len(rows), 3):
        raise bad(f"deltas has shape {packed.shape}, expected ({N_EXPRESSIONS}, {len(rows)}, 3)")
    if packed.size and np.abs(packed).max() > MAX_DELTA_MM:
        raise bad(f"a delta exceeds {MAX_DELTA_MM:g} mm")
    deltas = np.zeros((N_EXPRESSIONS, v, 3), np.float32)
    deltas[:, rows] = packed
    lids = {}
    sides = [str(s) for s in _get(npz, "lids", bad, "U", 1)]
    for side in sides:
        if side not in EYE_REGIONS or sides.count(side) > 1:
            raise bad(f"unknown lid {side!r}")
        op_rows = index_array(f"lid_{side}_rows", 1, v)
        margin = index_array(f"lid_{side}_margin", 1, v)
        m = len(margin)
        partner = index_array(f"lid_{side}_partner", 2, v)
        pw = _get(npz, f"lid_{side}_partner_w", bad, "f", 1).astype(np.float64)
        share = _get(npz, f"lid_{side}_share", bad, "f", 1).astype(np.float64)
        ext = _get(npz, f"lid_{side}_ext", bad, "f", 2).astype(np.float64)
        if (partner.shape != (m, 2) or pw.shape != (m,) or share.shape != (m,)
                or ext.shape != (len(op_rows), m)):
            raise bad(f"lid {side} arrays have inconsistent shapes")
        if ((pw < 0) | (pw > 1) | (share < 0) | (share > 1)).any() or np.abs(ext).max(
                initial=0.0) > 1.0 + 1e-3:
            raise bad(f"lid {side} weights out of range")
        lids[side] = LidOperator(rows=op_rows, margin=margin, partner=partner, partner_w=pw,
                                 share=share, ext=ext)
    return ExpressionTable(names=names, deltas=deltas, hm08_vertices=hm08,
                           neutral=neutral.astype(np.float32), face_rows=face_rows, lids=lids)


def _npz_deltas(path, names, arrays: dict) -> bytes:
    """An npz of ``names`` (fixed-width unicode, readable by ``numpy.load`` without
    ``allow_pickle``) and each of ``arrays`` as float32 [len(names), V, 3], checked."""
    names = [str(n) for n in names]
    if len(set(names)) != len(names) or any(not n for n in names):
        raise ValueError(f"{path}: expression names must be unique and non-empty")
    out = {}
    for key, deltas in arrays.items():
        d = np.asarray(deltas, np.float32)
        if d.ndim != 3 or d.shape[0] != len(names) or d.shape[2] != 3:
            raise ValueError(f"{path}: {key} must be [{len(names)}, V, 3], got {d.shape}")
        if not np.isfinite(d).all():
            raise ValueError(f"{path}: {key} must be finite")
        out[key] = d
    buf = io.BytesIO()
    np.savez(buf, names=np.array(names, dtype=f"<U{max([len(n) for n in names] + [1])}"),
             **out)
    return buf.getvalue()


def write_npz(path: os.PathLike | str, names, deltas) -> None:
    """Write INTERFACE.md's ``expressions.npz`` atomically: ``names`` and ``deltas`` float32
    [len(names), V, 3] mm."""
    _safeio.write_bytes(path, _npz_deltas(path, names, {"deltas": deltas}))


def write_parts_npz(path: os.PathLike | str, names, deltas_by_kind: dict) -> None:
    """Write ``parts/expressions.npz`` atomically: ``names`` (as in ``expressions.npz``) and
    one float32 [len(names), V_part, 3] mm array per part kind (``eyes``, ``eyebrows``,
    ``eyelashes``, ``teeth``, ``tongue``), in ``parts/<kind>.obj``'s vertex order."""
    if "names" in deltas_by_kind:
        raise ValueError(f"{path}: 'names' is not a part kind")
    _safeio.write_bytes(path, _npz_deltas(path, names, deltas_by_kind))


# ---------------------------------------------------------------------------------------------
# figure (optional; needs matplotlib, imported lazily)


def render_figure(table: ExpressionTable, quads: np.ndarray, path: os.PathLike | str,
                  shapes=("eyeBlink_L", "jawOpen", "mouthSmile_L"), weight: float = 1.0,
                  eye_box=(8.0, 58.0, 8.0, 45.0)) -> None:
    """Front and side views of the neutral rows and ``shapes`` at ``weight`` (flat-shaded
    matplotlib polygons, painter's order), tinted by displacement magnitude (> 0.5 mm), and a
    close-up of the left eye (``eye_box`` = x0, x1, y0, y1 mm; None: no close-up). ``quads``:
    hm08 polygons (#Q by 4, hm08 indices); those with every corner in the table are drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    row = -np.ones(int(max(table.hm08_vertices.max(), np.asarray(quads).max())) + 1, np.int64)
    row[table.hm08_vertices] = np.arange(len(table.hm08_vertices))
    q = row[np.asarray(quads)]
    q = q[(q >= 0).all(1)]
    tris = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    neutral = table.neutral.astype(np.float64)
    cols = [("neutral", np.zeros_like(neutral))] + [
        (f"{n} x {weight:g}", weight * table.deltas[table.index(n)].astype(np.float64))
        for n in shapes]
    vmax = max(float(np.linalg.norm(d, axis=1).max()) for _, d in cols[1:]) or 1.0
    views = ("front", "side") + (("eye",) if eye_box is not None else ())
    fig, axes = plt.subplots(len(views), len(cols), figsize=(4.2 * len(cols), 4.5 * len(views)))
    cmap = matplotlib.colormaps["viridis"]
    for j, (title, d) in enumerate(cols):
        v = neutral + d
        mag = np.linalg.norm(d, axis=1)
        for i, view in enumerate(views):
            ax = axes[i, j]
            if view in ("front", "eye"):
                p2, depth, light = v[:, [0, 1]], v[:, 2], np.array([0.3, 0.4, 1.0])
            else:  # from the subject's left (+X), the face looks to the right of the image
                p2, depth, light = v[:, [2, 1]], v[:, 0], np.array([1.0, 0.4, 0.3])
            light = light / np.linalg.norm(light)
            n = np.cross(v[tris[:, 1]] - v[tris[:, 0]], v[tris[:, 2]] - v[tris[:, 0]])
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
            shade = 0.25 + 0.75 * np.abs(n @ light)
            order = np.argsort(depth[tris].mean(1))
            c = np.asarray(cmap(np.clip(mag[tris].mean(1) / vmax, 0, 1)))[:, :3]
            base = np.where((mag[tris].mean(1) > 0.5)[:, None], 0.45 * c + 0.55 * 0.85, 0.85)
            fc = np.clip(base * shade[:, None], 0, 1)[order]
            ax.add_collection(PolyCollection(p2[tris[order]], facecolors=fc, edgecolors=(
                (0.2, 0.2, 0.2, 0.35) if view == "eye" else "none"), linewidths=0.3))
            ax.autoscale_view()
            if view == "eye":
                ax.set_xlim(eye_box[0], eye_box[1])
                ax.set_ylim(eye_box[2], eye_box[3])
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(f"{title}\nmax {mag.max():.1f} mm", fontsize=10)
    fig.suptitle("FaceSketch expressions (ICT-FaceKit transferred); tint = |delta|, "
                 f"viridis 0..{vmax:.0f} mm", fontsize=10)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
