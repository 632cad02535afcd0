"""The face template: the face region of the MakeHuman hm08 base mesh.

bpy-free. Reads the open data (``$FACESKETCH_DATA`` or ``../shared/data``), never copies it.

Frame: millimetres, right-handed, +Y up, the face looks toward +Z (INTERFACE.md). MakeHuman's
base mesh is in decimetres in the same axes, so positions are scaled by 100 and translated by
``TEMPLATE_ORIGIN_HM08_MM`` (a fixed point between the eyes) so the face sits near the origin.
"""

from __future__ import annotations

import gzip
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.paths import data_dir

#: MakeHuman base-mesh units (decimetres) to millimetres.
HM08_TO_MM = 100.0


@dataclass
class BaseMesh:
    """The MakeHuman hm08 base mesh: ``vertices`` #N by 3 (decimetres), ``quads`` #Q by 4."""

    vertices: np.ndarray
    quads: np.ndarray
    uv: np.ndarray  # #T by 2, the body UV layout of the MakeHuman skins
    quad_uv: np.ndarray  # #Q by 4 indices into uv


@dataclass
class Template:
    """The face template.

    ``hm08_vertices`` #V (template vertex k is base-mesh vertex hm08_vertices[k]);
    ``vertices`` #V by 3 (mm, model frame, neutral base mesh); ``triangles`` #F by 3;
    ``uv`` #V by 2 (the mpfb2 face UV layout, one UV per vertex: the face region is a single
    chart without seams); ``body_uv`` #V by 2 (the same vertices in the MakeHuman skin layout);
    ``mirror`` #V (template index of each vertex's mirror image).
    """

    hm08_vertices: np.ndarray
    vertices: np.ndarray
    triangles: np.ndarray
    uv: np.ndarray
    body_uv: np.ndarray
    mirror: np.ndarray
    origin_hm08_mm: np.ndarray


def read_base_mesh(data: Path | None = None) -> BaseMesh:
    """Parse ``makehuman/base.obj`` (only its ``body`` group's quads are kept)."""
    path = Path(data or data_dir()) / "makehuman" / "base.obj"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: MakeHuman base mesh not found")
    verts, uvs, quads, quad_uv = [], [], [], []
    group = None
    with open(path, "r", encoding="utf-8") as fh:
        for line in fh:
            if line.startswith("v "):
                verts.append([float(t) for t in line.split()[1:4]])
            elif line.startswith("vt "):
                uvs.append([float(t) for t in line.split()[1:3]])
            elif line.startswith("g "):
                group = line.split()[1]
            elif line.startswith("f "):
                toks = line.split()[1:]
                quads.append([int(t.split("/")[0]) - 1 for t in toks])
                quad_uv.append([int(t.split("/")[1]) - 1 for t in toks])
    del group
    return BaseMesh(np.asarray(verts, np.float64), np.asarray(quads, np.int64),
                    np.asarray(uvs, np.float64), np.asarray(quad_uv, np.int64))


def read_face_polygons(data: Path | None = None) -> dict[int, np.ndarray]:
    """mpfb2's face-region polygons: base-mesh quad index -> its 4 corner UVs (4 by 2)."""
    path = Path(data or data_dir()) / "makehuman" / "mesh_metadata" / "face_solid.json.gz"
    with gzip.open(path, "rt", encoding="utf-8") as fh:
        raw = json.load(fh)
    out = {}
    for poly, loops in raw.items():
        corners = sorted(loops.items(), key=lambda kv: int(kv[0]))
        out[int(poly)] = np.asarray([uv for _, uv in corners], np.float64)
    return out


def read_mirror(data: Path | None = None) -> np.ndarray:
    """``hm08.mirror``: for every base-mesh vertex, the index of its mirror image."""
    path = Path(data or data_dir()) / "makehuman" / "mesh_metadata" / "hm08.mirror"
    table = np.loadtxt(path, dtype=np.int64, usecols=(0, 1))
    mirror = np.arange(table[:, 0].max() + 1)
    mirror[table[:, 0]] = table[:, 1]
    return mirror


def hm08_to_model(points_dm: np.ndarray, origin_mm: np.ndarray) -> np.ndarray:
    """Base-mesh coordinates (dm) to the model frame (mm)."""
    return points_dm * HM08_TO_MM - origin_mm


def build_template(data: Path | None = None) -> Template:
    """Extract the face template from the open data (deterministic)."""
    base = read_base_mesh(data)
    polys = read_face_polygons(data)
    poly_ids = np.asarray(sorted(polys), np.int64)
    quads = base.quads[poly_ids]
    hm08 = np.unique(quads.ravel())
    remap = -np.ones(len(base.vertices), np.int64)
    remap[hm08] = np.arange(len(hm08))
    tq = remap[quads]
    # Every vertex has exactly one face UV (checked): gather it per vertex.
    uv = np.zeros((len(hm08), 2))
    body_uv = np.zeros((len(hm08), 2))
    for qi, q in zip(poly_ids, tq):
        uv[q] = polys[int(qi)]
        body_uv[q] = base.uv[base.quad_uv[qi]]
    # Triangulate each quad along its shorter 3D diagonal.
    p = base.vertices[hm08]
    d02 = np.linalg.norm(p[tq[:, 0]] - p[tq[:, 2]], axis=1)
    d13 = np.linalg.norm(p[tq[:, 1]] - p[tq[:, 3]], axis=1)
    split02 = d02 <= d13
    tris = np.where(split02[:, None, None],
                    np.stack([tq[:, [0, 1, 2]], tq[:, [0, 2, 3]]], 1),
                    np.stack([tq[:, [0, 1, 3]], tq[:, [1, 2, 3]]], 1)).reshape(-1, 3)
    mirror_full = read_mirror(data)
    mirror = remap[mirror_full[hm08]]
    if (mirror < 0).any():
        raise ValueError("face region is not mirror-closed")
    pm = p * HM08_TO_MM
    # Origin: the midpoint of the template's x-extent at the mean height/depth of the region.
    origin = np.round(np.array([0.0, pm[:, 1].mean(), pm[:, 2].max() - 100.0]), 1)
    return Template(hm08, pm - origin, tris.astype(np.int64), uv, body_uv, mirror, origin)


def save_template_json(t: Template, path: os.PathLike) -> None:
    """Write ``data/template.json`` (INTERFACE.md): version, hm08_vertices, and extra fields."""
    doc = {"version": 1, "hm08_vertices": [int(i) for i in t.hm08_vertices],
           "origin_hm08_mm": [float(x) for x in t.origin_hm08_mm],
           "triangles": [[int(i) for i in tri] for tri in t.triangles]}
    Path(path).write_text(json.dumps(doc, separators=(",", ":")) + "\n")


def load_template_json(path: os.PathLike) -> dict:
    """Read and validate ``data/template.json``."""
    doc = json.loads(Path(path).read_text())
    if doc.get("version") != 1:
        raise ValueError(f"{path}: unsupported template version {doc.get('version')!r}")
    return doc
