"""The head output's objects: ``FaceSketch Head`` (hm08 head and neck, the head texture, one
shape key per expression) and its parts as children (``FaceSketch Eyes`` ...), built from the
head core (``facesketch.core.head.make_head``) and kept up to date by live update.

The arrays come from ``facesketch.core.blender_head`` (bpy-free); this module only puts them
into Blender. Shape keys in Blender are absolute positions: each key is written as basis +
delta. During a drag the deltas of the last Reconstruct are kept (only the basis moves under
them) and only the keys in use (value != 0) are rewritten, the others when the drag ends, when
all the deltas are recomputed for the new head (``refresh_keys``; also before a save).
"""

import tempfile
import time
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix

from facesketch.core import blender_head as bh
from facesketch.core import blender_logic as bl
from facesketch.core import session as _session

from . import operators as ops

#: The deltas the keys were last written with: {"mesh": name, "names": [...], "deltas": [E, 3V]}
_KEYS: dict = {}
#: part object name -> (kind, proxy, texture): what HeadModel.part needs to fit it again
_PARTS: dict = {}
#: Milliseconds each live re-solve spent on the head (HeadModel.solve, parts, keys, foreach_set).
TIMINGS: list = []
#: The last live update's steps (ms): solve (HeadModel.solve), keys (mesh + 57 keys), parts.
LAST: dict = {}


def forget() -> None:
    """Drop the cached deltas and part sources (undo, redo, file load: read them again)."""
    _KEYS.clear()
    _PARTS.clear()


# ---------------------------------------------------------------- the head core
def head_core(rec):
    """(head module, HeadModel, expression table) of the loaded model; FaceSketchError naming
    the file when the bundle has no (usable) head assets. Checked before the scene changes."""
    from facesketch.core import head as _head

    try:
        hm = _head.head_model(rec)
        tab = _head.expression_table(rec)
    except (OSError, ValueError) as exc:  # BundleError / HeadAssetsMissing are ValueErrors
        raise ops.FaceSketchError(f"the head output needs the model's head assets: {exc} "
                                  "(Output: Face still works)") from None
    return _head, hm, tab


def options(scene) -> tuple[str, str]:
    s = scene.facesketch
    return bl.cli_word(s.iris), s.eyebrows


# ---------------------------------------------------------------- bpy helpers
def remove_object(obj) -> None:
    """Remove an object and its mesh (with its shape keys) when nothing else uses it."""
    data = obj.data if obj.type == 'MESH' else None
    for child in list(obj.children):
        child.parent = None
    bpy.data.objects.remove(obj)
    if data is not None and data.users == 0:
        bpy.data.meshes.remove(data)


def mesh_object(scene, name, arrays):
    """The named mesh object with this topology (made, or its vertices updated)."""
    co, _loops, starts, _totals, _uvs = arrays
    obj = bpy.data.objects.get(name)
    if obj is not None and (obj.type != 'MESH' or len(obj.data.vertices) * 3 != len(co)
                            or len(obj.data.polygons) != len(starts)):
        remove_object(obj)
        obj = None
    if obj is None:
        obj = bpy.data.objects.new(name, ops.mesh_from_arrays(name, arrays))
    else:
        set_co(obj.data, co)
    if obj.name not in scene.collection.objects:
        scene.collection.objects.link(obj)
    return obj


def set_positions(mesh, co) -> None:
    """Write the vertex positions: through the ``position`` attribute (Blender 3.5+), ~100x
    faster than ``vertices.foreach_set("co")`` (0.005 ms vs 0.3-0.5 ms for 4,000 vertices)."""
    attr = mesh.attributes.get("position")
    if attr is not None and attr.data_type == 'FLOAT_VECTOR' and attr.domain == 'POINT':
        attr.data.foreach_set("vector", co)
    else:
        mesh.vertices.foreach_set("co", co)


def set_co(mesh, co) -> None:
    set_positions(mesh, co)
    keys = mesh.shape_keys
    if keys is not None and keys.reference_key is not None:
        key_points(keys.reference_key).foreach_set("co", co)
    mesh.update()


