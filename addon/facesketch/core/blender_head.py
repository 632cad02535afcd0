"""The head output in Blender, bpy-free: object names, the mesh arrays for ``foreach_set``, the
shape keys' coordinates and the parts' material settings (the add-on's ``head_objects`` only
moves these arrays into Blender).

Frames: like the face, mesh data is in Blender's frame (``blender_logic.model_to_blender``:
(x, y, z) mm -> (x, -z, y) / 1000 m); the head has the face's object matrix, and the parts are
its children with an identity local matrix, so all of them line up with the face. A shape key's
data is absolute in Blender: key = basis + delta, both converted the same way (the map is
linear, so the delta converts like a position).
"""

from __future__ import annotations

import numpy as np

from . import blender_logic as bl
from . import head as _head

HEAD_OBJECT = "FaceSketch Head"
#: part kind (head.PARTS) -> object name (INTERFACE.md)
PART_OBJECTS = {"eyes": "FaceSketch Eyes", "eyebrows": "FaceSketch Eyebrows",
                "eyelashes": "FaceSketch Eyelashes", "teeth": "FaceSketch Teeth",
                "tongue": "FaceSketch Tongue"}
#: Make Cartoon with Output: Head: the cartoon's head and its parts (the names above with
#: "Cartoon" after "FaceSketch").
CARTOON_HEAD_OBJECT = "FaceSketch Cartoon Head"
CARTOON_PART_OBJECTS = {k: v.replace("FaceSketch ", "FaceSketch Cartoon ", 1)
                        for k, v in PART_OBJECTS.items()}
BASIS = "Basis"
#: The parts whose material takes its image's alpha (cards, rendered dithered); every other
#: material (skin, eyes, teeth, tongue) is opaque.
ALPHA_CARDS = ("eyebrows", "eyelashes")
#: A face whose every corner's texel has an alpha below this is left out of the part's mesh
#: (the eyes' cornea shell: transparent all over in MakeHuman's iris textures; drawn opaque it
#: would hide the iris).
CLEAR_ALPHA = 0.5

#: Principled BSDF settings per part (the head gets the face's skin material).
PART_SHADING = {
    "eyes": {"Roughness": 0.08, "Specular": 0.5, "Subsurface": 0.0},
    "eyebrows": {"Roughness": 0.7, "Specular": 0.2, "Subsurface": 0.0},
    "eyelashes": {"Roughness": 0.6, "Specular": 0.2, "Subsurface": 0.0},
    "teeth": {"Roughness": 0.3, "Specular": 0.4, "Subsurface": 0.1},
    "tongue": {"Roughness": 0.4, "Specular": 0.4, "Subsurface": 0.2},
}


def polygon_arrays(vertices_mm, face_sizes, face_vertices, face_uv, uv):
    """Flat arrays for foreach_set of a polygon mesh: co (Blender frame, float32), the loops'
    vertex indices, loop_start, loop_total, and the per-loop UVs."""
    sizes = np.asarray(face_sizes, np.int64).ravel()
    fv = np.asarray(face_vertices, np.int64).ravel()
    fu = np.asarray(face_uv, np.int64).ravel()
    if len(fv) != int(sizes.sum()) or len(fu) != len(fv):
        raise ValueError("face sizes and face indices disagree")
    co = bl.model_to_blender(vertices_mm).astype(np.float32).ravel()
    starts = (np.cumsum(sizes) - sizes).astype(np.int32)
    uvs = np.asarray(uv, np.float32)[fu].ravel()
    return co, fv.astype(np.int32), starts, sizes.astype(np.int32), uvs


def head_arrays(head: "_head.Head"):
    """polygon_arrays of the head's hm08 quads with the body UVs."""
    q = np.asarray(head.quads)
    return polygon_arrays(head.vertices, np.full(len(q), 4), q.ravel(),
                          np.asarray(head.quad_uv).ravel(), head.uv)


