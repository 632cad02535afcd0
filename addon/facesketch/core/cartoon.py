"""Cartoon faces (paper sections 6.2 and 7.2): CS-faces and their surfaces. bpy-free.

A CS-face (cartoon style face) is an OBJ on the template topology — the template's vertex count
and triangles, as written by FaceSketch or exported from Blender without changing the topology —
plus its texture, found beside it: the file its .mtl names (map_Kd), else ``texture.png``,
``<stem>.png`` or ``face_texture.png``.

Surfaces: ``surface-only`` morphs the CS-face alone to the 3D landmarks (its deformation
gradients relative to the mean face are MeshIK's only example, so the solve is linear);
``blend`` is Eq. 5: the human eigen-surfaces and the CS-face together, per-triangle targets
(1 - w) A_human(c) + w A_cartoon, solved by the same Gauss-Newton MeshIK.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import obj as _obj
from . import images as _images

MODES = ("surface-only", "blend")
COLORS = ("rgb", "hsv")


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


def _texture_beside(path: Path) -> Path | None:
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
            if mp.stat().st_size > MAX_MTL_BYTES:
                raise ValueError(f"{mp}: {mp.stat().st_size} bytes is too large for a material file")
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
    tex = _texture_beside(path)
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


def cartoon_surface(rec, cs: CsFace, landmarks3d: np.ndarray, mode: str, weight: float,
                    settings) -> tuple[np.ndarray, dict]:
    """The cartoon surface (#V by 3) for the 3D landmarks, and what was done."""
    if mode not in MODES:
        raise ValueError(f"unknown cartoon mode {mode!r} (expected surface-only or blend)")
    if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not 0.0 <= weight <= 1.0:
        raise ValueError(f"cartoon weight must be a number in [0, 1], got {weight!r}")
    fs = rec.fs
    gradients = np.asarray(fs.deformation_gradients(rec.mean, cs.vertices, rec.triangles.astype(np.int32)))
    info = {"cs_face": str(cs.path), "mode": mode}
    if mode == "surface-only":
        v = np.asarray(rec.solver.solve_gradients(gradients, landmarks3d))
        return v, info
    group, fallback = rec.group_for(settings)
    r = rec.solver.solve_blend(rec.examples(group), gradients, float(weight), landmarks3d)
    info.update(weight=float(weight), group=group, group_fallback=fallback,
                iterations=r.iterations, converged=r.converged,
                energy=[round(e, 4) for e in r.energy], landmark_rms_mm=round(r.landmark_rms_mm, 4))
    return np.asarray(r.vertices), info