def file_image(name, path):
    """The bundle's PNG at ``path`` as a packed image named ``name`` (reused when it is the
    same file)."""
    im = bpy.data.images.get(name)
    if im is not None and im.filepath == str(path) and im.packed_file is not None:
        return im
    if im is not None:
        bpy.data.images.remove(im)
    try:
        im = bpy.data.images.load(str(path), check_existing=False)
    except RuntimeError as exc:
        raise ops.FaceSketchError(f"{path}: cannot be read as an image ({exc})") from None
    im.name = name
    im.pack()
    return im


def brow_image(name, part):
    """The eyebrow card as head.brow_texture makes it (alpha x BROW_ALPHA_GAIN, the tint as
    colour; the material takes its colour from the tint) as a packed image ``name``."""
    from facesketch.core import head as _head
    from facesketch.core import png as _png

    data = _png.encode_png(_head.brow_texture(part.texture, part.tint))
    with tempfile.TemporaryDirectory(prefix="facesketch-") as tmp:
        path = Path(tmp) / Path(str(part.texture)).name
        path.write_bytes(data)
        im = file_image(name, path)
    return im


def set_material(obj, mat) -> None:
    if not obj.data.materials:
        obj.data.materials.append(mat)
    elif obj.data.materials[0] != mat:
        obj.data.materials[0] = mat


def part_material(name, image, kind, alpha, tint):
    """A Principled BSDF with the part's image; alpha cards (brows, lashes, the eyes' cornea)
    take the image's alpha and render dithered (hashed); the brows' colour is their tint."""
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    nt = ops.node_tree(mat, enable=True)
    bsdf = next((n for n in nt.nodes if n.type == 'BSDF_PRINCIPLED'), None)
    if bsdf is None:
        bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
        out = next((n for n in nt.nodes if n.type == 'OUTPUT_MATERIAL'), None) or \
            nt.nodes.new("ShaderNodeOutputMaterial")
        nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    tex = nt.nodes.get("FaceSketch Texture") or nt.nodes.new("ShaderNodeTexImage")
    tex.name = tex.label = "FaceSketch Texture"
    tex.location = (bsdf.location.x - 320, bsdf.location.y)
    tex.image = image
    base = ops.bsdf_input(bsdf, "Base Color")
    for link in list(nt.links):
        if link.to_socket == base or link.to_socket == bsdf.inputs["Alpha"]:
            nt.links.remove(link)
    if tint is None:
        nt.links.new(tex.outputs["Color"], base)
    else:
        base.default_value = bh.srgb_to_linear(tint) + (1.0,)
    if alpha:
        nt.links.new(tex.outputs["Alpha"], bsdf.inputs["Alpha"])
        if hasattr(mat, "surface_render_method"):   # Blender 4.2+ (EEVEE Next)
            mat.surface_render_method = 'DITHERED'
        if hasattr(mat, "blend_method"):
            try:
                mat.blend_method = 'HASHED'
            except TypeError:
                pass
    for sname, value in bh.PART_SHADING.get(kind, {}).items():
        try:
            ops.bsdf_input(bsdf, sname).default_value = value
        except KeyError:
            pass
    mat.use_backface_culling = False
    return mat


# ---------------------------------------------------------------- shape keys
def key_points(kb):
    """A key's positions for foreach_get/set: ``ShapeKey.points`` (Blender 4.1+: ~60x faster
    than ``data``, a generic collection: 57 keys of 4,278 vertices in 0.3-0.5 ms, not 20-30)."""
    return kb.points if hasattr(kb, "points") else kb.data


def write_keys(obj, names, deltas_b, basis_co) -> None:
    """One shape key per expression (Basis first), each key = basis + delta."""
    mesh = obj.data
    keys = mesh.shape_keys
    have = [k.name for k in keys.key_blocks] if keys is not None else []
    if have != [bh.BASIS] + list(names):
        if keys is not None:
            obj.shape_key_clear()
        obj.shape_key_add(name=bh.BASIS, from_mix=False)
        for n in names:
            obj.shape_key_add(name=n, from_mix=False)
        keys = mesh.shape_keys
        keys.use_relative = True
    blocks = keys.key_blocks
    key_points(blocks[0]).foreach_set("co", basis_co)
    coords = bh.key_coordinates(basis_co, deltas_b)
    for k in range(len(names)):
        key_points(blocks[k + 1]).foreach_set("co", coords[k])
    _KEYS.update(mesh=mesh.name, names=list(names), deltas=deltas_b, stale=False)
    mesh.update()


