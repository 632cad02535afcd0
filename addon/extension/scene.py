"""The scene's inputs to the pipeline: its settings as core Settings, the session's model for
it (Reconstructor, skin-tone swatches), the sketch image empty and the 83 landmark empties
(positions in sketch-local coordinates, #83 by 3)."""

import json
import math

import bpy
import numpy as np
from mathutils import Matrix, Quaternion

from . import preferences
from .errors import FaceSketchError
from .feedback import Progress
from facesketch.core import blender_logic as bl
from facesketch.core import session as _session
from facesketch.core.landmark_file import NUM_LANDMARKS


# ---------------------------------------------------------------- settings and model
def reconstructor(context, progress=None):
    """The session's cached Reconstructor; FaceSketchError with the build command if missing."""
    sess = _session.get()
    try:
        rec = sess.reconstructor(preferences.model_dir(context), progress)
    except preferences.ModelPathError as exc:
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

    from facesketch.core import known_size, options

    s = scene.facesketch
    proj = bl.cli_word(s.projection)
    if s.known_ipd_mm > 0:  # named as the panel names it, not as a landmark problem
        try:
            known_size.check_size(options.IPD_MM, float(s.known_ipd_mm),
                                  "Known size (IPD): interpupillary distance")
        except ValueError as exc:
            raise FaceSketchError(f"{exc} (0 = not known)") from None
    return Settings(gender=bl.cli_word(s.gender), ethnicity=bl.cli_word(s.ethnicity),
                    skin_tone=int(s.skin_tone), method=bl.cli_word(s.method),
                    projection=None if proj == "file" else proj,
                    ipd_mm=float(s.known_ipd_mm) if s.known_ipd_mm > 0 else None)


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
            if o.type == 'EMPTY' and isinstance(i, int) and 0 <= i < NUM_LANDMARKS:
                found[i] = o
    if len(found) != NUM_LANDMARKS:
        if required:
            raise FaceSketchError(f"the scene has {len(found)} of the 83 landmarks in "
                                  f"'{bl.LANDMARK_COLLECTION}': place them first (FaceSketch > "
                                  "Landmarks)")
        return None
    return [found[i] for i in range(NUM_LANDMARKS)]


def empties_local(empties) -> np.ndarray:
    """Landmark positions in sketch-local coordinates (83 x 3). The empties are parented to the
    sketch with an identity parent inverse, so that is their ``location``."""
    a = np.empty(NUM_LANDMARKS * 3, np.float64)
    for i, o in enumerate(empties):
        a[3 * i:3 * i + 3] = o.location
    return a.reshape(NUM_LANDMARKS, 3)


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
    local = empties_local(empties)
    tracker = _session.get().tracker
    if tracker.last is None:  # e.g. enabled after the .blend was opened: the mirror and live
        tracker.remember(local)  # update compare the next edit with these positions
    return sketch, sketch_plane(sketch), empties, local, placed_flags(empties)


def scene_landmark_file(scene, where="<scene landmarks>", landmarks=None):
    _sketch, plane, _empties, local, placed = landmarks or scene_landmarks(scene)
    px = plane.local_to_pixels(local)
    cam = json.loads(scene.facesketch.camera_json) if scene.facesketch.camera_json else None
    try:
        return bl.landmark_file_from_points(px, placed, plane.width, plane.height,
                                            cam, None, where)
    except ValueError as exc:
        raise FaceSketchError(str(exc)) from None


def place_mean_landmarks(context, scene, sketch):
    """The 83 landmark empties (made if needed) at the group's mean face, fitted to the image;
    clears what belonged to previous landmarks (camera, file, confidence)."""
    plane = sketch_plane(sketch)
    with Progress(context, "loading the model", lazy=True) as progress:
        rec = reconstructor(context, progress)
    mean = rec.landmark_prior_mean(settings_of(scene)).reshape(NUM_LANDMARKS, 3)
    px = bl.initial_landmarks_px(mean, plane.width, plane.height)
    empties = ensure_empties(scene, sketch)
    set_landmarks_px(scene, sketch, empties, px, placed=[True] * NUM_LANDMARKS)
    s = scene.facesketch
    s.camera_json = ""
    s.landmark_source = ""
    s.detection_confidence = -1.0  # no longer the detected landmarks
    return empties
