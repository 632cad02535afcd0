"""The head output's objects: ``FaceSketch Head`` (hm08 head and neck, the head texture, one
shape key per expression) and its parts as children (``FaceSketch Eyes`` ...), built from the
head stage (``facesketch.core.pipeline.head_of``) and kept up to date by live update.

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
from facesketch.core import pipeline
from facesketch.core import session as _session

from . import blender_data as bd
from . import scene as sc
from .errors import FaceSketchError

#: The deltas the keys were last written with: {"mesh": name, "names": [...], "deltas": [E, 3V]}
_KEYS: dict = {}
#: The same per part object: name -> {"mesh": name, "names": [...], "deltas": [E, 3V]}
_PART_KEYS: dict = {}
#: part object name -> (kind, proxy, texture): what HeadModel.part needs to fit it again
_PARTS: dict = {}
#: The cartoon head's (FaceSketch Cartoon Head) cached deltas and part sources, as the three
#: above (it follows the cartoon's re-solve when Cartoon follows is on: follow_cartoon_head).
_CARTOON_KEYS: dict = {}
_CARTOON_PART_KEYS: dict = {}
_CARTOON_PARTS: dict = {}
#: Milliseconds each live re-solve spent on the head (HeadModel.solve, parts, keys, foreach_set).
TIMINGS: list = []
#: The last live update's steps (ms): solve (HeadModel.solve), keys (mesh + 57 keys), parts.
LAST: dict = {}


def forget() -> None:
    """Drop the cached deltas and part sources (undo, redo, file load: read them again)."""
    _KEYS.clear()
    _PART_KEYS.clear()
    _CARTOON_KEYS.clear()
    _CARTOON_PART_KEYS.clear()
    _CARTOON_PARTS.clear()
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
        raise FaceSketchError(f"the head output needs the model's head assets: {exc} "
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
        obj = bpy.data.objects.new(name, bd.mesh_from_arrays(name, arrays))
    else:
        set_co(obj.data, co)
    if obj.name not in scene.collection.objects:
        scene.collection.objects.link(obj)
    return obj


def set_co(mesh, co) -> None:
    bd.set_positions(mesh, co)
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
        raise FaceSketchError(f"{path}: cannot be read as an image ({exc})") from None
    im.name = name
    im.pack()
    return im


def part_image(name, part):
    """The part's texture as the CLI writes it (head.part_texture: the eyebrow card with its
    alpha boosted and the tint as colour, a corrected iris; else the bundle's PNG) as a packed
    image ``name``, and its pixels (H x W x 4 float32, for visible_faces and card_tint)."""
    from facesketch.core import head as _head
    from facesketch.core import images as _images
    from facesketch.core import png as _png

    rgba = _head.part_texture(part)
    if rgba is None:
        return file_image(name, part.texture), np.asarray(_images.read_image(part.texture))
    with tempfile.TemporaryDirectory(prefix="facesketch-") as tmp:
        path = Path(tmp) / Path(str(part.texture)).name
        path.write_bytes(_png.encode_png(rgba))
        im = file_image(name, path)
    return im, rgba


def part_material(name, image, kind, alpha, tint):
    """A Principled BSDF with the part's one image (glTF-clean); alpha cards (brows, lashes:
    blender_head.ALPHA_CARDS) take only the image's alpha, render dithered (hashed) and have
    their tint as colour; the other parts are opaque, coloured by the image."""
    mat, nt, bsdf, tex = bd.image_material(name, image)
    base = bd.bsdf_input(bsdf, "Base Color")
    for link in list(nt.links):
        if link.to_socket == base or link.to_socket == bsdf.inputs["Alpha"]:
            nt.links.remove(link)
    if tint is None:
        nt.links.new(tex.outputs["Color"], base)
    else:
        base.default_value = bh.srgb_to_linear(tint) + (1.0,)
    if alpha:
        nt.links.new(tex.outputs["Alpha"], bsdf.inputs["Alpha"])
    bsdf.inputs["Alpha"].default_value = 1.0
    if hasattr(mat, "surface_render_method"):   # Blender 4.2+ (EEVEE Next): opaque at alpha 1
        mat.surface_render_method = 'DITHERED'
    elif hasattr(mat, "blend_method"):
        try:
            mat.blend_method = 'HASHED' if alpha else 'OPAQUE'
        except TypeError:
            pass
    for sname, value in bh.PART_SHADING.get(kind, {}).items():
        try:
            bd.bsdf_input(bsdf, sname).default_value = value
        except KeyError:
            pass
    mat.use_backface_culling = False
    return mat


# ---------------------------------------------------------------- shape keys
def key_points(kb):
    """A key's positions for foreach_get/set: ``ShapeKey.points`` (Blender 4.1+: ~60x faster
    than ``data``, a generic collection: 57 keys of 4,278 vertices in 0.3-0.5 ms, not 20-30)."""
    return kb.points if hasattr(kb, "points") else kb.data


def write_keys(obj, names, deltas_b, basis_co, cache=None) -> None:
    """One shape key per expression (Basis first), each key = basis + delta; ``cache``: the
    dict the deltas are kept in (the head's ``_KEYS`` when None)."""
    mesh = obj.data
    keys = mesh.shape_keys
    have = [k.name for k in keys.key_blocks] if keys is not None else []
    if have != [bh.BASIS] + list(names):
        if keys is not None:
            obj.shape_key_clear()
        obj.shape_key_add(name=bh.BASIS, from_mix=False)
        for n in names:
            # off at first: Blender 5 adds a new key at value 1 (4.x at 0)
            obj.shape_key_add(name=n, from_mix=False).value = 0.0
        keys = mesh.shape_keys
        keys.use_relative = True
    blocks = keys.key_blocks
    key_points(blocks[0]).foreach_set("co", basis_co)
    coords = bh.key_coordinates(basis_co, deltas_b)
    for k in range(len(names)):
        key_points(blocks[k + 1]).foreach_set("co", coords[k])
    (_KEYS if cache is None else cache).update(mesh=mesh.name, names=list(names),
                                               deltas=deltas_b, stale=False)
    mesh.update()


def drive_keys(part_obj, head_obj) -> None:
    """Each of the part's expression keys driven by the head's key of the same name (an
    AVERAGE driver of one SINGLE_PROP variable: no Python expression, so it runs without
    auto-run scripts), so one slider on the head moves the head and all its parts."""
    head_key = head_obj.data.shape_keys
    keys = part_obj.data.shape_keys
    if head_key is None or keys is None:
        return
    have = {fc.data_path: fc for fc in (keys.animation_data.drivers
                                        if keys.animation_data else [])}
    for kb in keys.key_blocks[1:]:
        path = f'key_blocks["{kb.name}"].value'
        fc = have.get(path) or kb.driver_add("value")
        drv = fc.driver
        drv.type = 'AVERAGE'
        var = drv.variables[0] if len(drv.variables) else drv.variables.new()
        var.name = "head"
        var.type = 'SINGLE_PROP'
        t = var.targets[0]
        t.id_type = 'KEY'
        t.id = head_key
        t.data_path = path


def cached_deltas(obj, cache=None):
    """The deltas the keys were written with (read back from the keys after a reload);
    ``cache`` as for write_keys."""
    cache = _KEYS if cache is None else cache
    mesh = obj.data
    keys = mesh.shape_keys
    if keys is None or len(keys.key_blocks) < 2:
        return None, None
    names = [k.name for k in keys.key_blocks[1:]]
    if cache.get("mesh") == mesh.name and cache.get("names") == names and \
            cache["deltas"].shape[1] == 3 * len(mesh.vertices):
        return names, cache["deltas"]
    n = 3 * len(mesh.vertices)
    basis = np.empty(n, np.float32)
    key_points(keys.key_blocks[0]).foreach_get("co", basis)
    d = np.empty((len(names), n), np.float32)
    for k, kb in enumerate(keys.key_blocks[1:]):
        key_points(kb).foreach_get("co", d[k])
    d -= basis[None, :]
    cache.update(mesh=mesh.name, names=names, deltas=d, stale=False)
    return names, d


# ---------------------------------------------------------------- build and update
def build(context, rec, face_obj, texture_key=None):
    """Reconstruct's head step: the head of the face just solved (sess.last_solve), through
    the head core's make_head, as FaceSketch Head with its shape keys and the parts."""
    scene = context.scene
    sess = _session.get()
    head_mod, _hm, _tab = head_core(rec)
    iris, brows = options(scene)
    try:
        out = pipeline.head_of(rec, sess.last_solve.vertices, sc.settings_of(scene), iris, brows,
                               sess.face_texture,
                               bh.texture_subject(texture_key or sess.face_texture_key))
    except (OSError, ValueError) as exc:
        raise FaceSketchError(f"the head: {exc}") from None
    obj = head_objects_of(scene, out, face_obj, bh.HEAD_OBJECT, bh.PART_OBJECTS, _KEYS,
                          _PART_KEYS, _PARTS)
    obj["facesketch_iris"] = iris
    obj["facesketch_eyebrows"] = brows
    # the face is the head's face region: hidden, so the two do not z-fight (it still updates);
    # a head Output: Face hid is shown again
    _set_hidden(face_obj, True)
    for o in head_objects():
        if o.get(HIDDEN_FOR_FACE):
            del o[HIDDEN_FOR_FACE]
            _set_hidden(o, False)
    return obj, out


def head_objects_of(scene, out, face_obj, head_name, part_names, keys, part_keys, sources):
    """A make_head output as Blender objects: the head ``head_name`` (placed like
    ``face_obj``, its texture, one shape key per expression) and its parts as children
    (``part_names``: kind -> object name), their keys driven by the head's. ``keys`` /
    ``part_keys``: the dicts the written deltas are cached in; ``sources``: where the parts'
    proxy rules are noted for live update (None: not followed live)."""
    head = out.head
    arrays = bh.head_arrays(head)
    obj = mesh_object(scene, head_name, arrays)
    if out.texture is not None:
        image = bd.image_from_array(bl.texture_image_name(head_name), out.texture)
        bd.set_material(obj, bd.textured_material(head_name, image))   # the face's skin
    write_keys(obj, out.expression_names, bh.blender_deltas(out.expression_deltas), arrays[0],
               keys)
    obj.matrix_world = face_obj.matrix_world.copy()
    obj["facesketch_hm08_vertices"] = len(head.hm08_vertices)
    for kind, part in out.parts.items():
        name = part_names[kind]
        image, rgba = part_image(bl.texture_image_name(name), part)
        card = kind in bh.ALPHA_CARDS
        # opaque parts: faces transparent all over (the eyes' cornea shell) left out
        pobj = mesh_object(scene, name, bh.part_arrays(
            part, None if card else bh.visible_faces(part, rgba)))
        tint = part.tint if part.tint is not None else (bh.card_tint(rgba) if card else None)
        bd.set_material(pobj, part_material(name, image, kind, card, tint))
        pobj.parent = obj
        pobj.matrix_parent_inverse = Matrix.Identity(4)
        pobj.matrix_basis = Matrix.Identity(4)
        pobj["fs_proxy"], pobj["fs_texture"] = bh.part_source(part)
        pobj["fs_part"] = kind
        if sources is not None:
            sources[name] = (kind,) + bh.part_source(part)
        if out.part_deltas is not None:  # the same keys, driven by the head's
            write_keys(pobj, out.expression_names, bh.blender_deltas(out.part_deltas[kind]),
                       bh.blender_co(part.vertices), part_keys.setdefault(name, {}))
            drive_keys(pobj, obj)
    return obj


def _show_cartoon_head(obj, cartoon_obj) -> None:
    """The cartoon head ``obj`` and its parts shown (an Output: Face hide undone), the cartoon
    face ``cartoon_obj`` hidden under it."""
    _set_hidden(cartoon_obj, True)
    for o in [obj] + [bpy.data.objects.get(n) for n in bh.CARTOON_PART_OBJECTS.values()]:
        if o is not None:
            _set_hidden(o, False)
            if o.get(HIDDEN_FOR_FACE):
                del o[HIDDEN_FOR_FACE]


def build_cartoon_head(context, rec, cartoon_obj, texture, weight):
    """Make Cartoon with Output: Head: the cartoon face (``cartoon_obj``, FaceSketch Cartoon,
    its vertices read back in mm) stitched into a head as make_head does for ``--output head
    --cartoon``: FaceSketch Cartoon Head with its parts (FaceSketch Cartoon Eyes, ...), its
    texture the cartoon texture ``texture`` Poisson-blended into the skin with the cartoon's
    colour across the head (Eq. 5's ``weight``: the skin's detail kept by 1 - weight), the same
    57 keys. The cartoon face is hidden under it. Its shape follows the cartoon's re-solve
    when Cartoon follows is on (follow_cartoon_head); its texture and keys' deltas are Make
    Cartoon's. Returns the head object."""
    scene = context.scene
    sess = _session.get()
    head_mod, _hm, _tab = head_core(rec)
    iris, brows = options(scene)
    verts = bd.mesh_vertices_mm(cartoon_obj.data).astype(np.float64)
    try:
        out = pipeline.head_of(rec, verts, sc.settings_of(scene), iris, brows, texture,
                               bh.texture_subject(sess.face_texture_key), float(weight))
    except (OSError, ValueError) as exc:
        raise FaceSketchError(f"the cartoon head: {exc}") from None
    _CARTOON_KEYS.clear()
    _CARTOON_PART_KEYS.clear()
    _CARTOON_PARTS.clear()
    from . import cartoon_slider

    cartoon_slider.remove_mix(None, bh.CARTOON_HEAD_OBJECT)  # a slider head's Mix node
    obj = head_objects_of(scene, out, cartoon_obj, bh.CARTOON_HEAD_OBJECT,
                          bh.CARTOON_PART_OBJECTS, _CARTOON_KEYS, _CARTOON_PART_KEYS,
                          _CARTOON_PARTS)
    if "facesketch_slider_of" in obj:
        del obj["facesketch_slider_of"]
    _show_cartoon_head(obj, cartoon_obj)
    return obj


def build_slider_cartoon_head(context, rec, cartoon_obj, face_keys, face_solve, texture0,
                              texture1):
    """Make Cartoon with Output: Head and As slider: FaceSketch Cartoon Head is the human head
    (make_head of the slider's basis x(0), its 57 expression keys and the parts as for the
    head) plus the slider's keys, built by ``cartoon_keys.head_keys``: ``Cartoon`` (the head of
    x(1) minus the head of x(0)) and the correctives, each driven by the Cartoon value of the
    slider cartoon ``cartoon_obj`` (its keys ``face_keys``, Eq. 5's blend ``face_solve(s)``),
    within HEAD_TOLERANCE_MM of the head of the true blend at any weight probed. The parts get
    the same keys through their proxy rule (linear in the head's vertices) and the same
    drivers; the material mixes the head textures at 0 (the human head's) and 1 (``texture1``,
    the cartoon texture at weight 1, with the cartoon's colour across the head) by the same
    value. The cartoon face is hidden under it. Returns the head object."""
    from types import SimpleNamespace

    from facesketch.core import cartoon_keys as _ck

    from . import cartoon_slider

    scene = context.scene
    sess = _session.get()
    head_mod, hm, _tab = head_core(rec)
    iris, brows = options(scene)
    subject = bh.texture_subject(sess.face_texture_key)
    try:
        out = pipeline.head_of(rec, face_keys.basis, sc.settings_of(scene), iris, brows,
                               texture0, subject)
        tex1, _info = head_mod.head_texturer(rec, texture1.shape[0]).make(
            texture1, int(subject or 0), 1.0)
        keys = _ck.head_keys(face_keys, face_solve,
                             lambda x: hm.solve(x, info=False).all_vertices)
    except (OSError, ValueError) as exc:
        raise FaceSketchError(f"the cartoon head: {exc}") from None
    _CARTOON_KEYS.clear()
    _CARTOON_PART_KEYS.clear()
    _CARTOON_PARTS.clear()
    name = bh.CARTOON_HEAD_OBJECT
    texture0_head, out.texture = out.texture, tex1  # head_objects_of's image: the one at 1
    obj = head_objects_of(scene, out, cartoon_obj, name, bh.CARTOON_PART_OBJECTS,
                          _CARTOON_KEYS, _CARTOON_PART_KEYS, _CARTOON_PARTS)
    slider = cartoon_obj.data.shape_keys
    nh = hm.n_head
    cartoon_slider.add_driven_keys(obj, out.head.vertices, keys, slider, lambda o: o[:nh])
    kinds = {kind: part.name for kind, part in out.parts.items()}
    # the proxy rule is affine in the head's vertices: a key's offset maps through its linear
    # part (the rule of the offset minus the rule of zero, the constant offsets)
    zero = hm.parts_vertices(SimpleNamespace(all_vertices=np.zeros_like(keys.basis)), kinds)
    for kind, part in out.parts.items():
        pobj = bpy.data.objects.get(bh.CARTOON_PART_OBJECTS[kind])
        if pobj is None or pobj.parent != obj or pobj.data.shape_keys is None:
            continue

        def offset(o, kind=kind):
            v = hm.parts_vertices(SimpleNamespace(all_vertices=o), {kind: kinds[kind]})[kind]
            return v - zero[kind]
        cartoon_slider.add_driven_keys(pobj, part.vertices, keys, slider, offset)
    image1 = bd.node_tree(obj.data.materials[0]).nodes[bd.TEXTURE_NODE].image
    image0 = bd.image_from_array(bl.texture_image_name(name) + " 0", texture0_head)
    cartoon_slider.set_mix_material(obj, name, image0, image1, key_id=slider)
    obj["facesketch_slider_of"] = cartoon_obj.name
    _show_cartoon_head(obj, cartoon_obj)
    return obj


#: Custom property of a head Output: Face has hidden (live update leaves it alone; the next
#: head Reconstruct shows it again).
HIDDEN_FOR_FACE = "fs_hidden_for_face"


def _set_hidden(obj, hidden: bool) -> None:
    obj.hide_render = hidden
    if not hidden:
        obj.hide_viewport = False
    try:
        obj.hide_set(hidden)
    except RuntimeError:  # not in the view layer
        pass


def show_face(face_obj) -> list:
    """Output: Face again: the face is shown (build hid it under the head) and the head and
    the cartoon head, with their parts, are hidden (viewport and render; kept, with any
    keyframes on their keys, for Output: Head). Returns the names hidden."""
    _set_hidden(face_obj, False)
    return hide_heads(head_objects()) + hide_heads(head_objects(cartoon=True))


def hide_heads(objs) -> list:
    """Hide ``objs`` (a head and its parts) in the viewport and renders, marked as hidden
    for Output: Face. Returns the names of those that were visible."""
    hidden = []
    for obj in objs:
        if not obj.hide_render or obj.visible_get():
            hidden.append(obj.name)
        _set_hidden(obj, True)
        obj[HIDDEN_FOR_FACE] = True
    return hidden


def show_object(obj) -> None:
    """Show ``obj`` (viewport and render), e.g. the cartoon Make Cartoon just built."""
    _set_hidden(obj, False)


def remove_heads(objs) -> list:
    """Remove ``objs`` (a head and its parts, head_objects' list). Returns their names."""
    names = [o.name for o in objs]
    for obj in reversed(objs):  # the parts first
        remove_object(obj)
    return names


def follow_keys(obj, co, used=None, cache=None):
    """A live re-solve's new basis ``co`` (flat, Blender frame) into the mesh and its Basis
    key; the keys in use (value != 0; for a part: the head's ``used``, its drivers copy the
    head's values) follow at once as basis + the cached delta. The others do not change the
    shape and are rewritten when the drag ends (refresh_keys): 57 keys cost ~1 ms a re-solve,
    the budget is 3 ms for the whole head. Returns the indices of the keys in use."""
    bd.set_positions(obj.data, co)
    keys = obj.data.shape_keys
    if keys is None or len(keys.key_blocks) < 2:
        return used
    names, deltas = cached_deltas(obj, cache)
    blocks = keys.key_blocks
    key_points(blocks[0]).foreach_set("co", co)
    if used is None:
        values = np.empty(len(blocks), np.float32)
        blocks.foreach_get("value", values)
        used = np.flatnonzero(values[1:])
    for k in used:
        if k < len(names):
            key_points(blocks[int(k) + 1]).foreach_set("co", co + deltas[k])
    (_KEYS if cache is None else cache)["stale"] = len(used) < len(names)
    return used


def live_update(rec, face_obj, vertices_mm):
    """Move the head and its parts onto a re-solved face (HeadModel.solve, matrix products);
    the keys keep their deltas (basis + delta). Returns the time taken in ms, or None when
    there is no head."""
    return _follow(rec, face_obj, vertices_mm, bh.HEAD_OBJECT, bh.PART_OBJECTS, _KEYS,
                   _PART_KEYS, _PARTS, LAST)


def follow_cartoon_head(rec, cartoon_obj, vertices_mm):
    """Move FaceSketch Cartoon Head and its parts onto the cartoon's re-solved face
    (``vertices_mm``, the cartoon surface in mm), as live_update moves the head: the cartoon
    re-solve of Cartoon follows (faces.cartoon_surface) calls it. The keys keep their deltas.
    Returns the time taken in ms, or None when there is no (visible) cartoon head."""
    from . import cartoon_slider

    if cartoon_slider.has_keys(bpy.data.objects.get(bh.CARTOON_HEAD_OBJECT)):
        return None  # a slider head (As slider) is rebuilt by Make Cartoon, not followed
    return _follow(rec, cartoon_obj, vertices_mm, bh.CARTOON_HEAD_OBJECT,
                   bh.CARTOON_PART_OBJECTS, _CARTOON_KEYS, _CARTOON_PART_KEYS, _CARTOON_PARTS,
                   None, every_key=True)


def _follow(rec, face_obj, vertices_mm, head_name, part_names, keys, part_keys, sources,
            last, every_key=False):
    """live_update for the head ``head_name`` (its parts ``part_names``, caches ``keys``,
    ``part_keys``, ``sources``; ``last``: the dict the step timings go to, or None).
    ``every_key``: all the expression keys follow (basis + their delta), not only those in use
    (the cartoon head has no drag-end refresh_keys)."""
    obj = bpy.data.objects.get(head_name)
    if obj is None or obj.type != 'MESH' or obj.get(HIDDEN_FOR_FACE):
        return None
    t0 = time.perf_counter()
    from facesketch.core import head as _head

    hm = _head.head_model(rec)
    head = hm.solve(vertices_mm, info=False)
    co = bh.blender_co(head.vertices)
    if len(co) != 3 * len(obj.data.vertices):
        return None
    t1 = time.perf_counter()
    nkeys = len(obj.data.shape_keys.key_blocks) - 1 if obj.data.shape_keys is not None else 0
    used = follow_keys(obj, co, np.arange(nkeys) if every_key else None, keys)
    obj.data.update_tag()  # the depsgraph re-evaluates it (mesh.update() costs ~0.3 ms more)
    obj.matrix_world = face_obj.matrix_world.copy()
    t2 = time.perf_counter()
    objects = bpy.data.objects
    children, proxies = {}, {}
    for name in part_names.values():  # by name: Object.children scans every object
        child = objects.get(name)
        if child is None or child.type != 'MESH' or child.parent != obj:
            continue
        src = sources.get(name)
        if src is None:
            if "fs_proxy" not in child:
                continue
            src = sources[name] = (child.get("fs_part", ""), child["fs_proxy"],
                                   child["fs_texture"])
        children[name], proxies[name] = child, src[1]
    if proxies:  # all the parts' proxy rules in one batched product
        for name, v in hm.parts_vertices(head, proxies).items():
            child = children[name]
            pco = bh.blender_co(v)
            if len(pco) == 3 * len(child.data.vertices):
                follow_keys(child, pco, used, part_keys.setdefault(name, {}))
                child.data.update_tag()
    t3 = time.perf_counter()
    if last is not None:
        last.update(solve=(t1 - t0) * 1e3, keys=(t2 - t1) * 1e3, parts=(t3 - t2) * 1e3)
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
    all_d = _expressions.for_face(tab, None, head.all_vertices)
    write_keys(obj, names, bh.blender_deltas(all_d[:, :hm.n_head]), bh.blender_co(head.vertices))
    parts = {}
    for name in bh.PART_OBJECTS.values():
        child = bpy.data.objects.get(name)
        src = _PARTS.get(name) or ((child.get("fs_part", ""), child["fs_proxy"], "")
                                   if child is not None and "fs_proxy" in child else None)
        if child is not None and child.type == 'MESH' and child.parent == obj and src and \
                child.data.shape_keys is not None:
            parts[name] = (child, src[1])
    if parts:
        pv = hm.parts_vertices(head, {n: p for n, (_c, p) in parts.items()})
        pd = hm.parts_deltas(all_d, {n: p for n, (_c, p) in parts.items()})
        for name, (child, _proxy) in parts.items():
            pco = bh.blender_co(pv[name])
            if len(pco) == 3 * len(child.data.vertices):
                write_keys(child, names, bh.blender_deltas(pd[name]), pco,
                           _PART_KEYS.setdefault(name, {}))
    return True


def head_objects(scene=None, cartoon=False):
    """The head and its parts (those that exist), head first; ``cartoon``: the cartoon head's
    (FaceSketch Cartoon Head) instead."""
    obj = bpy.data.objects.get(bh.CARTOON_HEAD_OBJECT if cartoon else bh.HEAD_OBJECT)
    out = [obj] if obj is not None and obj.type == 'MESH' else []
    for name in (bh.CARTOON_PART_OBJECTS if cartoon else bh.PART_OBJECTS).values():
        p = bpy.data.objects.get(name)
        if p is not None and p.type == 'MESH':
            out.append(p)
    if scene is not None:
        out = [o for o in out if o.name in scene.objects]
    return out