def cached_deltas(obj):
    """The deltas the head's keys were written with (read back from the keys after a reload)."""
    mesh = obj.data
    keys = mesh.shape_keys
    if keys is None or len(keys.key_blocks) < 2:
        return None, None
    names = [k.name for k in keys.key_blocks[1:]]
    if _KEYS.get("mesh") == mesh.name and _KEYS.get("names") == names and \
            _KEYS["deltas"].shape[1] == 3 * len(mesh.vertices):
        return names, _KEYS["deltas"]
    n = 3 * len(mesh.vertices)
    basis = np.empty(n, np.float32)
    key_points(keys.key_blocks[0]).foreach_get("co", basis)
    d = np.empty((len(names), n), np.float32)
    for k, kb in enumerate(keys.key_blocks[1:]):
        key_points(kb).foreach_get("co", d[k])
    d -= basis[None, :]
    _KEYS.update(mesh=mesh.name, names=names, deltas=d, stale=False)
    return names, d


# ---------------------------------------------------------------- build and update
def build(context, rec, face_obj, texture_key=None):
    """Reconstruct's head step: the head of the face just solved (sess.last_solve), through
    the head core's make_head, as FaceSketch Head with its shape keys and the parts."""
    scene = context.scene
    sess = _session.get()
    head_mod, _hm, _tab = head_core(rec)
    iris, brows = options(scene)
    tone = np.asarray(rec.model.skin_tones.means)[int(scene.facesketch.skin_tone)]
    tex = sess.face_texture
    try:
        out = head_mod.make_head(rec, sess.last_solve.vertices, iris, brows, face_texture=tex,
                                 texture_subject=bh.texture_subject(texture_key or
                                                                    sess.face_texture_key),
                                 skin_rgb=tone)
    except (OSError, ValueError) as exc:
        raise ops.FaceSketchError(f"the head: {exc}") from None
    head = out.head
    arrays = bh.head_arrays(head)
    obj = mesh_object(scene, bh.HEAD_OBJECT, arrays)
    if out.texture is not None:
        image = ops.image_from_array(bh.HEAD_OBJECT + " Texture", out.texture)
        set_material(obj, ops.textured_material(bh.HEAD_OBJECT, image))   # the face's skin
    write_keys(obj, out.expression_names, bh.blender_deltas(out.expression_deltas), arrays[0])
    obj.matrix_world = face_obj.matrix_world.copy()
    obj["facesketch_hm08_vertices"] = len(head.hm08_vertices)
    obj["facesketch_iris"] = iris
    obj["facesketch_eyebrows"] = brows
    for kind, part in out.parts.items():
        name = bh.PART_OBJECTS[kind]
        pobj = mesh_object(scene, name, bh.part_arrays(part))
        if kind == "eyebrows":  # the card with its alpha boosted, as the CLI writes it
            image = brow_image(name + " Texture", part)
        else:
            image = file_image(name + " Texture", part.texture)
        set_material(pobj, part_material(name, image, kind, part.alpha, part.tint))
        pobj.parent = obj
        pobj.matrix_parent_inverse = Matrix.Identity(4)
        pobj.matrix_basis = Matrix.Identity(4)
        pobj["fs_proxy"], pobj["fs_texture"] = bh.part_source(part)
        pobj["fs_part"] = kind
        _PARTS[name] = (kind,) + bh.part_source(part)
    # the face is the head's face region: hidden, so the two do not z-fight (it still updates)
    face_obj.hide_render = True
    try:
        face_obj.hide_set(True)
    except RuntimeError:
        pass
    return obj, out


def show_face(face_obj) -> None:
    """Output: Face again: the face is shown (build hid it under the head)."""
    face_obj.hide_render = False
    try:
        face_obj.hide_set(False)
    except RuntimeError:
        pass


