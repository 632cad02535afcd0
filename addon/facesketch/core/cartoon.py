"""Cartoon faces (paper sections 6.2 and 7.2): CS-faces and their surfaces. bpy-free.

A CS-face (cartoon style face) is an OBJ on the template topology — the template's vertex count
and triangles, as written by FaceSketch or exported from Blender without changing the topology —
plus its texture, found beside it: the file its .mtl names (map_Kd), else ``texture.png``,
``<stem>.png`` or ``face_texture.png``.

Surfaces: ``surface-only`` morphs the CS-face alone to the 3D landmarks (its deformation
gradients relative to the mean face are MeshIK's only example, so the solve is linear);
``blend`` is Eq. 5: the human eigen-surfaces and the CS-face together, per-triangle targets
(1 - w) A_human(c) + w A_cartoon, solved by the same Gauss-Newton MeshIK.

Several CS-faces at once (issue 17): Eq. 5 gets one term per CS-face k with weight w_k,
W = sum_k w_k <= 1,

    E(x, c) = sum_k w_k ||T x - A_k||^2_M + (1 - W) ||T x - A_h(c)||^2_M + landmarks + prior.

Each term is quadratic in its per-triangle target and the A_k are fixed (the native solver blends
the cartoon's 3 by 3 gradient matrices linearly, not in its log-rotation/stretch feature space,
which only the human's A_h(c) lives in). Expanding the squares, with the weights summing to 1,

    E = ||T x - Abar(c)||^2_M + W (1 - W) ||A_h(c) - Acbar||^2_M + V,
    Abar(c) = (1 - W) A_h(c) + W Acbar,  Acbar = sum_k w_k A_k / W,

where V = sum_k w_k ||A_k - Acbar||^2_M depends on neither x nor c. The middle term is the
one a single CS-face's stacked Eq. 5 has too (with A_c for Acbar), and depends on c only; the
native solve_blend minimises the first term (blended targets, its one-CS-face form). Either way
the several-face problem is the one-CS-face problem for the gradient field Acbar (the weighted
mean of the CS-faces' gradients) with weight W: the minimiser is exactly
``solve_blend(examples, Acbar, W, S)``, with no native change. Two identical CS-faces with w/2
each give the result of one with w (``addon/tests/test_cartoon_multi.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import obj as _obj
from . import images as _images
from . import options as _options
from . import safeio as _safeio

MODES = _options.CARTOON_MODE.words     # registered in options.py
COLORS = _options.CARTOON_COLOR.words


@dataclass
class CsFace:
    path: Path
    vertices: np.ndarray   # #V by 3 mm
    texture_path: Path
    texture: np.ndarray    # H by W by 3 float32 0..1


#: Largest .mtl file read.
MAX_MTL_BYTES = 1024 * 1024


def _inside(folder: Path, name: str, where: Path) -> Path:
    """``folder/name``, refused unless it stays inside ``folder`` (an .obj or .mtl may not point
    at files elsewhere on the machine)."""
    p = (folder / name.strip()).resolve()
    if not p.is_relative_to(folder.resolve()):
        raise ValueError(f"{where}: refers to {name.strip()!r}, outside the CS-face's folder "
                         f"{folder}; copy the file next to it")
    return p


def texture_beside(path: Path) -> Path | None:
    """The CS-face's texture: its .mtl's map_Kd (inside the folder), else texture.png,
    <name>.png or face_texture.png beside it."""
    mtl_names = []
    try:
        with open(path, "r", encoding="utf-8", errors="replace") as fh:
            for n, line in enumerate(fh):
                if line.startswith("mtllib "):
                    mtl_names.append(line.split(None, 1)[1].strip())
                if n > 64 and mtl_names:
                    break
    except OSError:
        pass
    for m in mtl_names:
        mp = _inside(path.parent, m, path)
        if mp.is_file():
            _safeio.check_input_file(mp, "material file", MAX_MTL_BYTES)
            for line in mp.read_text(encoding="utf-8", errors="replace").splitlines():
                if line.strip().startswith("map_Kd "):
                    tex = _inside(path.parent, line.strip().split(None, 1)[1], mp)
                    if tex.is_file():
                        return tex
    for name in ("texture.png", f"{path.stem}.png", "face_texture.png"):
        if (path.parent / name).is_file():
            return path.parent / name
    return None


def load_cs_face(path, triangles: np.ndarray, fs) -> CsFace:
    """Read and validate a CS-face; raises ValueError naming the file and the problem."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such CS-face OBJ file")
    nv = int(triangles.max()) + 1
    v, f, _uv = _obj.read_obj(path, max_vertices=nv)
    if len(v) != nv:
        raise ValueError(f"{path}: a CS-face must be on the template topology: it has {len(v)} "
                         f"vertices, the template {nv}")
    canon = lambda t: {tuple(sorted(x)) for x in np.asarray(t).tolist()}  # noqa: E731
    if len(f) != len(triangles) or canon(f) != canon(triangles):
        raise ValueError(f"{path}: its faces are not the template's triangles ({len(f)} faces, "
                         f"template {len(triangles)}); export it without changing the topology")
    if not np.isfinite(v).all():
        raise ValueError(f"{path}: vertex positions are not finite")
    tex = texture_beside(path)
    if tex is None:
        raise ValueError(f"{path}: no texture beside it (texture.png, {path.stem}.png or the "
                         f".mtl's map_Kd)")
    try:
        img = np.asarray(_images.read_image(tex))
    except RuntimeError as exc:
        raise ValueError(f"{tex}: CS-face texture is not a readable image ({exc})") from None
    if img.ndim == 2:
        img = img[..., None]
    if img.ndim != 3 or img.shape[2] < 1:
        raise ValueError(f"{tex}: CS-face texture has an unsupported shape {img.shape}")
    if img.shape[2] < 3:  # grey or grey + alpha
        img = np.repeat(img[..., :1], 3, axis=2)
    return CsFace(path, v, tex, img[..., :3].astype(np.float32))


