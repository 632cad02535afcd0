"""Operators ``bpy.ops.facesketch.*`` and the thin bpy helpers they share with the handlers.

The logic lives in ``core`` (blender_logic, session, reconstruct, cartoon, texture); this module
only moves data between Blender and numpy (foreach_get / foreach_set) and reports errors.
"""

import json
import math
import os
import tempfile
import traceback
from pathlib import Path

import bpy
import numpy as np
from bpy.props import BoolProperty, IntProperty, StringProperty
from mathutils import Matrix, Quaternion

from . import feedback, preferences
from facesketch.core import blender_logic as bl
from facesketch.core import session as _session

#: The installed extension's folder (its model bundle is in model/).
EXTENSION_DIR = Path(__file__).resolve().parent


class FaceSketchError(Exception):
    """A user-facing error: reported with self.report({'ERROR'}) and the operator cancels."""


# ---------------------------------------------------------------- settings and model
class ModelPathError(ValueError):
    """The model preference cannot be resolved (a ``//`` path in an unsaved .blend)."""


def model_dir(context=None) -> Path:
    """The model bundle folder: the preference (``//`` is the .blend file's folder, as
    everywhere in Blender: bpy.path.abspath), else the bundled one."""
    p = preferences.get(context)
    pref = (p.model_path if p else "").strip()
    if pref.startswith("//"):
        if not bpy.data.filepath:
            raise ModelPathError(f"the model path {pref} is relative to the .blend file, which is "
                                 "not saved yet: save the .blend, or give an absolute path in the "
                                 "add-on preferences")
        pref = os.path.normpath(bpy.path.abspath(pref))
    return bl.resolve_model_dir(pref, EXTENSION_DIR)


def texture_size(context=None) -> int:
    p = preferences.get(context)
    return int(p.texture_size) if p else 1024


#: Progress and status text for a step that blocks (feedback.Progress).
_Progress = feedback.Progress


def reconstructor(context, progress=None):
    """The session's cached Reconstructor; FaceSketchError with the build command if missing."""
    sess = _session.get()
    try:
        rec = sess.reconstructor(model_dir(context), progress)
    except ModelPathError as exc:
        raise FaceSketchError(str(exc)) from None
    except (OSError, ValueError, RuntimeError) as exc:  # missing, incomplete or corrupt bundle
        msg = str(exc)
        raise FaceSketchError(msg if "reinstall" in msg else bl.model_message(msg)) from None
    fill_swatches(context.scene, rec)
    return rec


def fill_swatches(scene, rec) -> None:
    s = scene.facesketch
    means = np.clip(np.asarray(rec.model.skin_tones.means, np.float64), 0.0, 1.0)
    if len(s.skin_swatches) == len(means) and all(
            abs(a - b) < 1e-6 for sw, m in zip(s.skin_swatches, means) for a, b in zip(sw.stored, m)):
        return
    s.skin_swatches.clear()
    for m in means:
        s.skin_swatches.add().stored = [float(c) for c in m]


def settings_of(scene):
    from facesketch.core.reconstruct import Settings

    s = scene.facesketch
    proj = bl.cli_word(s.projection)
    return Settings(gender=bl.cli_word(s.gender), ethnicity=bl.cli_word(s.ethnicity),
                    skin_tone=int(s.skin_tone), method=bl.cli_word(s.method),
                    projection=None if proj == "file" else proj)


# ---------------------------------------------------------------- sketch
def sketch_object(scene, required=True):
    s = scene.facesketch
    obj = s.sketch_object
    if obj is not None and obj.name in scene.objects and obj.type == 'EMPTY' and obj.data is not None:
        return obj
    if required:
        raise FaceSketchError("no sketch in this scene: import one first (FaceSketch > Sketch)")
    return None


def sketch_plane(sketch) -> bl.SketchPlane:
    img = sketch.data
    w, h = bl.check_image_size(img.filepath or img.name, img.size)
    return bl.SketchPlane(w, h, float(sketch.empty_display_size),
                          tuple(float(o) for o in sketch.empty_image_offset))


def front_view(context, sketch) -> int:
    """Every 3D view of the screen (none in background mode) looks at the sketch from the front,
    orthographic. Returns how many views were changed."""
    screen = getattr(context, "screen", None)
    if screen is None:
        return 0
    n = 0
    for area in screen.areas:
        if area.type != 'VIEW_3D':
            continue
        for space in area.spaces:
            if space.type == 'VIEW_3D' and space.region_3d is not None:
                r3d = space.region_3d
                r3d.view_rotation = Quaternion((math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0))
                r3d.view_perspective = 'ORTHO'
                # an axis view: the header says "Front Orthographic", not "User Orthographic"
                r3d.is_orthographic_side_view = True
                r3d.view_location = sketch.matrix_world.translation
                r3d.view_distance = 1.2 * sketch.empty_display_size
                # the landmark empties are parented to the sketch: hide the parent lines
                space.overlay.show_relationship_lines = False
                n += 1
        area.tag_redraw()
    return n


def enclosing_objects(scene, sketch):
    """Visible meshes (not FaceSketch's) whose bounding box holds the sketch's centre, such as
    the default 2 m cube: they hide the sketch and the face."""
    from mathutils import Vector

    c = sketch.matrix_world.translation
    out = []
    ours = {bl.FACE_OBJECT, bl.CARTOON_OBJECT}
    cs = scene.facesketch.cartoon_object
    for o in scene.objects:
        if o.type != 'MESH' or o.name in ours or o == cs or not o.visible_get():
            continue
        pts = [o.matrix_world @ Vector(b) for b in o.bound_box]
        lo = [min(p[k] for p in pts) for k in range(3)]
        hi = [max(p[k] for p in pts) for k in range(3)]
        if all(lo[k] < c[k] < hi[k] for k in range(3)) and min(hi[k] - lo[k] for k in range(3)) \
                > 0.5 * sketch.empty_display_size:
            out.append(o)
    return out


def load_sketch(context, filepath):
    """Load (or replace) the sketch image empty. Validates everything before changing the scene."""
    p = bl.check_sketch_path(bpy.path.abspath(filepath))
    bl.check_sketch_header(p)  # over the CLI's size limits: refused before Blender decodes it
    before = set(bpy.data.images)
    try:
        img = bpy.data.images.load(str(p), check_existing=True)
    except RuntimeError as exc:
        raise FaceSketchError(f"{p}: not an image Blender can read ({exc})") from None
    try:
        w, h = bl.check_image_size(p, img.size)
        bl.check_sketch_limits(p, w, h)
    except ValueError as exc:
        if img not in before:
            bpy.data.images.remove(img)
        raise FaceSketchError(str(exc)) from None
    if img.packed_file is None:
        img.pack()
    scene = context.scene
    obj = sketch_object(scene, required=False)
    if obj is None:
        obj = bpy.data.objects.new(bl.SKETCH_OBJECT, None)
        scene.collection.objects.link(obj)
        obj.rotation_euler = (math.pi / 2.0, 0.0, 0.0)
        obj.empty_display_size = bl.SKETCH_SIZE_M
    obj.empty_display_type = 'IMAGE'
    obj.data = img
    obj.empty_image_offset = (-0.5, -0.5)
    obj.empty_image_depth = 'BACK'
    obj.empty_image_side = 'FRONT'
    obj.show_empty_image_orthographic = True
    obj.show_empty_image_perspective = True
    obj.use_empty_image_alpha = False
    obj["facesketch_image_size"] = [w, h]
    s = scene.facesketch
    s.sketch_object = obj
    if not s.initialised:
        prefs = preferences.get(context)
        if prefs is not None:
            s.method = prefs.default_method
        s.initialised = True
    front_view(context, obj)
    return obj


