"""FaceSketch Face and FaceSketch Cartoon: solved from the scene's landmarks (the session's
solve), textured (the texture synthesizer), placed over the sketch; the cartoon face (CS-face)
read from its Blender object."""

from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix

from . import feedback, preferences
from . import blender_data as bd
from . import scene as sc
from .errors import FaceSketchError
from facesketch.core import blender_logic as bl
from facesketch.core import session as _session


def face_object(scene, name, mesh_name, vertices_mm, rec, image, material_name):
    """Create or update the named mesh object (template topology, UVs, smooth, textured)."""
    obj = bpy.data.objects.get(name)
    if obj is not None and (obj.type != 'MESH' or len(obj.data.vertices) != len(vertices_mm)):
        bpy.data.objects.remove(obj)
        obj = None
    if obj is None:
        mesh = bd.build_mesh(mesh_name, vertices_mm, rec.triangles, rec.uv)
        obj = bpy.data.objects.new(name, mesh)
    else:
        bd.set_mesh_vertices(obj.data, vertices_mm)
    if obj.name not in scene.collection.objects:
        scene.collection.objects.link(obj)
    if image is not None:
        bd.set_material(obj, bd.textured_material(material_name, image))
    return obj


def place_object(obj, sketch, placement) -> None:
    obj.matrix_world = sketch.matrix_world @ Matrix(placement.matrix().tolist())


def face_placement(scene, rec, vertices_mm, landmarks=None):
    _sketch, plane, _empties, local, placed = landmarks or sc.scene_landmarks(scene)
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
    s = sc.settings_of(context.scene)
    discard_texture_job()  # one thread per synthesizer
    sess = _session.get()
    synth = rec.texture_synthesizer(preferences.texture_size(context))
    key = _session.texture_key(synth.size, synth.search(lm3, s.gender, s.ethnicity, s.skin_tone),
                               s.skin_tone)
    if key == sess.face_texture_key and sess.face_texture is not None:
        return sess.face_texture, {"reused": True}, synth, key
    if progress:
        progress(0.6, "synthesising the skin texture")
    img, report = synth.synthesize(lm3, s.gender, s.ethnicity, s.skin_tone)
    if progress:
        progress(0.9, "skin texture done")
    return img, report, synth, _session.texture_key(synth.size, report["regions"],
                                                    report["skin_tone"])


def solve_face(context, rec, with_texture=True, progress=None):
    """Scene landmarks -> FaceSketch Face (created or updated). Returns the object and solve."""
    scene = context.scene
    landmarks = sc.scene_landmarks(scene)
    lf = sc.scene_landmark_file(scene, landmarks=landmarks)
    settings = sc.settings_of(scene)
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
        name = bl.FACE_IMAGE
        image = bpy.data.images.get(name)
        if image is None or key != sess.face_texture_key or image.is_dirty or \
                tuple(image.size) != img.shape[1::-1]:
            image = bd.image_from_array(name, img)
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
            bl.check_topology(len(me.vertices), bd.mesh_triangles(me), rec.triangles,
                              f"CS-face '{obj.name}'")
        except ValueError as exc:
            raise FaceSketchError(str(exc)) from None
        if len(_TOPOLOGY_OK) > 16:
            _TOPOLOGY_OK.clear()
        _TOPOLOGY_OK.add(seen)
    im = bd.material_image(obj)
    if im is None:
        raise FaceSketchError(f"CS-face '{obj.name}' has no image texture in its material")
    tex = bd.image_to_array(im)
    v = bd.mesh_vertices_mm(me)
    if not np.isfinite(v).all():
        raise FaceSketchError(f"CS-face '{obj.name}': vertex positions are not finite")
    return CsFace(Path(obj.name), v, Path(im.filepath or im.name), tex)


def add_cs_face_object(context, name, vertices_mm, rec, texture_img, where_x=-0.3):
    scene = context.scene
    mesh = bd.build_mesh(name, vertices_mm, rec.triangles, rec.uv)
    obj = bpy.data.objects.new(name, mesh)
    scene.collection.objects.link(obj)
    image = bd.image_from_array(bl.texture_image_name(name), texture_img)
    obj.data.materials.append(bd.textured_material(name, image))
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


