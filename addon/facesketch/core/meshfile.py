"""Reading a character's mesh of any topology (OBJ, glTF 2.0 / GLB) for wrapping, bpy-free.

:func:`load_mesh` returns a :class:`CharacterMesh`: vertices (#V by 3, the file's numbers taken
as mm, +Y up, the face toward +Z: INTERFACE.md), triangles (#F by 3), corner UVs (#F by 3 by 2,
v up, or None), the base-colour texture (H by W by 3 float32 0..1, top row first, or None) and
the material colour (3, linear 0..1 as the file gives it).

* OBJ: :func:`facesketch.core.obj.read_obj_corners` (polygons fanned, UV seams kept); the first
  ``mtllib``'s first material with ``Kd`` / ``map_Kd`` (files inside the mesh's folder only, as
  for CS-faces).
* glTF / GLB: the first mesh's triangle primitives (``mode`` 4), ``POSITION``, ``indices``,
  ``TEXCOORD_0`` and the material's ``baseColorTexture`` (PNG, embedded in a buffer view, a
  ``data:`` URI or a file beside it) or ``baseColorFactor``. Node transforms are not applied (the
  mesh's own coordinates). glTF's V axis points down; it is flipped to OBJ's convention.
"""

from __future__ import annotations

import base64
import json
import os
import struct
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import images as _images
from . import obj as _obj
from . import safeio as _safeio

#: Largest mesh file read (bytes) and the most vertices a character may have.
MAX_FILE_BYTES = 256 * 1024 * 1024
MAX_VERTICES = 500_000
DEFAULT_COLOR = (0.8, 0.8, 0.8)


@dataclass
class CharacterMesh:
    vertices: np.ndarray          # #V by 3, mm
    triangles: np.ndarray         # #F by 3
    corner_uv: np.ndarray | None  # #F by 3 by 2
    texture: np.ndarray | None    # H by W by 3, float32 0..1
    color: np.ndarray             # 3, 0..1
    path: str = "<mesh>"
    texture_path: str | None = None


def load_mesh(path: os.PathLike | str) -> CharacterMesh:
    """Read an OBJ, .gltf or .glb mesh; ValueError naming the file and the problem."""
    p = _safeio.check_input_file(path, "mesh file", MAX_FILE_BYTES)
    suffix = p.suffix.lower()
    if suffix == ".obj":
        return _load_obj(p)
    if suffix in (".gltf", ".glb"):
        return _load_gltf(p)
    raise ValueError(f"{p}: not an OBJ, .gltf or .glb file")


def _image(path: Path, where: Path) -> np.ndarray:
    try:
        img = np.asarray(_images.read_image(path), np.float32)
    except (RuntimeError, OSError, ValueError) as exc:
        raise ValueError(f"{where}: its texture {path.name} is not a readable image "
                         f"({str(exc).splitlines()[0]})") from None
    if img.ndim == 2:
        img = img[..., None]
    if img.shape[2] < 3:
        img = np.repeat(img[..., :1], 3, axis=2)
    return np.ascontiguousarray(img[..., :3])


# ------------------------------------------------------------------------------------- OBJ
def _load_obj(p: Path) -> CharacterMesh:
    from .cartoon import MAX_MTL_BYTES, _inside

    v, f, cuv, mtllibs = _obj.read_obj_corners(p, max_vertices=MAX_VERTICES)
    color, tex, tex_path = np.asarray(DEFAULT_COLOR), None, None
    for name in mtllibs[:1]:
        mp = _inside(p.parent, name, p)
        if not mp.is_file():
            continue
        _safeio.check_input_file(mp, "material file", MAX_MTL_BYTES)
        seen = 0
        for line in mp.read_text(encoding="utf-8", errors="replace").splitlines():
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "newmtl":
                seen += 1
                if seen > 1:
                    break
            elif parts[0] == "Kd" and len(parts) >= 4:
                try:
                    c = np.asarray([float(x) for x in parts[1:4]])
                except ValueError:
                    raise ValueError(f"{mp}: malformed Kd line: {line.strip()[:60]}") from None
                if np.isfinite(c).all():
                    color = np.clip(c, 0.0, 1.0)
            elif parts[0] == "map_Kd" and len(parts) >= 2:
                tp = _inside(p.parent, parts[-1], mp)
                if not tp.is_file():
                    raise ValueError(f"{mp}: its texture {parts[-1]} does not exist")
                tex, tex_path = _image(tp, mp), str(tp)
    return CharacterMesh(v, f, cuv, tex, color, str(p), tex_path)