def apply_landmark_size(scene) -> None:
    """Draw the landmark markers at the scene's Marker size."""
    sketch = sketch_object(scene, required=False)
    coll = landmark_collection(scene)
    if sketch is None or coll is None:
        return
    size = landmark_display_size(scene, sketch)
    for o in coll.objects:
        if o.type == 'EMPTY' and "fs_index" in o:
            o.empty_display_size = size


def landmark_display_size(scene, sketch) -> float:
    return 0.012 * float(sketch.empty_display_size) * float(scene.facesketch.landmark_size)


def apply_overlay(context) -> None:
    """Face as solid / wire / X-ray, the sketch in front and its opacity (Sketch panel)."""
    scene = context.scene
    s = scene.facesketch
    for name in (bl.FACE_OBJECT, bl.CARTOON_OBJECT):
        o = bpy.data.objects.get(name)
        if o is not None and o.type == 'MESH':
            o.display_type = 'WIRE' if s.face_display == 'WIRE' else 'TEXTURED'
    sketch = sketch_object(scene, required=False)
    if sketch is not None:
        sketch.show_in_front = bool(s.sketch_in_front)
        sketch.use_empty_image_alpha = s.sketch_opacity < 1.0
        sketch.color[3] = float(s.sketch_opacity)
    screen = getattr(context, "screen", None)
    for area in (screen.areas if screen is not None else ()):
        if area.type == 'VIEW_3D':
            for space in area.spaces:
                if space.type == 'VIEW_3D':
                    space.shading.show_xray = s.face_display == 'XRAY'
            area.tag_redraw()


# ---------------------------------------------------------------- landmarks
def landmark_collection(scene, create=False):
    coll = bpy.data.collections.get(bl.LANDMARK_COLLECTION)
    if coll is None and create:
        coll = bpy.data.collections.new(bl.LANDMARK_COLLECTION)
    if coll is not None and create and coll.name not in scene.collection.children:
        try:
            scene.collection.children.link(coll)
        except RuntimeError:
            pass
    return coll


def landmark_empties(scene, required=True):
    """The 83 landmark empties in landmarks83 order, or None/FaceSketchError."""
    coll = landmark_collection(scene)
    found = {}
    if coll is not None:
        for o in coll.objects:
            i = o.get("fs_index")
            if o.type == 'EMPTY' and isinstance(i, int) and 0 <= i < 83:
                found[i] = o
    if len(found) != 83:
        if required:
            raise FaceSketchError(f"the scene has {len(found)} of the 83 landmarks in "
                                  f"'{bl.LANDMARK_COLLECTION}': place them first (FaceSketch > "
                                  "Landmarks)")
        return None
    return [found[i] for i in range(83)]


def empties_local(empties) -> np.ndarray:
    """Landmark positions in sketch-local coordinates (83 x 3). The empties are parented to the
    sketch with an identity parent inverse, so that is their ``location``."""
    a = np.empty(83 * 3, np.float64)
    for i, o in enumerate(empties):
        a[3 * i:3 * i + 3] = o.location
    return a.reshape(83, 3)


def set_empties_local(empties, local) -> None:
    for o, p in zip(empties, np.asarray(local, np.float64)):
        o.location = tuple(p)


def placed_flags(empties) -> np.ndarray:
    return np.array([bool(o.get("fs_placed", True)) for o in empties])


def ensure_empties(scene, sketch):
    """Create the landmark empties that are missing (parented to the sketch); returns all 83."""
    sess = _session.get()
    entries = sess.landmark_entries()
    coll = landmark_collection(scene, create=True)
    existing = {o.get("fs_index"): o for o in coll.objects if o.type == 'EMPTY'}
    size = landmark_display_size(scene, sketch)
    out = []
    for i, e in enumerate(entries):
        o = existing.get(i)
        name = bl.landmark_name(i)
        if o is None:
            o = bpy.data.objects.new(name, None)
            coll.objects.link(o)
        elif o.name != name and bpy.data.objects.get(name) is None:
            o.name = name  # a scene from before the positional names
        o["fs_index"] = i
        o["fs_name"] = e["name"]
        o["fs_region"] = e["region"]
        o["fs_placed"] = True
        o.empty_display_type = bl.REGION_DISPLAY[e["region"]]
        o.empty_display_size = size
        o.color = (*bl.REGION_COLORS[e["region"]], 1.0)
        o.show_in_front = True
        if o.parent != sketch:
            o.parent = sketch
        o.matrix_parent_inverse = Matrix.Identity(4)
        out.append(o)
    return out


def set_landmarks_px(scene, sketch, empties, px, placed=None) -> None:
    plane = sketch_plane(sketch)
    set_empties_local(empties, plane.pixels_to_local(px, z=plane.landmark_z))
    if placed is not None:
        for o, p in zip(empties, placed):
            o["fs_placed"] = bool(p)
    sess = _session.get()
    sess.tracker.remember(empties_local(empties))


def scene_landmarks(scene):
    """(sketch, plane, empties, local positions, placed flags), read from the scene once."""
    sketch = sketch_object(scene)
    empties = landmark_empties(scene)
    return sketch, sketch_plane(sketch), empties, empties_local(empties), placed_flags(empties)


def scene_landmark_file(scene, where="<scene landmarks>", landmarks=None):
    _sketch, plane, _empties, local, placed = landmarks or scene_landmarks(scene)
    px = plane.local_to_pixels(local)
    cam = json.loads(scene.facesketch.camera_json) if scene.facesketch.camera_json else None
    try:
        return bl.landmark_file_from_points(px, placed, plane.width, plane.height,
                                            cam, None, where)
    except ValueError as exc:
        raise FaceSketchError(str(exc)) from None


# ---------------------------------------------------------------- Blender version differences
#: ``MeshPolygon.loop_total`` is read-only since Blender 3.6 (the face sizes follow from
#: ``loop_start``); before, it has to be written too.
LOOP_TOTAL_WRITABLE = not bpy.types.MeshPolygon.bl_rna.properties["loop_total"].is_readonly

#: Principled BSDF inputs renamed in Blender 4.0: the 4.0+ name first, then the 3.x name.
BSDF_INPUT_NAMES = {
    "Specular": ("Specular IOR Level", "Specular"),
    "Subsurface": ("Subsurface Weight", "Subsurface"),
    "Transmission": ("Transmission Weight", "Transmission"),
    "Coat": ("Coat Weight", "Clearcoat"),
    "Coat Roughness": ("Coat Roughness", "Clearcoat Roughness"),
    "Sheen": ("Sheen Weight", "Sheen"),
    "Emission": ("Emission Color", "Emission"),
}