def part_arrays(part: "_head.Part", keep=None):
    """polygon_arrays of the part; ``keep``: a bool per face (visible_faces), all when None.
    The vertices are all kept (the arrays, shape keys and live updates stay in the part's
    vertex order); the faces left out leave their vertices loose."""
    if keep is None:
        return polygon_arrays(part.vertices, part.face_sizes, part.face_vertices,
                              part.face_uv, part.uv)
    keep = np.asarray(keep, bool)
    sizes = np.asarray(part.face_sizes, np.int64)
    if keep.shape != sizes.shape:
        raise ValueError(f"keep must have one flag per face ({len(sizes)})")
    corner = np.repeat(keep, sizes)
    return polygon_arrays(part.vertices, sizes[keep], np.asarray(part.face_vertices)[corner],
                          np.asarray(part.face_uv)[corner], part.uv)


def visible_faces(part: "_head.Part", rgba) -> np.ndarray:
    """Per face of the part: does any corner's texel of ``rgba`` (H x W x 4, the part's
    texture) have an alpha >= CLEAR_ALPHA (nearest texel)? True everywhere for an image
    without alpha."""
    img = np.asarray(rgba)
    sizes = np.asarray(part.face_sizes, np.int64)
    if img.ndim != 3 or img.shape[2] < 4:
        return np.ones(len(sizes), bool)
    h, w = img.shape[:2]
    uv = np.asarray(part.uv, np.float64)
    x = np.clip((uv[:, 0] * w).astype(np.int64), 0, w - 1)
    y = np.clip(((1.0 - uv[:, 1]) * h).astype(np.int64), 0, h - 1)
    opaque_uv = img[y, x, 3] >= CLEAR_ALPHA
    starts = np.cumsum(sizes) - sizes
    return np.maximum.reduceat(opaque_uv[np.asarray(part.face_uv)].astype(np.int8), starts) > 0


def card_tint(rgba) -> tuple:
    """A card's colour (sRGB 0..1): the alpha-weighted mean of its texture (H x W x 4), so its
    material takes only the image's alpha (one image per material: glTF-clean)."""
    img = np.asarray(rgba, np.float64)
    a = img[..., 3]
    if a.sum() <= 0:
        return tuple(float(x) for x in img[..., :3].reshape(-1, 3).mean(0))
    return tuple(float(x) for x in (img[..., :3] * a[..., None]).sum((0, 1)) / a.sum())


def blender_co(vertices_mm) -> np.ndarray:
    """Vertices (mm, model frame) -> flat float32 Blender-frame coordinates."""
    return bl.model_to_blender(vertices_mm).astype(np.float32).ravel()


def blender_deltas(deltas_mm) -> np.ndarray:
    """[E, V, 3] deltas (mm, model frame) -> [E, 3V] float32 in Blender's frame (metres)."""
    d = np.asarray(deltas_mm, np.float32)
    if d.ndim != 3 or d.shape[2] != 3:
        raise ValueError(f"deltas must be E by V by 3, got {d.shape}")
    out = np.empty_like(d)
    out[..., 0] = d[..., 0]
    out[..., 1] = -d[..., 2]
    out[..., 2] = d[..., 1]
    out *= np.float32(1e-3)
    return out.reshape(len(d), -1)


def key_coordinates(basis_co: np.ndarray, deltas_b: np.ndarray) -> np.ndarray:
    """Absolute shape key data [E, 3V] float32 (Blender's shape keys store positions): basis +
    delta, both flat Blender-frame arrays."""
    return np.add(deltas_b, np.asarray(basis_co, np.float32)[None, :])


def texture_subject(texture_key) -> int | None:
    """The training subject of the face texture's outline region, from session.texture_key
    (what pipeline.run passes as make_head's texture_subject), or None."""
    if not texture_key:
        return None
    regions = dict(texture_key[1:])
    return regions.get("outline")


def part_source(part: "_head.Part") -> tuple[str, str]:
    """What HeadModel.part needs to fit the part again (the live update): proxy, texture."""
    return part.name, part.texture.name


def srgb_to_linear(rgb) -> tuple:
    """sRGB 0..1 -> linear (a Principled BSDF's colour input is linear)."""
    c = np.clip(np.asarray(rgb, np.float64), 0.0, 1.0)
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return tuple(float(x) for x in lin)