# ------------------------------------------------------------------------------------ glTF
_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
               5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def _glb(p: Path, data: bytes):
    if len(data) < 20:
        raise ValueError(f"{p}: truncated GLB file")
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != b"glTF" or version != 2:
        raise ValueError(f"{p}: not a glTF 2.0 binary (GLB) file")
    if length > len(data):
        raise ValueError(f"{p}: truncated GLB file ({len(data)} of {length} bytes)")
    pos, doc, binary = 12, None, None
    while pos + 8 <= length:
        clen, ctype = struct.unpack_from("<II", data, pos)
        body = data[pos + 8:pos + 8 + clen]
        if len(body) != clen:
            raise ValueError(f"{p}: truncated GLB chunk")
        if ctype == 0x4E4F534A and doc is None:
            doc = body
        elif ctype == 0x004E4942 and binary is None:
            binary = body
        pos += 8 + ((clen + 3) & ~3)
    if doc is None:
        raise ValueError(f"{p}: GLB file without a JSON chunk")
    return doc, binary


def _load_gltf(p: Path) -> CharacterMesh:
    from .cartoon import _inside

    raw = p.read_bytes()
    binary = None
    if p.suffix.lower() == ".glb":
        raw, binary = _glb(p, raw)
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"{p}: not a readable glTF JSON document ({exc})") from None
    if not isinstance(doc, dict) or not str(doc.get("asset", {}).get("version", "")).startswith("2"):
        raise ValueError(f"{p}: not a glTF 2.0 document (asset.version must be 2.x)")

    def get(kind, i):
        items = doc.get(kind)
        if not isinstance(items, list) or not isinstance(i, int) or not 0 <= i < len(items) \
                or not isinstance(items[i], dict):
            raise ValueError(f"{p}: {kind}[{i}] does not exist")
        return items[i]

    buffers: dict[int, bytes] = {}

    def buffer(i):
        if i not in buffers:
            b = get("buffers", i)
            uri = b.get("uri")
            if uri is None:
                if binary is None:
                    raise ValueError(f"{p}: buffers[{i}] has no data (no uri and no GLB chunk)")
                data = binary
            elif uri.startswith("data:"):
                try:
                    data = base64.b64decode(uri.split(",", 1)[1], validate=True)
                except (IndexError, ValueError):
                    raise ValueError(f"{p}: buffers[{i}] has a malformed data URI") from None
            else:
                bp = _inside(p.parent, uri, p)
                if not bp.is_file():
                    raise ValueError(f"{p}: buffers[{i}] file {uri} does not exist")
                data = bp.read_bytes()
            if len(data) < int(b.get("byteLength", 0)):
                raise ValueError(f"{p}: buffers[{i}] is shorter than its byteLength")
            buffers[i] = data
        return buffers[i]

    def view_bytes(i):
        bv = get("bufferViews", i)
        data = buffer(bv.get("buffer"))
        off, n = int(bv.get("byteOffset", 0)), int(bv.get("byteLength", -1))
        if off < 0 or n < 0 or off + n > len(data):
            raise ValueError(f"{p}: bufferViews[{i}] lies outside its buffer")
        return data[off:off + n], bv.get("byteStride")

    def accessor(i, types):
        a = get("accessors", i)
        ctype, typ, count = a.get("componentType"), a.get("type"), a.get("count")
        if ctype not in _COMPONENTS or typ not in types or not isinstance(count, int) or count < 0:
            raise ValueError(f"{p}: accessors[{i}] has an unsupported type {typ}/{ctype}")
        if a.get("sparse") is not None or "bufferView" not in a:
            raise ValueError(f"{p}: accessors[{i}]: sparse or view-less accessors are not read")
        data, stride = view_bytes(a["bufferView"])
        dt = np.dtype(_COMPONENTS[ctype]).newbyteorder("<")
        width = _WIDTH[typ]
        elem = dt.itemsize * width
        stride = int(stride or elem)
        off = int(a.get("byteOffset", 0))
        if count and (off < 0 or stride < elem or off + stride * (count - 1) + elem > len(data)):
            raise ValueError(f"{p}: accessors[{i}] reads past the end of its buffer view")
        rows = np.ndarray((count, width), dt, buffer=data, offset=off, strides=(stride, dt.itemsize))
        out = rows.astype(np.float64 if ctype == 5126 else np.int64)
        if a.get("normalized") and ctype != 5126:
            out = out / float(np.iinfo(dt).max)
        return out

    meshes = doc.get("meshes")
    if not isinstance(meshes, list) or not meshes:
        raise ValueError(f"{p}: the glTF file has no mesh")
    prims = get("meshes", 0).get("primitives")
    if not isinstance(prims, list) or not prims:
        raise ValueError(f"{p}: meshes[0] has no primitives")
    verts, tris, cuvs, material = [], [], [], None
    n0 = 0
    for k, prim in enumerate(prims):
        if not isinstance(prim, dict) or prim.get("mode", 4) != 4:
            continue  # points, lines, strips: not a surface
        attrs = prim.get("attributes", {})
        if "POSITION" not in attrs:
            raise ValueError(f"{p}: meshes[0].primitives[{k}] has no POSITION")
        v = accessor(attrs["POSITION"], ("VEC3",))
        if len(v) + n0 > MAX_VERTICES:
            raise ValueError(f"{p}: more than {MAX_VERTICES} vertices")
        if "indices" in prim:
            f = accessor(prim["indices"], ("SCALAR",)).reshape(-1)
        else:
            f = np.arange(len(v))
        if len(f) % 3 or (len(f) and (f.min() < 0 or f.max() >= len(v))):
            raise ValueError(f"{p}: meshes[0].primitives[{k}] has bad triangle indices")
        f = f.reshape(-1, 3)
        uv = accessor(attrs["TEXCOORD_0"], ("VEC2",)) if "TEXCOORD_0" in attrs else None
        if uv is not None and len(uv) != len(v):
            raise ValueError(f"{p}: TEXCOORD_0 and POSITION counts differ")
        verts.append(v)
        tris.append(f + n0)
        cuvs.append(None if uv is None else np.stack([uv[:, 0], 1.0 - uv[:, 1]], 1)[f])
        if material is None and isinstance(prim.get("material"), int):
            material = get("materials", prim["material"])
        n0 += len(v)
    if not verts:
        raise ValueError(f"{p}: meshes[0] has no triangle primitives")
    v = np.concatenate(verts)
    f = np.concatenate(tris)
    cuv = np.concatenate(cuvs) if all(c is not None for c in cuvs) else None
    if not len(f):
        raise ValueError(f"{p}: meshes[0] has no faces")
    color, tex, tex_path = np.asarray(DEFAULT_COLOR), None, None
    pbr = (material or {}).get("pbrMetallicRoughness", {}) or {}
    factor = pbr.get("baseColorFactor")
    if isinstance(factor, list) and len(factor) >= 3:
        try:
            color = np.clip(np.asarray([float(c) for c in factor[:3]]), 0.0, 1.0)
        except (TypeError, ValueError):
            raise ValueError(f"{p}: malformed baseColorFactor") from None
    info = pbr.get("baseColorTexture")
    if isinstance(info, dict) and cuv is not None:
        img = get("images", get("textures", info.get("index")).get("source"))
        if "bufferView" in img:
            data, _ = view_bytes(img["bufferView"])
        elif isinstance(img.get("uri"), str) and img["uri"].startswith("data:"):
            try:
                data = base64.b64decode(img["uri"].split(",", 1)[1], validate=True)
            except (IndexError, ValueError):
                raise ValueError(f"{p}: an image has a malformed data URI") from None
        elif isinstance(img.get("uri"), str):
            ip = _inside(p.parent, img["uri"], p)
            if not ip.is_file():
                raise ValueError(f"{p}: its texture {img['uri']} does not exist")
            tex, tex_path = _image(ip, p), str(ip)
            data = None
        else:
            raise ValueError(f"{p}: an image without data")
        if data is not None:
            fd, tmp = tempfile.mkstemp(suffix=".png", prefix=".facesketch-gltf-")
            try:
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
                tex, tex_path = _image(Path(tmp), p), f"{p}#images"
            finally:
                os.unlink(tmp)
        tex = tex * color[None, None, :].astype(np.float32)  # glTF: texture x factor
    return CharacterMesh(v, f, cuv, tex, color, str(p), tex_path)