def bsdf_input(node, name):
    """The input socket ``name`` of a Principled BSDF under this Blender's name for it
    (BSDF_INPUT_NAMES); KeyError if it has none."""
    for n in BSDF_INPUT_NAMES.get(name, (name,)):
        sock = node.inputs.get(n)
        if sock is not None:
            return sock
    raise KeyError(f"{node.name}: no input {name!r}")


def node_tree(idblock, enable=False):
    """The node tree a material (or world) shades with, or None. ``enable`` switches its nodes
    on first: ``use_nodes`` before Blender 5.0, which deprecates it (a 5.0+ material always
    uses its node tree)."""
    if bpy.app.version >= (5, 0, 0):
        return idblock.node_tree
    if enable:
        idblock.use_nodes = True
    return idblock.node_tree if idblock.use_nodes else None


# ---------------------------------------------------------------- meshes, images, materials
def build_mesh(name, vertices_mm, triangles, uv):
    return mesh_from_arrays(name, bl.mesh_arrays(vertices_mm, triangles, uv))


def mesh_from_arrays(name, arrays):
    """A new mesh from bl.mesh_arrays-style arrays (co, loops, loop starts, loop totals, uvs;
    polygons of any size), smooth-shaded, with one UV layer."""
    co, loops, starts, totals, uvs = arrays
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(co) // 3)
    mesh.vertices.foreach_set("co", co)
    mesh.loops.add(len(loops))
    mesh.loops.foreach_set("vertex_index", loops)
    mesh.polygons.add(len(starts))
    mesh.polygons.foreach_set("loop_start", starts)
    if LOOP_TOTAL_WRITABLE:  # Blender < 3.6; later versions derive it from loop_start
        mesh.polygons.foreach_set("loop_total", totals)
    mesh.uv_layers.new(name="UVMap").data.foreach_set("uv", uvs)
    mesh.polygons.foreach_set("use_smooth", np.ones(len(starts), bool))
    mesh.update(calc_edges=True)
    mesh.validate(verbose=False)
    return mesh


def set_mesh_vertices(mesh, vertices_mm) -> None:
    from .head_objects import set_positions  # the fast path through the position attribute

    set_positions(mesh, bl.model_to_blender(vertices_mm).astype(np.float32).ravel())
    mesh.update()


def mesh_vertices_mm(mesh) -> np.ndarray:
    a = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", a)
    return bl.blender_to_model(a.reshape(-1, 3))


def mesh_triangles(mesh) -> list:
    return [tuple(p.vertices) for p in mesh.polygons]


def image_from_array(name, img, pack=True):
    """A packed image datablock holding ``img`` (H x W x 3, top row first, sRGB 0..1)."""
    h, w = img.shape[:2]
    return image_from_pixels(name, w, h, bl.image_to_blender_pixels(img), pack)


def image_from_pixels(name, w, h, flat, pack=True, in_place=False):
    """The image ``name`` (made or reused, w x h) holding ``flat`` (Image.pixels order, RGBA).
    ``pack=False`` leaves packing to the caller (``pack_image``): packing encodes a PNG, the
    slow part (~65 ms at 1024²). An image packed before (its source is then FILE) is made anew,
    so undo brings back the old one, unless ``in_place`` (live update, not an undo step)."""
    im = bpy.data.images.get(name)
    reusable = ('GENERATED', 'FILE') if in_place else ('GENERATED',)
    if im is not None and (tuple(im.size) != (w, h) or im.source not in reusable or
                           (im.source == 'FILE' and im.packed_file is None)):
        bpy.data.images.remove(im)
        im = None
    if im is None:
        im = bpy.data.images.new(name, w, h, alpha=False)
    if im.colorspace_settings.name != 'sRGB':
        im.colorspace_settings.name = 'sRGB'
    im.pixels.foreach_set(flat)
    im.update()
    if pack:
        im.pack()
    return im


def pack_image(name, data=None) -> bool:
    """Pack the named image into the .blend (so it is saved with it): ``data``, the image's
    pixels as a PNG file's bytes, is copied in (fast); without it Blender encodes the pixels.
    False if the image is gone."""
    im = bpy.data.images.get(name)
    if im is None:
        return False
    if data is not None:
        im.pack(data=data, data_len=len(data))
    else:
        im.pack()
    return True


def image_to_array(im, rgb=True) -> np.ndarray:
    """The pixels Blender holds (packed or loaded), top row first; H x W x 3, or every channel
    with ``rgb=False``."""
    w, h = im.size
    if w == 0 or h == 0 or len(im.pixels) != w * h * im.channels:
        raise FaceSketchError(f"image '{im.name}' has no pixels (missing file?)")
    flat = np.empty(w * h * im.channels, np.float32)
    im.pixels.foreach_get(flat)
    return bl.blender_pixels_to_image(flat, w, h, im.channels, rgb=rgb)


def textured_material(name, image):
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    nt = node_tree(mat, enable=True)
    bsdf = next((n for n in nt.nodes if n.type == 'BSDF_PRINCIPLED'), None)
    if bsdf is None:
        bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
        out = next((n for n in nt.nodes if n.type == 'OUTPUT_MATERIAL'), None) or \
            nt.nodes.new("ShaderNodeOutputMaterial")
        nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    tex = nt.nodes.get("FaceSketch Texture") or nt.nodes.new("ShaderNodeTexImage")
    tex.name = "FaceSketch Texture"
    tex.label = "FaceSketch texture"
    tex.location = (bsdf.location.x - 320, bsdf.location.y)
    tex.image = image
    tex.interpolation = 'Linear'
    nt.links.new(tex.outputs["Color"], bsdf_input(bsdf, "Base Color"))
    skin_shading(bsdf)
    return mat


#: Skin: soft subsurface scattering (red scatters furthest), a broad, weak highlight.
SKIN = {"Roughness": 0.55, "Specular": 0.25, "Metallic": 0.0, "Subsurface": 0.2,
        "Coat": 0.0, "Sheen": 0.0, "Transmission": 0.0}
SKIN_SUBSURFACE_RADIUS = (1.0, 0.35, 0.2)
SKIN_SUBSURFACE_SCALE_M = 0.004


def skin_shading(bsdf) -> None:
    for name, value in SKIN.items():
        try:
            bsdf_input(bsdf, name).default_value = value
        except KeyError:
            pass
    for name, value in (("Subsurface Radius", SKIN_SUBSURFACE_RADIUS),
                        ("Subsurface Scale", SKIN_SUBSURFACE_SCALE_M)):
        sock = bsdf.inputs.get(name)
        if sock is not None:
            sock.default_value = value
    if hasattr(bsdf, "subsurface_method"):
        bsdf.subsurface_method = 'RANDOM_WALK'



def material_image(obj):
    """The image of the first Image Texture node in the object's materials, or None."""
    for slot in obj.material_slots:
        nt = node_tree(slot.material) if slot.material is not None else None
        if nt is None:
            continue
        for n in nt.nodes:
            if n.type == 'TEX_IMAGE' and n.image is not None:
                return n.image
    return None