def live_update(rec, face_obj, vertices_mm):
    """Move the head and its parts onto a re-solved face (HeadModel.solve, matrix products);
    the keys keep their deltas (basis + delta). Returns the time taken in ms, or None when
    there is no head."""
    obj = bpy.data.objects.get(bh.HEAD_OBJECT)
    if obj is None or obj.type != 'MESH':
        return None
    t0 = time.perf_counter()
    from facesketch.core import head as _head

    hm = _head.head_model(rec)
    head = hm.solve(vertices_mm, info=False)
    co = bh.blender_co(head.vertices)
    if len(co) != 3 * len(obj.data.vertices):
        return None
    t1 = time.perf_counter()
    names, deltas = cached_deltas(obj)
    set_positions(obj.data, co)
    if names is not None:
        blocks = obj.data.shape_keys.key_blocks
        key_points(blocks[0]).foreach_set("co", co)
        # the keys in use now (value != 0) follow at once, as basis + delta; the others do not
        # change the shape and are rewritten when the drag ends (refresh_keys): 57 keys cost
        # ~1 ms a re-solve, the budget is 3 ms for the whole head
        values = np.empty(len(blocks), np.float32)
        blocks.foreach_get("value", values)
        used = np.flatnonzero(values[1:])
        for k in used:
            key_points(blocks[int(k) + 1]).foreach_set("co", co + deltas[k])
        _KEYS["stale"] = len(used) < len(names)
    obj.data.update_tag()  # the depsgraph re-evaluates it (mesh.update() costs ~0.3 ms more)
    obj.matrix_world = face_obj.matrix_world.copy()
    t2 = time.perf_counter()
    objects = bpy.data.objects
    children, sources = {}, {}
    for name in bh.PART_OBJECTS.values():  # by name: Object.children scans every object
        child = objects.get(name)
        if child is None or child.type != 'MESH' or child.parent != obj:
            continue
        src = _PARTS.get(name)
        if src is None:
            if "fs_proxy" not in child:
                continue
            src = _PARTS[name] = (child.get("fs_part", ""), child["fs_proxy"], child["fs_texture"])
        children[name], sources[name] = child, src[1]
    if sources:  # all the parts' proxy rules in one batched product
        for name, v in hm.parts_vertices(head, sources).items():
            child = children[name]
            pco = bh.blender_co(v)
            if len(pco) == 3 * len(child.data.vertices):
                set_positions(child.data, pco)
                child.data.update_tag()
    t3 = time.perf_counter()
    LAST.update(solve=(t1 - t0) * 1e3, keys=(t2 - t1) * 1e3, parts=(t3 - t2) * 1e3)
    return (t3 - t0) * 1000.0


def refresh_keys(rec, vertices_mm=None) -> bool:
    """After a drag: the expression deltas recomputed for the new head (as make_head does)."""
    obj = bpy.data.objects.get(bh.HEAD_OBJECT)
    sess = _session.get()
    if obj is None or obj.type != 'MESH' or obj.data.shape_keys is None:
        return False
    if vertices_mm is None:
        if sess.last_solve is None:
            return False
        vertices_mm = sess.last_solve.vertices
    from facesketch.core import expressions as _expressions
    from facesketch.core import head as _head

    hm = _head.head_model(rec)
    tab = _head.expression_table(rec)
    head = hm.solve(vertices_mm)
    names = [k.name for k in obj.data.shape_keys.key_blocks[1:]]
    if names != list(tab.names) or 3 * hm.n_head != 3 * len(obj.data.vertices):
        return False
    d = _expressions.for_face(tab, None, head.all_vertices)[:, :hm.n_head]
    write_keys(obj, names, bh.blender_deltas(d), bh.blender_co(head.vertices))
    return True


def head_objects(scene=None):
    """The head and its parts (those that exist), head first."""
    obj = bpy.data.objects.get(bh.HEAD_OBJECT)
    out = [obj] if obj is not None and obj.type == 'MESH' else []
    for name in bh.PART_OBJECTS.values():
        p = bpy.data.objects.get(name)
        if p is not None and p.type == 'MESH':
            out.append(p)
    if scene is not None:
        out = [o for o in out if o.name in scene.objects]
    return out