def write_glb(path: os.PathLike | str, vertices: np.ndarray, triangles: np.ndarray,
              uv: np.ndarray | None = None, png: bytes | None = None,
              color=(1.0, 1.0, 1.0)) -> None:
    """A minimal GLB with one mesh (per-vertex UVs, v up as in OBJ; an embedded PNG texture)
    for tests and examples."""
    v = np.ascontiguousarray(vertices, np.float32)
    f = np.ascontiguousarray(triangles, np.uint32).reshape(-1)
    chunks, views, accessors = [], [], []

    def add(data: bytes, target=None):
        off = sum(len(c) for c in chunks)
        chunks.append(data + b"\0" * (-len(data) % 4))
        views.append({"buffer": 0, "byteOffset": off, "byteLength": len(data)}
                     | ({"target": target} if target else {}))
        return len(views) - 1

    accessors.append({"bufferView": add(v.tobytes(), 34962), "componentType": 5126,
                      "count": len(v), "type": "VEC3", "min": v.min(0).tolist(),
                      "max": v.max(0).tolist()})
    accessors.append({"bufferView": add(f.tobytes(), 34963), "componentType": 5125,
                      "count": len(f), "type": "SCALAR"})
    attrs = {"POSITION": 0}
    mat = {"pbrMetallicRoughness": {"baseColorFactor": list(map(float, color)) + [1.0]}}
    doc = {"asset": {"version": "2.0", "generator": "FaceSketch tests"}}
    if uv is not None:
        t = np.asarray(uv, np.float32).copy()
        t[:, 1] = 1.0 - t[:, 1]
        accessors.append({"bufferView": add(t.tobytes(), 34962), "componentType": 5126,
                          "count": len(t), "type": "VEC2"})
        attrs["TEXCOORD_0"] = 2
        if png is not None:
            doc["images"] = [{"bufferView": add(png), "mimeType": "image/png"}]
            doc["textures"] = [{"source": 0}]
            mat["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
    binary = b"".join(chunks)
    doc.update(buffers=[{"byteLength": len(binary)}], bufferViews=views, accessors=accessors,
               materials=[mat], meshes=[{"primitives": [{"attributes": attrs, "indices": 1,
                                                         "material": 0}]}],
               nodes=[{"mesh": 0}], scenes=[{"nodes": [0]}], scene=0)
    js = json.dumps(doc).encode("utf-8")
    js += b" " * (-len(js) % 4)
    out = (struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(js) + 8 + len(binary))
           + struct.pack("<II", len(js), 0x4E4F534A) + js
           + struct.pack("<II", len(binary), 0x004E4942) + binary)
    from . import safeio

    safeio.write_bytes(path, out)