def face_object(scene, name, mesh_name, vertices_mm, rec, image, material_name):
    """Create or update the named mesh object (template topology, UVs, smooth, textured)."""
    obj = bpy.data.objects.get(name)
    if obj is not None and (obj.type != 'MESH' or len(obj.data.vertices) != len(vertices_mm)):
        bpy.data.objects.remove(obj)
        obj = None
    if obj is None:
        mesh = build_mesh(mesh_name, vertices_mm, rec.triangles, rec.uv)
        obj = bpy.data.objects.new(name, mesh)
    else:
        set_mesh_vertices(obj.data, vertices_mm)
    if obj.name not in scene.collection.objects:
        scene.collection.objects.link(obj)
    if image is not None:
        mat = textured_material(material_name, image)
        if not obj.data.materials:
            obj.data.materials.append(mat)
        else:
            obj.data.materials[0] = mat
    return obj


def place_object(obj, sketch, placement) -> None:
    obj.matrix_world = sketch.matrix_world @ Matrix(placement.matrix().tolist())


def face_placement(scene, rec, vertices_mm, landmarks=None):
    _sketch, plane, _empties, local, placed = landmarks or scene_landmarks(scene)
    try:
        return bl.place_face(vertices_mm, rec.landmark_vertices, local[:, :2], placed, plane)
    except ValueError as exc:
        raise FaceSketchError(str(exc)) from None


def discard_texture_job() -> None:
    """Drop the background texture rebuild (its result would overwrite newer textures): the
    operators that make textures themselves call this first, and so do undo and file load."""
    sess = _session.get()
    job = sess.job
    if job is None:
        return
    sess.job = None
    job.wait()
    if job.feedback:
        feedback.end()


def synthesize_texture(context, rec, lm3, progress=None):
    """The human texture for ``lm3``: (H x W x 3, report, synthesizer, texture_key). The face's
    current texture is reused when the region search chooses the same subjects."""
    s = settings_of(context.scene)
    discard_texture_job()  # one thread per synthesizer
    sess = _session.get()
    synth = rec.texture_synthesizer(texture_size(context))
    key = _session.texture_key(synth.size, synth.search(lm3, s.gender, s.ethnicity, s.skin_tone))
    if key == sess.face_texture_key and sess.face_texture is not None:
        return sess.face_texture, {"reused": True}, synth, key
    if progress:
        progress(0.6, "synthesising the skin texture")
    img, report = synth.synthesize(lm3, s.gender, s.ethnicity, s.skin_tone)
    if progress:
        progress(0.9, "skin texture done")
    return img, report, synth, _session.texture_key(synth.size, report["regions"])


def solve_face(context, rec, with_texture=True, progress=None):
    """Scene landmarks -> FaceSketch Face (created or updated). Returns the object and solve."""
    scene = context.scene
    landmarks = scene_landmarks(scene)
    lf = scene_landmark_file(scene, landmarks=landmarks)
    settings = settings_of(scene)
    sess = _session.get()
    try:
        settings.validate()
        solve = sess.solve(rec, lf, settings)
    except ValueError as exc:
        raise FaceSketchError(f"the landmarks do not fit: {exc}") from None
    placement = face_placement(scene, rec, solve.vertices, landmarks)
    image = None
    if with_texture:
        img, _report, _synth, key = synthesize_texture(context, rec, solve.landmarks3d, progress)
        name = bl.FACE_OBJECT + " Texture"
        image = bpy.data.images.get(name)
        if image is None or key != sess.face_texture_key or image.is_dirty or \
                tuple(image.size) != img.shape[1::-1]:
            image = image_from_array(name, img)
        sess.face_texture, sess.face_texture_key = img, key
    obj = face_object(scene, bl.FACE_OBJECT, bl.FACE_OBJECT, solve.vertices, rec, image,
                      bl.FACE_OBJECT)
    place_object(obj, landmarks[0], placement)
    obj["facesketch_fit_rms_mm"] = placement.rms_local * 1000.0
    return obj, solve


#: Mesh layouts (vertex and face counts, a hash of the loops' vertex indices) that passed
#: check_topology: the live path checks the cartoon face on every drag end.
_TOPOLOGY_OK: set = set()


def cs_face_from_object(rec, obj):
    """A core CsFace from a Blender mesh object (its mesh data, Blender frame) and its image."""
    from facesketch.core.cartoon import CsFace

    if obj is None:
        raise FaceSketchError("no cartoon face chosen: pick one in Cartoon > Cartoon face, or "
                              "import one (Import / Import OBJ / New)")
    why = cartoon_face_problem(obj)
    if why:
        raise FaceSketchError(f"the cartoon face {why}")
    me = obj.data
    loops = np.empty(len(me.loops), np.int32)
    me.loops.foreach_get("vertex_index", loops)
    seen = (len(me.vertices), len(me.polygons), hash(loops.tobytes()))
    if seen not in _TOPOLOGY_OK:  # the full check takes ~30 ms: once per mesh layout
        try:
            bl.check_topology(len(me.vertices), mesh_triangles(me), rec.triangles,
                              f"CS-face '{obj.name}'")
        except ValueError as exc:
            raise FaceSketchError(str(exc)) from None
        if len(_TOPOLOGY_OK) > 16:
            _TOPOLOGY_OK.clear()
        _TOPOLOGY_OK.add(seen)
    im = material_image(obj)
    if im is None:
        raise FaceSketchError(f"CS-face '{obj.name}' has no image texture in its material")
    tex = image_to_array(im)
    v = mesh_vertices_mm(me)
    if not np.isfinite(v).all():
        raise FaceSketchError(f"CS-face '{obj.name}': vertex positions are not finite")
    return CsFace(Path(obj.name), v, Path(im.filepath or im.name), tex)


def add_cs_face_object(context, name, vertices_mm, rec, texture_img, where_x=-0.3):
    scene = context.scene
    mesh = build_mesh(name, vertices_mm, rec.triangles, rec.uv)
    obj = bpy.data.objects.new(name, mesh)
    scene.collection.objects.link(obj)
    image = image_from_array(name + " Texture", texture_img)
    obj.data.materials.append(textured_material(name, image))
    obj.location = (where_x, 0.0, 0.0)
    scene.facesketch.cartoon_object = obj
    return obj


def cartoon_face_problem(obj) -> str | None:
    """Why ``obj`` cannot be the cartoon face (not a mesh, not on the template topology; counts
    only, cheap enough for a poll), or None."""
    nv, nt = _session.get().template_size()
    is_mesh = obj.type == 'MESH'
    return bl.template_mesh_problem(obj.name, obj.type, len(obj.data.vertices) if is_mesh else 0,
                                    len(obj.data.polygons) if is_mesh else 0, nv, nt)


# ---------------------------------------------------------------- poll: greyed out, and why
def missing_step(context, needs=("sketch",)) -> str | None:
    """Why an operator cannot run yet (shown in its tooltip), or None. Cheap: runs on redraw."""
    scene = getattr(context, "scene", None)
    if scene is None or not hasattr(scene, "facesketch"):
        return "no scene"
    if "sketch" in needs and sketch_object(scene, required=False) is None:
        return "Import a sketch first (1. Sketch)"
    if "landmarks" in needs and landmark_empties(scene, required=False) is None:
        return "Place, load or detect the 83 landmarks first (2. Landmarks)"
    if "cartoon" in needs:
        cs = scene.facesketch.cartoon_object
        if cs is None:
            return "Choose a cartoon face first (Cartoon face: Import or New)"
        why = cartoon_face_problem(cs)
        if why:
            return f"The cartoon face {why}"
    if "face" in needs and not any(bpy.data.objects.get(n) is not None
                                   for n in (bl.FACE_OBJECT, bl.CARTOON_OBJECT)):
        return "Reconstruct the face first (4. Reconstruct)"
    return None