def check_blend_weights(faces) -> list:
    """``faces``: a list of (CsFace, weight); the weights as ``options.check_weights`` wants
    them (each in [0, 1], summing to at most 1; a float32 sum just above 1 rescaled to 1).
    Returns the list of (CsFace, float weight); raises ValueError naming the bad value. The one
    check of a cartoon blend's faces and weights (surfaces, slider, pipeline, add-on)."""
    faces = list(faces)
    if not faces:
        raise ValueError("a cartoon blend needs at least one CS-face")
    for k, pair in enumerate(faces):
        if not isinstance(pair, (tuple, list)) or len(pair) != 2 or not isinstance(pair[0], CsFace):
            raise ValueError(f"cartoon blend entry {k} must be a (CsFace, weight) pair, "
                             f"got {type(pair).__name__}")
    weights = _options.check_weights([w for _cs, w in faces], [cs.path for cs, _w in faces])
    return [(cs, w) for (cs, _w), w in zip(faces, weights)]


def blend_gradients(rec, faces) -> tuple[np.ndarray, float]:
    """The weighted mean gradient field Acbar = sum_k w_k A_k / W (#F by 9, relative to the mean
    face) of checked (CsFace, weight) pairs, and W = sum_k w_k. With W = 0 the plain mean (it then
    has no influence on the solve)."""
    tri = rec.triangles.astype(np.int32)
    total = sum(w for _cs, w in faces)
    acc = None
    for cs, w in faces:
        g = np.asarray(rec.fs.deformation_gradients(rec.mean, cs.vertices, tri), np.float64)
        k = w / total if total > 0.0 else 1.0 / len(faces)
        acc = k * g if acc is None else acc + k * g
    return acc, float(total)


def cartoon_surface(rec, cs: CsFace, landmarks3d: np.ndarray, mode: str, weight: float,
                    settings) -> tuple[np.ndarray, dict]:
    """The cartoon surface (#V by 3) for the 3D landmarks, and what was done (one CS-face:
    ``blend_surface`` checks the mode and the weight)."""
    return blend_surface(rec, [(cs, weight)], landmarks3d, mode, settings)


def blend_surface(rec, faces, landmarks3d: np.ndarray, mode: str, settings
                  ) -> tuple[np.ndarray, dict]:
    """The cartoon surface (#V by 3) of one or several CS-faces: ``faces`` a list of
    (CsFace, weight), weights summing to at most 1 (the energy in the module docstring).
    ``surface-only`` morphs their weighted mean gradient field (weights normalised; one CS-face:
    its own) to the landmarks."""
    _options.CARTOON_MODE.check(mode)
    faces = check_blend_weights(faces)
    gradients, total = blend_gradients(rec, faces)
    info = {"cs_face": str(faces[0][0].path), "mode": mode}
    if len(faces) > 1:
        info["cs_faces"] = [{"cs_face": str(cs.path), "weight": w} for cs, w in faces]
    if mode == "surface-only":
        v = np.asarray(rec.solver.solve_gradients(gradients, landmarks3d))
        return v, info
    group, fallback = rec.group_for(settings)
    r = rec.solver.solve_blend(rec.examples(group), gradients, min(total, 1.0), landmarks3d)
    info.update(weight=float(total), group=group, group_fallback=fallback,
                iterations=r.iterations, converged=r.converged,
                energy=[round(e, 4) for e in r.energy], landmark_rms_mm=round(r.landmark_rms_mm, 4))
    return np.asarray(r.vertices), info


def find_cs_faces(folders, problems: list | None = None) -> list[tuple[str, Path]]:
    """The CS-faces in designers' folders (issue 17): every ``face.obj`` with a texture beside it
    (``texture_beside``), in a folder itself or one level down (``<folder>/<name>/face.obj``,
    the layout of data/cartoon). Returns (name, path) pairs, sorted by folder then name; the
    name is the CS-face's folder's name. Folders that do not exist are skipped (a preference may
    name a drive that is not mounted); a folder that cannot be read (no permission) is skipped
    and named in ``problems`` (a list to append messages to), never raised; the CS-faces are
    checked when they are used."""
    out = []
    for folder in folders:
        folder = Path(str(folder)).expanduser()
        if not str(folder).strip():
            continue
        try:
            if not folder.is_dir():
                continue
            cands = [folder / "face.obj"] + [p / "face.obj" for p in sorted(folder.iterdir())
                                             if p.is_dir()]
        except OSError as exc:
            if problems is not None:
                problems.append(f"{folder}: cartoon face folder cannot be read "
                                f"({exc.strerror or exc})")
            continue
        for c in cands:
            try:
                if c.is_file() and texture_beside(c) is not None:
                    out.append((c.parent.name, c))
            except (OSError, ValueError):
                continue
    return out
