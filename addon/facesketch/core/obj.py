"""Wavefront OBJ/MTL writing and reading for template-topology meshes (bpy-free).

Vertex k of the mesh is written as OBJ vertex k+1, so the template's vertex order is kept; every
vertex has exactly one UV (the template is a single chart), written as vt k+1.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from . import safeio as _safeio


class _TooMany(Exception):
    pass


#: Larger OBJ indices cannot refer to anything a file within MAX_OBJ_BYTES holds.
_MAX_INDEX = 2**31 - 1


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".tmp-{path.name}")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def write_obj(path: os.PathLike | str, vertices: np.ndarray, triangles: np.ndarray,
              uv: np.ndarray | None = None, mtl_name: str | None = None,
              material: str = "facesketch_face") -> None:
    """Write vertices (#V by 3), triangles (#F by 3, 0-based) and per-vertex UVs (#V by 2)."""
    _atomic_write(Path(path), obj_text(vertices, triangles, uv, mtl_name, material, where=str(path)))


def _rows(fmt: str, a: np.ndarray) -> str:
    """``fmt % row`` per row, newline-terminated: the text np.savetxt writes, 10x faster."""
    if len(a) == 0:
        return ""
    return ((fmt + "\n") * len(a)) % tuple(a.ravel().tolist())


_STATIC_TEXT: dict = {}


def _static_rows(fmt: str, a: np.ndarray) -> str:
    """_rows() of arrays that repeat across outputs (the template's UVs and triangles), cached
    by their content."""
    key = (fmt, a.shape, a.dtype.str, hash(a.tobytes()))
    text = _STATIC_TEXT.get(key)
    if text is None:
        if len(_STATIC_TEXT) > 16:
            _STATIC_TEXT.clear()
        text = _STATIC_TEXT[key] = _rows(fmt, a)
    return text


def obj_text(vertices: np.ndarray, triangles: np.ndarray, uv: np.ndarray | None = None,
             mtl_name: str | None = None, material: str = "facesketch_face",
             where: str = "face.obj") -> str:
    """The OBJ text of write_obj()."""
    path = where
    v = np.asarray(vertices, np.float64)
    f = np.asarray(triangles, np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or not np.isfinite(v).all():
        raise ValueError(f"{path}: vertices must be a finite #V by 3 array")
    if f.ndim != 2 or f.shape[1] != 3 or f.min() < 0 or f.max() >= len(v):
        raise ValueError(f"{path}: triangles must be #F by 3 indices into the vertices")
    buf = io.StringIO()
    buf.write("# FaceSketch face (template topology, mm, +Y up, facing +Z)\n")
    if mtl_name:
        buf.write(f"mtllib {mtl_name}\n")
    buf.write(_rows("v %.5f %.5f %.5f", v))
    if uv is not None:
        t = np.asarray(uv, np.float64)
        if t.shape != (len(v), 2):
            raise ValueError(f"{path}: uv must be #V by 2")
        buf.write(_static_rows("vt %.6f %.6f", t))
    if mtl_name:
        buf.write(f"usemtl {material}\n")
    buf.write("s 1\n")
    g = f + 1
    if uv is not None:
        buf.write(_static_rows("f %d/%d %d/%d %d/%d", np.repeat(g, 2, axis=1)))
    else:
        buf.write(_static_rows("f %d %d %d", g))
    return buf.getvalue()


def mtl_text(texture_name: str, material: str = "facesketch_face") -> str:
    """A material whose diffuse colour is the texture image."""
    return (f"newmtl {material}\nKa 1 1 1\nKd 1 1 1\nKs 0.05 0.05 0.05\n"
            f"Ns 10\nillum 2\nmap_Kd {texture_name}\n")


def write_mtl(path: os.PathLike | str, texture_name: str, material: str = "facesketch_face") -> None:
    """Write mtl_text() atomically."""
    _atomic_write(Path(path), mtl_text(texture_name, material))


#: Largest OBJ file read (a 20k-vertex head is about 2 MB).
MAX_OBJ_BYTES = 64 * 1024 * 1024


def _parse_obj(path: Path, max_vertices: int | None):
    """The OBJ's vertices (#V by 3), UVs (#T by 2), triangles (#F by 3, polygons fanned),
    triangle UV indices (#F by 3, -1 where a corner has none) and ``mtllib`` names, validated
    (see read_obj)."""
    _safeio.check_input_file(path, "OBJ file", MAX_OBJ_BYTES)
    with open(path, "rb") as fh:
        head = fh.read(4096)
    if b"\0" in head:  # OBJ is text: an image, a .blend or any binary file is refused by name
        raise ValueError(f"{path}: not an OBJ file (binary data, e.g. an image; an OBJ is a "
                         "text file of v/vt/f lines)")
    verts, uvs, faces, face_uv, mtllibs = [], [], [], [], []
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        for ln, line in enumerate(fh, 1):
            parts = line.split()
            if not parts:
                continue
            try:
                if parts[0] == "v":
                    if len(parts) < 4:
                        raise ValueError("a vertex needs x y z")
                    verts.append([float(x) for x in parts[1:4]])
                    if max_vertices is not None and len(verts) > max_vertices:
                        raise _TooMany()
                elif parts[0] == "vt":
                    if len(parts) < 3:
                        raise ValueError("a texture coordinate needs u v")
                    uvs.append([float(x) for x in parts[1:3]])
                elif parts[0] == "f":
                    ids = [p.split("/") for p in parts[1:]]
                    vi = [int(p[0]) for p in ids]
                    ti = [int(p[1]) if len(p) > 1 and p[1] else 0 for p in ids]
                    if any(abs(i) > _MAX_INDEX for i in vi + ti):
                        raise ValueError("index out of range")
                    vi = [i - 1 if i > 0 else len(verts) + i for i in vi]
                    ti = [i - 1 if i > 0 else (len(uvs) + i if i < 0 else -1) for i in ti]
                    for k in range(1, len(vi) - 1):
                        faces.append([vi[0], vi[k], vi[k + 1]])
                        face_uv.append([ti[0], ti[k], ti[k + 1]])
                elif parts[0] == "mtllib" and len(parts) > 1:
                    mtllibs.append(line.split(None, 1)[1].strip())
            except _TooMany:
                raise ValueError(f"{path}: more than {max_vertices} vertices (stopped reading at "
                                 f"line {ln})") from None
            except (ValueError, IndexError, OverflowError) as exc:
                raise ValueError(f"{path}:{ln}: malformed OBJ line: {line.strip()[:60]}") from exc
    if not verts or not faces:
        raise ValueError(f"{path}: OBJ has no vertices or no faces")
    v = np.asarray(verts, np.float64)
    f = np.asarray(faces, np.int64)
    if v.shape[1] != 3 or f.min() < 0 or f.max() >= len(v):
        raise ValueError(f"{path}: face index out of range")
    fu = np.asarray(face_uv, np.int64)
    t = np.asarray(uvs, np.float64).reshape(-1, 2)
    if fu.max() >= len(t):
        raise ValueError(f"{path}: texture coordinate index out of range")
    return v, t, f, fu, mtllibs


def read_obj(path: os.PathLike | str, max_vertices: int | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Read vertices, triangles (quads and polygons are fanned) and per-vertex UVs.

    UVs are returned per vertex when every vertex uses a single UV index consistently
    (template-topology files); otherwise None. Files over MAX_OBJ_BYTES are refused, and with
    ``max_vertices`` the read stops as soon as there are more vertices than that. Raises
    ValueError naming the file and line."""
    path = Path(path)
    v, t, f, fu, _ = _parse_obj(path, max_vertices)
    per_vertex = None
    if len(t):
        if fu.min() >= 0:
            per_vertex = np.full((len(v), 2), np.nan)
            per_vertex[f.ravel()] = t[fu.ravel()]
            # Consistent only if no vertex got two different UVs.
            check = np.zeros_like(per_vertex)
            check[f.ravel()] = t[fu.ravel()]
            again = np.full((len(v), 2), np.nan)
            again[f.ravel()[::-1]] = t[fu.ravel()[::-1]]
            if not np.allclose(np.nan_to_num(per_vertex), np.nan_to_num(again)):
                per_vertex = None
    return v, f, per_vertex


def read_obj_corners(path: os.PathLike | str, max_vertices: int | None = None):
    """Read a mesh of any topology: vertices (#V by 3), triangles (#F by 3, polygons fanned),
    corner UVs (#F by 3 by 2, None unless every corner has a ``vt``; UV seams are kept) and the
    ``mtllib`` names. The same validation as read_obj."""
    path = Path(path)
    v, t, f, fu, mtllibs = _parse_obj(path, max_vertices)
    corner_uv = t[fu] if len(t) and fu.min() >= 0 else None
    return v, f, corner_uv, mtllibs