class _Needs:
    """poll() from ``needs``; the reason goes into the tooltip (poll_message_set)."""
    needs: tuple = ()

    @classmethod
    def poll(cls, context):
        why = missing_step(context, cls.needs) if cls.needs else None
        if why:
            cls.poll_message_set(why)
            return False
        return True


# ---------------------------------------------------------------- operator base
class _Base(_Needs):
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        try:
            return self.run(context) or {'FINISHED'}
        except FaceSketchError as exc:
            self.report({'ERROR'}, str(exc))
        except (ValueError, FileNotFoundError, OSError, ImportError) as exc:
            self.report({'ERROR'}, str(exc))
        except Exception as exc:  # noqa: BLE001 - never let Blender see an exception
            traceback.print_exc()
            self.report({'ERROR'}, f"FaceSketch internal error: {type(exc).__name__}: {exc}")
        return {'CANCELLED'}


class _FileOp(_Base):
    filepath: StringProperty(name="File", subtype='FILE_PATH', default="")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}


class FACESKETCH_OT_import_sketch(_FileOp, bpy.types.Operator):
    """Load a sketch image as a front-facing reference image"""
    bl_idname = "facesketch.import_sketch"
    bl_label = "Import Sketch"
    filter_glob: StringProperty(default="*" + ";*".join(bl.IMAGE_EXTENSIONS), options={'HIDDEN'})
    keep_landmarks: BoolProperty(
        name="Keep landmarks", default=False,
        description="When the scene has landmarks of another sketch, keep them as they are "
                    "(off: they start again from the average face on the new sketch)")

    def run(self, context):
        scene = context.scene
        old = sketch_object(scene, required=False)
        old_image = old.data if old is not None else None
        had_landmarks = landmark_empties(scene, required=False) is not None
        try:
            obj = load_sketch(context, self.filepath)
        except ValueError as exc:
            raise FaceSketchError(str(exc)) from None
        if had_landmarks and obj.data != old_image:
            self.report({'WARNING'}, self._previous_landmarks(context, obj))
        hidden = []
        for o in enclosing_objects(context.scene, obj):
            o.hide_set(True)
            hidden.append(o.name)
        if hidden:
            self.report({'WARNING'}, f"hid {', '.join(hidden)}: it enclosed the sketch "
                                     "(Alt+H shows it again)")
        # a camera or a detection belongs to the landmarks of the previous sketch
        s = context.scene.facesketch
        s.camera_json = ""
        s.landmark_source = ""
        s.detection_confidence = -1.0
        self.report({'INFO'}, f"sketch {obj.data.size[0]}x{obj.data.size[1]} imported")

    def _previous_landmarks(self, context, sketch) -> str:
        """The scene's landmarks belong to the previous sketch: keep them (Keep landmarks) or
        start them again from the average face. Returns what happened, for the report."""
        face = " (the face is still the previous one: Reconstruct again)" if \
            bpy.data.objects.get(bl.FACE_OBJECT) is not None else ""
        if self.keep_landmarks:
            return ("new sketch: the 83 landmarks of the previous sketch were kept (Keep "
                    f"landmarks): check them on the new drawing{face}")
        scene = context.scene
        try:
            place_mean_landmarks(context, scene, sketch)
        except FaceSketchError as exc:  # no model: the old landmarks cannot be re-placed
            coll = landmark_collection(scene)
            for o in [o for o in coll.objects if "fs_index" in o]:
                bpy.data.objects.remove(o)
            return (f"new sketch: the landmarks of the previous sketch were removed ({exc}); "
                    "place or detect them again")
        return ("new sketch: the 83 landmarks of the previous sketch were reset to the average "
                "face: Detect Landmarks or drag them into place (import with Keep landmarks to "
                f"keep them){face}")


def place_mean_landmarks(context, scene, sketch):
    """The 83 landmark empties (made if needed) at the group's mean face, fitted to the image;
    clears what belonged to previous landmarks (camera, file, confidence)."""
    plane = sketch_plane(sketch)
    with _Progress(context, "loading the model") as progress:
        rec = reconstructor(context, progress)
    mean = rec.landmark_prior_mean(settings_of(scene)).reshape(83, 3)
    px = bl.initial_landmarks_px(mean, plane.width, plane.height)
    empties = ensure_empties(scene, sketch)
    set_landmarks_px(scene, sketch, empties, px, placed=[True] * 83)
    s = scene.facesketch
    s.camera_json = ""
    s.landmark_source = ""
    s.detection_confidence = -1.0  # no longer the detected landmarks
    return empties


class FACESKETCH_OT_place_landmarks(_Base, bpy.types.Operator):
    """Put the 83 landmarks on the sketch where an average face has them, to drag into place"""
    bl_idname = "facesketch.place_landmarks"
    bl_label = "Place Landmarks"
    needs = ("sketch",)

    def run(self, context):
        scene = context.scene
        place_mean_landmarks(context, scene, sketch_object(scene))
        self.report({'INFO'}, "83 landmarks placed from the mean face")


class FACESKETCH_OT_load_landmarks(_FileOp, bpy.types.Operator):
    """Read the landmarks from a FaceSketch landmark file (.json)"""
    bl_idname = "facesketch.load_landmarks"
    bl_label = "Load Landmarks"
    filter_glob: StringProperty(default="*.json", options={'HIDDEN'})

    def run(self, context):
        from facesketch.core import landmark_file

        scene = context.scene
        path = bpy.path.abspath(self.filepath)
        lf = landmark_file.read(path)  # ValueError naming the file
        sketch = sketch_object(scene, required=False)
        if sketch is None:
            img = lf.resolved_image_path()
            if img is None or not img.is_file():
                raise FaceSketchError(f"{path}: no sketch in the scene and the file names no "
                                      "readable image: import the sketch first")
            bl.check_fit(lf, lf.width, lf.height, path)
            sketch = load_sketch(context, str(img))
        plane = sketch_plane(sketch)
        try:
            bl.check_fit(lf, plane.width, plane.height, path)
        except ValueError as exc:
            raise FaceSketchError(str(exc)) from None
        px = np.array(lf.points)
        if not lf.observed.all():
            # Unplaced landmarks: the mean face fitted to the placed ones.
            with _Progress(context, "loading the model") as progress:
                rec = reconstructor(context, progress)
            mean = rec.landmark_prior_mean(settings_of(scene)).reshape(83, 3)
            init = bl.initial_landmarks_px(mean, plane.width, plane.height)
            s, t, _ = bl.fit_scale_translation_2d(init[lf.observed], px[lf.observed])
            px[~lf.observed] = s * init[~lf.observed] + t
        empties = ensure_empties(scene, sketch)
        set_landmarks_px(scene, sketch, empties, px, placed=lf.observed)
        cam = bl.camera_dict(lf)
        scene.facesketch.camera_json = json.dumps(cam) if cam else ""
        scene.facesketch.landmark_source = path
        scene.facesketch.detection_confidence = -1.0
        self.report({'INFO'}, f"{lf.placed} landmarks loaded from {os.path.basename(path)}")