def cartoon_blend(context, rec) -> list:
    """The CS-faces Make Cartoon blends, as (CsFace, weight): the styles with a weight
    (Cartoon > Blend styles, issue 17), else the cartoon face object with the scene's weight."""
    s = context.scene.facesketch
    if s.cartoon_use_styles:
        from . import cartoon_styles

        return cartoon_styles.chosen_blend(context.scene, rec)
    return [(cs_face_from_object(rec, s.cartoon_object), float(s.cartoon_weight))]


def build_cartoon(context, rec, progress=None):
    """FaceSketch Cartoon (created or updated) from the scene's landmarks and cartoon face(s):
    its surface (cartoon_surface) and its texture (the human texture's detail on the
    cartoon's). With Cartoon > As slider, the human solve with the shape key "Cartoon" (its
    value the weight), driven correctives and a driven texture mix (cartoon_slider)."""
    from . import cartoon_slider

    s = context.scene.facesketch
    blend = cartoon_blend(context, rec)
    slider = bool(s.cartoon_as_shape_key)
    if slider and bl.cli_word(s.cartoon_mode) != "blend":
        raise FaceSketchError("the slider is Eq. 5's blend weight: set Mode to Blend")
    obj, _cs, human = cartoon_surface(context, rec, blend=blend)
    human_texture, _rep, synth, _key = synthesize_texture(context, rec, human.landmarks3d,
                                                          progress)
    if progress:
        progress(0.92, "cartoon texture")
    color = bl.cli_word(s.cartoon_color)
    textures = [(cs.texture, w) for cs, w in blend]
    if not slider:
        cartoon_slider.remove_mix(obj, bl.CARTOON_OBJECT)
        tex = synth.cartoon_texture_multi(human_texture, textures, color)
        set_cartoon_texture(context.scene, rec, bd.image_from_array(bl.CARTOON_IMAGE, tex))
        if s.output == 'HEAD':  # the cartoon head (issue 13): FaceSketch Cartoon Head
            from . import head_objects

            head_objects.build_cartoon_head(context, rec, obj, tex, sum(w for _c, w in blend))
        return obj
    from facesketch.core import cartoon_keys

    settings = sc.settings_of(context.scene)
    total = sum(w for _cs, w in blend)
    try:
        keys = cartoon_keys.build_keys(cartoon_keys.blend_solver(rec, blend, human.landmarks3d,
                                                                 settings))
    except ValueError as exc:
        raise FaceSketchError(f"the landmarks do not fit: {exc}") from None
    cartoon_slider.set_keys(obj, keys, total)
    t0, t1 = cartoon_keys.texture_end_points(synth, human_texture, textures, color)
    cartoon_slider.set_mix_material(obj, bl.CARTOON_OBJECT,
                                    bd.image_from_array(bl.CARTOON_IMAGE + " 0", t0),
                                    bd.image_from_array(bl.CARTOON_IMAGE, t1))
    return obj


def cartoon_surface(context, rec, human=None, blend=None):
    """FaceSketch Cartoon's surface and placement from the scene's landmarks and cartoon face
    (the object is created if needed; its texture is left as it is). Returns (object, CsFace,
    the human solve). ``human``: the face's solve of these landmarks, if there is one (live
    update). ``blend``: the (CsFace, weight) list to use (default cartoon_blend). The
    session's last solve stays the face's. A slider cartoon's shape keys are removed (the
    surface is baked)."""
    from . import cartoon_slider

    scene = context.scene
    s = scene.facesketch
    blend = blend if blend is not None else cartoon_blend(context, rec)
    cs = blend[0][0]
    landmarks = sc.scene_landmarks(scene)
    lf = sc.scene_landmark_file(scene, landmarks=landmarks)
    settings = sc.settings_of(scene)
    mode = bl.cli_word(s.cartoon_mode)
    sess = _session.get()
    keep = sess.last_solve
    try:
        if human is None:
            human = sess.solve(rec, lf, settings)
        if len(blend) == 1 and not s.cartoon_use_styles:
            toon = sess.solve(rec, lf, settings, cartoon=(cs, mode, blend[0][1]))
        else:
            toon = sess.solve(rec, lf, settings, cartoon=(blend, mode, None))
    except ValueError as exc:
        raise FaceSketchError(f"the landmarks do not fit: {exc}") from None
    finally:
        if keep is not None:
            sess.last_solve = keep
    cartoon_slider.clear_keys(bpy.data.objects.get(bl.CARTOON_OBJECT))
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
    bd.set_material(obj, bd.textured_material(bl.CARTOON_OBJECT, image))