class FACESKETCH_OT_save_landmarks(_FileOp, bpy.types.Operator):
    """Write the landmarks to a FaceSketch landmark file (.json)"""
    bl_idname = "facesketch.save_landmarks"
    bl_label = "Save Landmarks"
    needs = ("sketch", "landmarks")
    bl_options = {'REGISTER'}  # writes a file only; the scene is not changed
    filter_glob: StringProperty(default="*.json", options={'HIDDEN'})

    def invoke(self, context, event):
        if not self.filepath:
            self.filepath = "sketch_landmarks.json"
        return super().invoke(context, event)

    def run(self, context):
        from facesketch.core import landmark_file

        if not self.filepath:
            raise FaceSketchError("no output file given")
        path = Path(bpy.path.abspath(self.filepath))
        if path.is_dir():
            raise FaceSketchError(f"{path}: is a directory")
        lf = scene_landmark_file(context.scene, str(path))
        sketch = sketch_object(context.scene)
        src = sketch.data.filepath
        gone = None
        if src:
            src = bpy.path.abspath(src)
            if not os.path.isfile(src):
                gone, src = src, ""  # deleted after the import: do not point at nothing
        if src:
            try:
                lf.image_path = os.path.relpath(src, path.parent)
            except ValueError:
                lf.image_path = src
        if not path.parent.is_dir():
            raise FaceSketchError(f"{path.parent}: no such folder")
        landmark_file.write(lf, path)
        if gone:
            self.report({'WARNING'}, f"{lf.placed} landmarks written to {path}, without an image "
                                     f"path: the sketch file {gone} no longer exists")
        else:
            self.report({'INFO'}, f"{lf.placed} landmarks written to {path}")


class FACESKETCH_OT_detect_landmarks(_Base, bpy.types.Operator):
    """Find the 83 landmarks in the sketch automatically, for you to adjust"""
    bl_idname = "facesketch.detect_landmarks"
    bl_label = "Detect Landmarks"
    needs = ("sketch",)

    @classmethod
    def description(cls, context, properties):
        if properties.from_landmarks:
            return ("Snap the current landmarks onto the lines of the sketch: place or drag them "
                    "roughly first")
        return cls.__doc__

    from_landmarks: BoolProperty(
        name="Start from the landmarks", default=False,
        description="Start the search from the current landmark empties (e.g. roughly placed "
                    "ones) instead of from the extent of the ink")

    def run(self, context):
        scene = context.scene
        sketch = sketch_object(scene)
        plane = sketch_plane(sketch)
        image = sketch.data
        init = placed = None
        if self.from_landmarks:
            lf = scene_landmark_file(scene)
            init, placed = lf.points, lf.observed
        moved = ""
        with _Progress(context, "detecting the landmarks") as progress:
            rec = reconstructor(context, progress)
            progress(0.6, "detecting the landmarks")
            # the pixels Blender shows (packed or not, whatever the file on disk holds now)
            pixels = image_to_array(image, rgb=False)
            name = bpy.path.basename(image.filepath) or image.name
            try:
                det = _session.get().detector(rec)
                if init is not None:
                    # Refine: the search snaps landmarks that are near the drawn face; far ones
                    # (Place Landmarks' average face) are first moved onto the face in the ink
                    ink = det.detect_pixels(pixels, name)
                    start = bl.refine_start(init, placed, ink["points"],
                                            ink["detection"]["low_confidence"])
                    if start.moved_px:
                        moved = (f" (they were {start.distance_px:.0f} px from the drawn face: "
                                 "moved onto it first)")
                    init = start.points
                doc = det.detect_pixels(pixels, name, init, placed)
            except RuntimeError as exc:  # no detector in the model
                raise FaceSketchError(str(exc)) from None
        pts = bl.detection_to_plane_pixels(doc, plane.width, plane.height)
        empties = ensure_empties(scene, sketch)
        set_landmarks_px(scene, sketch, empties, pts, placed=np.ones(len(pts), bool))
        d = doc["detection"]
        scene.facesketch.detection_confidence = float(d["confidence"])
        scene.facesketch.landmark_source = ""
        what = "refined" + moved if self.from_landmarks else "detected"
        if d["low_confidence"]:
            self.report({'WARNING'}, f"landmarks {what} with low confidence "
                        f"({d['confidence']:.2f}): check and move them before reconstructing")
        else:
            self.report({'INFO'}, f"83 landmarks {what} (confidence {d['confidence']:.2f}, "
                        f"{d['timings_ms']['total']:.0f} ms): adjust them if needed")


class FACESKETCH_OT_mirror_landmarks(_Base, bpy.types.Operator):
    """Make the other side the mirror image of the selected landmarks (all left ones if none)"""
    bl_idname = "facesketch.mirror_landmarks"
    bl_label = "Mirror Landmarks"
    needs = ("sketch", "landmarks")

    def run(self, context):
        scene = context.scene
        empties = landmark_empties(scene)
        sess = _session.get()
        perm = sess.mirror_permutation()
        local = empties_local(empties)
        sel = [i for i, o in enumerate(empties) if o.select_get()]
        if not sel:
            sel = [i for i, o in enumerate(empties) if "left" in o.get("fs_region", "")] + \
                  [i for i, o in enumerate(empties)
                   if o.get("fs_region") in ("nose", "mouth", "outline") and
                   o.location.x <= bl.mirror_axis_x(local, perm)]
        new = bl.mirror_points(local, sel, perm, bl.mirror_axis_x(local, perm))
        set_empties_local(empties, new)
        sess.tracker.remember(new)


class FACESKETCH_OT_load_model(_Base, bpy.types.Operator):
    """Load the FaceSketch model (once per session) and show its skin tones"""
    bl_idname = "facesketch.load_model"
    bl_label = "Load Model"
    bl_options = {'REGISTER'}

    def run(self, context):
        with _Progress(context, "loading the model") as progress:
            rec = reconstructor(context, progress)
        self.report({'INFO'}, f"model loaded from {rec.model_file} ({rec.load_ms:.0f} ms)")


class FACESKETCH_OT_set_skin_tone(_Base, bpy.types.Operator):
    """Use this skin-tone base"""
    bl_idname = "facesketch.set_skin_tone"
    bl_label = "Skin Tone"
    # no min/max: Blender would clamp a wrong number silently; run() refuses it
    index: IntProperty(name="Skin tone", default=0,
                       description=f"The tone's number, 0..{bl.SKIN_TONES - 1}")

    def run(self, context):
        context.scene.facesketch.skin_tone = bl.check_skin_tone(self.index)  # ValueError: reported


class FACESKETCH_OT_reconstruct(_Base, bpy.types.Operator):
    """Build the textured 3D face from the landmarks (FaceSketch Face)"""
    bl_idname = "facesketch.reconstruct"
    bl_label = "Reconstruct"
    needs = ("sketch", "landmarks")

    def run(self, context):
        scene = context.scene
        sketch_object(scene)
        landmark_empties(scene)
        want_head = scene.facesketch.output == 'HEAD'
        with _Progress(context, "reconstructing the face") as progress:
            rec = reconstructor(context, progress)
            if want_head:
                from . import head_objects

                head_objects.head_core(rec)  # a bundle without head assets: ERROR, unchanged
            obj, solve = solve_face(context, rec, with_texture=True, progress=progress)
            head = None
            if want_head:
                progress(0.95, "building the head")
                head, out = head_objects.build(context, rec, obj)
            elif bpy.data.objects.get("FaceSketch Head") is not None:
                from . import head_objects

                head_objects.show_face(obj)  # the head stays; the face is shown again
        sess = _session.get()
        sess.throttle.textured()
        t = solve.timings_ms
        msg = (f"{obj.name}: {len(obj.data.vertices)} vertices "
               f"({t['landmarks3d']:.1f} + {t['surface']:.1f} ms)")
        if head is not None:
            n = len(head.data.shape_keys.key_blocks) - 1 if head.data.shape_keys else 0
            msg += (f"; {head.name}: {len(head.data.vertices)} vertices, {n} shape keys, "
                    f"{len(head.children)} parts (the face is hidden under it)")
        self.report({'INFO'}, msg)


class FACESKETCH_OT_new_cs_face(_Base, bpy.types.Operator):
    """Create a cartoon face to sculpt and paint, starting from the average face"""
    bl_idname = "facesketch.new_cs_face"
    bl_label = "New CS-Face"

    def run(self, context):
        with _Progress(context, "loading the model") as progress:
            rec = reconstructor(context, progress)
        from facesketch.core import images

        img = np.asarray(images.read_image(rec.bundle.mean_texture_file), np.float32)
        obj = add_cs_face_object(context, bl.CS_FACE_OBJECT, rec.mean, rec, img)
        self.report({'INFO'}, f"{obj.name}: sculpt and paint it, then Make Cartoon")


class FACESKETCH_OT_import_cs_face(_FileOp, bpy.types.Operator):
    """Import a cartoon face: an OBJ made from FaceSketch's face, with its texture beside it"""
    bl_idname = "facesketch.import_cs_face"
    bl_label = "Import CS-Face"
    filter_glob: StringProperty(default="*.obj", options={'HIDDEN'})

    def run(self, context):
        from facesketch.core import cartoon

        path = Path(bpy.path.abspath(self.filepath))
        with _Progress(context, "loading the model") as progress:
            rec = reconstructor(context, progress)
        cs = cartoon.load_cs_face(path, rec.triangles, rec.fs)  # ValueError naming the problem
        name = f"CS-Face {path.parent.name}" if path.stem == "face" else f"CS-Face {path.stem}"
        obj = add_cs_face_object(context, name, cs.vertices, rec, cs.texture)
        self.report({'INFO'}, f"{obj.name} imported from {path}")


class FACESKETCH_OT_import_bundled_cs_face(_Base, bpy.types.Operator):
    """Import the cartoon face chosen in the list"""
    bl_idname = "facesketch.import_bundled_cs_face"
    bl_label = "Import Bundled CS-Face"

    def run(self, context):
        name = context.scene.facesketch.bundled_cs_face
        faces = dict(_session.Session.bundled_cs_faces())
        if name not in faces:
            raise FaceSketchError("no bundled CS-faces found in the add-on's data/cartoon")
        return bpy.ops.facesketch.import_cs_face(filepath=str(faces[name]))


class FACESKETCH_OT_make_cartoon(_Base, bpy.types.Operator):
    """Build the cartoon version of the sketched face (FaceSketch Cartoon)"""
    bl_idname = "facesketch.make_cartoon"
    bl_label = "Make Cartoon"
    needs = ("sketch", "landmarks", "cartoon")

    def run(self, context):
        scene = context.scene
        s = scene.facesketch
        sketch_object(scene)
        landmark_empties(scene)
        with _Progress(context, "building the cartoon") as progress:
            rec = reconstructor(context, progress)
            obj = build_cartoon(context, rec, progress)
        self.report({'INFO'}, f"{obj.name} built ({bl.cli_word(s.cartoon_mode)}, weight "
                              f"{s.cartoon_weight:.2f})")


def build_cartoon(context, rec, progress=None):
    """FaceSketch Cartoon (created or updated) from the scene's landmarks and cartoon face: its
    surface (cartoon_surface) and its texture (the human texture's detail on the cartoon's)."""
    s = context.scene.facesketch
    obj, cs, human = cartoon_surface(context, rec)
    human_texture, _rep, synth, _key = synthesize_texture(context, rec, human.landmarks3d,
                                                          progress)
    if progress:
        progress(0.92, "cartoon texture")
    tex = synth.cartoon_texture(human_texture, cs.texture, float(s.cartoon_weight),
                                bl.cli_word(s.cartoon_color))
    set_cartoon_texture(context.scene, rec, image_from_array(bl.CARTOON_OBJECT + " Texture", tex))
    return obj


def cartoon_surface(context, rec, human=None):
    """FaceSketch Cartoon's surface and placement from the scene's landmarks and cartoon face
    (the object is created if needed; its texture is left as it is). Returns (object, CsFace,
    the human solve). ``human``: the face's solve of these landmarks, if there is one (live
    update). The session's last solve stays the face's."""
    scene = context.scene
    s = scene.facesketch
    cs = cs_face_from_object(rec, s.cartoon_object)
    landmarks = scene_landmarks(scene)
    lf = scene_landmark_file(scene, landmarks=landmarks)
    settings = settings_of(scene)
    mode, weight = bl.cli_word(s.cartoon_mode), float(s.cartoon_weight)
    sess = _session.get()
    keep = sess.last_solve
    try:
        if human is None:
            human = sess.solve(rec, lf, settings)
        toon = sess.solve(rec, lf, settings, cartoon=(cs, mode, weight))
    except ValueError as exc:
        raise FaceSketchError(f"the landmarks do not fit: {exc}") from None
    finally:
        if keep is not None:
            sess.last_solve = keep
    obj = face_object(scene, bl.CARTOON_OBJECT, bl.CARTOON_OBJECT, toon.vertices, rec,
                      None, bl.CARTOON_OBJECT)
    hp = face_placement(scene, rec, human.vertices, landmarks)
    cp = face_placement(scene, rec, toon.vertices, landmarks)
    cp = cp.shifted(bl.CARTOON_GAP * bl.face_width_local(human.vertices, hp)
                    + hp.translation[0] - cp.translation[0])
    place_object(obj, landmarks[0], cp)
    obj["facesketch_cartoon_of"] = bl.FACE_OBJECT
    return obj, cs, human


def set_cartoon_texture(scene, rec, image) -> None:
    """Give FaceSketch Cartoon its material with ``image``."""
    obj = bpy.data.objects.get(bl.CARTOON_OBJECT)
    if obj is None or obj.type != 'MESH':
        return
    mat = textured_material(bl.CARTOON_OBJECT, image)
    if not obj.data.materials:
        obj.data.materials.append(mat)
    elif obj.data.materials[0] != mat:
        obj.data.materials[0] = mat


#: The exporters behind Export (glTF and FBX are add-ons a user can disable).
EXPORTERS = {"GLTF": ("export_scene", "gltf", ".glb"), "FBX": ("export_scene", "fbx", ".fbx"),
             "OBJ": ("wm", "obj_export", ".obj")}


def exporter_available(fmt) -> bool:
    module, name, _ext = EXPORTERS[fmt]
    try:
        getattr(getattr(bpy.ops, module), name).get_rna_type()
    except (AttributeError, KeyError):
        return False
    return True


def export_objects(scene):
    """What Export writes: the face, then its cartoon (whichever exist); with Output: Head and
    a head built, the head and its parts instead of the face."""
    first = [bpy.data.objects.get(bl.FACE_OBJECT)]
    if scene.facesketch.output == 'HEAD':
        from . import head_objects

        first = head_objects.head_objects(scene) or first
    return [o for o in first + [bpy.data.objects.get(bl.CARTOON_OBJECT)]
            if o is not None and o.type == 'MESH' and o.name in scene.objects]


def export_layout(objects) -> list:
    """World matrices for export: life size (1 unit = 1 m, no scale), the face at the origin
    and the cartoon beside it (CARTOON_GAP face widths to the right)."""
    out = []
    x = 0.0
    for k, o in enumerate(objects):
        if o.parent is not None and o.parent in objects:  # a head part: where its head is
            out.append(out[objects.index(o.parent)].copy())
            continue
        if k:
            w = max(o.dimensions.x / max(o.matrix_world.to_scale().x, 1e-9), 0.05)
            x += bl.CARTOON_GAP * w
        out.append(Matrix.Translation((x, 0.0, 0.0)))
    return out


class FACESKETCH_OT_export_face(_FileOp, bpy.types.Operator):
    """Export the face and its cartoon only, life size (1 unit = 1 m), transforms applied"""
    bl_idname = "facesketch.export_face"
    bl_label = "Export Face"
    bl_options = {'REGISTER'}  # writes a file; the scene is restored
    needs = ("face",)
    format: bpy.props.EnumProperty(
        name="Format", default="GLTF",
        items=[("GLTF", "glTF 2.0", "glTF binary (.glb), or .gltf + files"),
               ("FBX", "FBX", "Autodesk FBX (.fbx)"), ("OBJ", "Wavefront OBJ", "OBJ + MTL")])
    filter_glob: StringProperty(default="*.glb;*.gltf;*.fbx;*.obj", options={'HIDDEN'})

    def invoke(self, context, event):
        if not self.filepath:
            self.filepath = "face" + EXPORTERS[self.format][2]
        return super().invoke(context, event)

    def run(self, context):
        if not self.filepath:
            raise FaceSketchError("no output file given")
        if not exporter_available(self.format):
            raise FaceSketchError(f"Blender's {self.format} exporter is not enabled "
                                  "(Preferences > Add-ons)")
        path = Path(bpy.path.abspath(self.filepath))
        if not path.parent.is_dir():
            raise FaceSketchError(f"{path.parent}: no such folder")
        scene = context.scene
        objs = export_objects(scene)
        if not objs:
            raise FaceSketchError("nothing to export: reconstruct the face first")
        vl = context.view_layer
        extra = []
        saved = [(o, o.matrix_world.copy(), o.hide_get(), o.hide_viewport) for o in objs]
        selected = [o for o in vl.objects if o.select_get()]
        active = vl.objects.active
        try:
            for o in vl.objects:
                o.select_set(False)
            for o, m in zip(objs, export_layout(objs)):
                o.hide_set(False)
                o.hide_viewport = False
                o.matrix_world = m
                o.select_set(True)
            vl.objects.active = objs[0]
            vl.update()
            module, name, _ext = EXPORTERS[self.format]
            op = getattr(getattr(bpy.ops, module), name)
            if self.format == "GLTF":
                fmt = 'GLTF_SEPARATE' if path.suffix.lower() == ".gltf" else 'GLB'
                r = op(filepath=str(path), export_format=fmt, use_selection=True)
            elif self.format == "FBX":
                r = op(filepath=str(path), use_selection=True, object_types={'MESH'},
                       apply_scale_options='FBX_SCALE_ALL', path_mode='COPY', embed_textures=True)
            else:
                r = op(filepath=str(path), export_selected_objects=True, apply_modifiers=True)
                if 'FINISHED' in r:
                    extra = obj_textures(path, objs)
        except RuntimeError as exc:
            raise FaceSketchError(f"{path}: the exporter failed: {exc}") from None
        finally:
            for o, m, hidden, hv in saved:
                o.matrix_world = m
                o.hide_viewport = hv
                o.hide_set(hidden)
            for o in vl.objects:
                o.select_set(o in selected)
            vl.objects.active = active
        if 'FINISHED' not in r:
            raise FaceSketchError(f"{path}: the exporter did not finish ({r})")
        also = f" (with {', '.join(extra)} beside it)" if extra else ""
        self.report({'INFO'}, f"{', '.join(o.name for o in objs)} exported to {path}{also}")


def obj_textures(obj_path: Path, objects) -> list:
    """Blender's OBJ exporter writes no texture for a packed (generated) image: write each
    object's texture as a PNG beside the OBJ (``<stem>_texture.png``, the cartoon's
    ``<stem>_cartoon_texture.png``) and point its material in the MTL at it (map_Kd, with Kd
    white so viewers that multiply do not darken it). Returns the files' names."""
    from facesketch.core import images

    mtl = obj_path.with_suffix(".mtl")
    if not mtl.is_file():
        return []
    maps = {}
    written = []
    for o in objects:
        im = material_image(o)
        mat = o.data.materials[0] if o.data.materials else None
        if im is None or mat is None:
            continue
        part = "" if o.name == bl.FACE_OBJECT else "_" + bpy.path.clean_name(
            o.name.replace("FaceSketch ", "")).lower()
        png = obj_path.with_name(f"{obj_path.stem}{part}_texture.png")
        images.write_image(image_to_array(im), png)
        written.append(png.name)
        for name in {mat.name, mat.name.replace(" ", "_"), bpy.path.clean_name(mat.name)}:
            maps[name] = png.name
    lines, out, current = mtl.read_text(encoding="utf-8").splitlines(), [], None

    def close():
        if current in maps:
            out.append(f"map_Kd {maps[current]}")

    for line in lines:
        word = line.split(maxsplit=1)
        key = word[0] if word else ""
        if key == "newmtl":
            close()
            current = word[1].strip() if len(word) > 1 else ""
        elif current in maps and key == "map_Kd":
            continue
        elif current in maps and key == "Kd":
            line = "Kd 1.000000 1.000000 1.000000"
        out.append(line)
    close()
    mtl.write_text("\n".join(out) + "\n", encoding="utf-8")
    return written


CLASSES = (FACESKETCH_OT_import_sketch, FACESKETCH_OT_place_landmarks,
           FACESKETCH_OT_load_landmarks, FACESKETCH_OT_save_landmarks,
           FACESKETCH_OT_detect_landmarks, FACESKETCH_OT_mirror_landmarks,
           FACESKETCH_OT_load_model, FACESKETCH_OT_set_skin_tone, FACESKETCH_OT_reconstruct,
           FACESKETCH_OT_new_cs_face, FACESKETCH_OT_import_cs_face,
           FACESKETCH_OT_import_bundled_cs_face, FACESKETCH_OT_make_cartoon,
           FACESKETCH_OT_export_face)


register, unregister = bpy.utils.register_classes_factory(CLASSES)
