"""FaceSketch Face and FaceSketch Cartoon: solved from the scene's landmarks by the pipeline's
stages (``scene_request`` builds the pipeline.Request; ``pipeline.geometry`` through the
session's cache, ``pipeline.texture``), placed over the sketch; the cartoon face (CS-face) read
from its Blender object."""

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


def scene_request(context, landmarks=None, cartoon=None):
    """The pipeline.Request of the scene: its landmarks (``landmarks``: sc.scene_landmarks,
    read once by the caller), settings and the preference's texture size; ``cartoon`` a
    pipeline.Cartoon or None. The add-on's Reconstruct, Make Cartoon, live update and texture
    job all run the pipeline's stages on it (pipeline.geometry, pipeline.texture)."""
    from facesketch.core import pipeline

    scene = context.scene
    lf = sc.scene_landmark_file(scene, landmarks=landmarks)
    return pipeline.Request(lf, sc.settings_of(scene),
                            texture_size=preferences.texture_size(context), cartoon=cartoon)


def scene_cartoon(context, blend):
    """The pipeline.Cartoon of the scene's cartoon settings and ``blend`` ((CsFace, weight)
    pairs, cartoon_blend)."""
    from facesketch.core import pipeline

    s = context.scene.facesketch
    return pipeline.Cartoon(list(blend), bl.cli_word(s.cartoon_mode),
                            color=bl.cli_word(s.cartoon_color))


def texture_reuse(rec, request, geom):
    """(the face's current texture and its report, or None; the texture_key of ``geom``'s
    texture): the current texture is given to pipeline.texture, not synthesised again, when
    the region search chooses the same subjects (the key is the search's, ~1 ms)."""
    sess = _session.get()
    s = request.settings
    synth = rec.texture_synthesizer(request.texture_size)
    key = _session.texture_key(synth.size, synth.search(geom.landmarks3d, s.gender, s.ethnicity,
                                                        s.skin_tone), s.skin_tone)
    if key == sess.face_texture_key and sess.face_texture is not None:
        return (sess.face_texture, {"reused": True}), key
    return None, key


def make_texture(context, rec, request, geom, progress=None):
    """The pipeline's texture stage for ``geom`` (the human texture; the cartoon's too when
    ``request.cartoon``): (pipeline.Texture, the human texture's texture_key). The face's
    current texture is reused when the region search chooses the same subjects."""
    from facesketch.core import pipeline

    discard_texture_job()  # one thread per synthesizer
    human, key = texture_reuse(rec, request, geom)
    steps = {"skin texture": (0.6, "synthesising the skin texture"),
             "cartoon texture": (0.92, "cartoon texture")}
    tex = pipeline.texture(rec, request, geom, human=human,
                           progress=(lambda stage: progress(*steps[stage])) if progress else None)
    if human is None:
        key = _session.texture_key(request.texture_size, tex.report["regions"],
                                   tex.report["skin_tone"])
    return tex, key


def solve_face(context, rec, with_texture=True, progress=None):
    """Scene landmarks -> FaceSketch Face (created or updated), through the pipeline's stages:
    geometry (session.solve: pipeline.geometry, kept as the session's last solve) and, with
    ``with_texture``, texture (pipeline.texture). Live update calls it without texture.
    Returns the object and the pipeline.Geometry."""
    scene = context.scene
    landmarks = sc.scene_landmarks(scene)
    request = scene_request(context, landmarks)
    sess = _session.get()
    try:
        solve = sess.solve(rec, request)
    except ValueError as exc:
        raise FaceSketchError(f"the landmarks do not fit: {exc}") from None
    placement = face_placement(scene, rec, solve.vertices, landmarks)
    image = None
    if with_texture:
        tex, key = make_texture(context, rec, request, solve, progress)
        if progress and not tex.report.get("reused"):
            progress(0.9, "skin texture done")
        img = tex.human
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
    from . import uncertainty_attr

    if with_texture:  # a full Reconstruct (live re-solves come without texture)
        uncertainty_attr.set_uncertainty(obj, rec, request, solve)
    else:  # a live re-solve: the shape moved, the old uncertainty map is dropped
        uncertainty_attr.mark_stale(obj)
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


#: The collection imported and new CS-faces go into: shown in the viewport, never rendered
#: (the cartoon is built from their mesh data, they are not part of the picture).
CS_FACE_COLLECTION = "FaceSketch CS-Faces"
#: Where the CS-faces sit: left of the sketch, one slot per face along -x (m), so they do not
#: overlap each other (a face is ~0.15 m wide).
CS_FACE_X0, CS_FACE_SPACING = -0.3, 0.2
#: The file a CS-face object was imported from (re-importing that file replaces it).
CS_FACE_SOURCE = "facesketch_cs_face_source"


def cs_face_collection(scene):
    """The scene's "FaceSketch CS-Faces" collection (made if needed; excluded from render)."""
    coll = bpy.data.collections.get(CS_FACE_COLLECTION)
    if coll is None:
        coll = bpy.data.collections.new(CS_FACE_COLLECTION)
        coll.hide_render = True
    if coll.name not in scene.collection.children:
        try:
            scene.collection.children.link(coll)
        except RuntimeError:  # linked further down already
            pass
    return coll


def _free_slot_x(coll, skip=None) -> float:
    """The first slot's x (CS_FACE_X0, then CS_FACE_SPACING further left each) that no other
    CS-face in the collection occupies."""
    taken = [o.location.x for o in coll.objects if o != skip and o.type == 'MESH']
    k = 0
    while any(abs(x - (CS_FACE_X0 - k * CS_FACE_SPACING)) < 0.5 * CS_FACE_SPACING for x in taken):
        k += 1
    return CS_FACE_X0 - k * CS_FACE_SPACING


def imported_cs_face(source):
    """The CS-face object imported from the file ``source`` before (None if there is none)."""
    if not source:
        return None
    key = str(Path(source).resolve())
    return next((o for o in bpy.data.objects if o.type == 'MESH' and o.get(CS_FACE_SOURCE) == key),
                None)


def add_cs_face_object(context, name, vertices_mm, rec, texture_img, source=None):
    """The CS-face object ``name`` (mesh on the template topology, packed texture), chosen as the
    cartoon face. Put in the "FaceSketch CS-Faces" collection (not rendered) at a free slot left
    of the sketch. ``source``: the file it is read from; an object imported from that file
    before (the same style again, or a re-wrap of the same character) is replaced in place (its
    mesh and texture; its name, location and collections are kept) rather than duplicated."""
    scene = context.scene
    coll = cs_face_collection(scene)
    obj = imported_cs_face(source)
    mesh = bd.build_mesh(name, vertices_mm, rec.triangles, rec.uv)
    if obj is not None:
        old = obj.data
        obj.data = mesh
        mesh.name = obj.name
        if old is not None and old.users == 0:
            bpy.data.meshes.remove(old)
        if obj.name not in scene.objects:  # deleted by the user, or in another scene
            coll.objects.link(obj)
    else:
        obj = bpy.data.objects.new(name, mesh)
        coll.objects.link(obj)
        obj.location = (_free_slot_x(coll, skip=obj), 0.0, 0.0)
        if source:
            obj[CS_FACE_SOURCE] = str(Path(source).resolve())
    # named after the object (a "name.001" has its own texture, not the first one's)
    image = bd.image_from_array(bl.texture_image_name(obj.name), texture_img)
    bd.set_material(obj, bd.textured_material(obj.name, image))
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
    """FaceSketch Cartoon (created or updated) from the scene's landmarks and cartoon face(s),
    through the pipeline's stages: its surface (pipeline.geometry with the cartoon) and its
    texture (pipeline.texture: the human texture's detail on the cartoon's). With Cartoon > As
    slider, the human solve with the shape key "Cartoon" (its value the weight), driven
    correctives and a driven texture mix (cartoon_slider)."""
    from . import cartoon_slider

    s = context.scene.facesketch
    blend = cartoon_blend(context, rec)
    slider = bool(s.cartoon_as_shape_key)
    if slider and bl.cli_word(s.cartoon_mode) != "blend":
        raise FaceSketchError("the slider is Eq. 5's blend weight: set Mode to Blend")
    obj, _cs, geom = cartoon_surface(context, rec, blend=blend)
    request = geom.request
    if not slider:
        cartoon_slider.remove_mix(obj, bl.CARTOON_OBJECT)
        tex, _key = make_texture(context, rec, request, geom, progress)
        set_cartoon_texture(context.scene, rec, bd.image_from_array(bl.CARTOON_IMAGE,
                                                                    tex.cartoon))
        if s.output == 'HEAD':  # the cartoon head (issue 13): FaceSketch Cartoon Head
            from . import head_objects

            head_objects.build_cartoon_head(context, rec, obj, tex.cartoon,
                                            request.cartoon.total_weight())
        return obj
    # the slider: the human texture (the pipeline's texture stage without the cartoon) and the
    # cartoon texture at the slider's two ends
    from dataclasses import replace

    from facesketch.core import cartoon_keys

    human, _key = make_texture(context, rec, replace(request, cartoon=None), geom, progress)
    if progress:
        progress(0.92, "cartoon texture")
    synth = rec.texture_synthesizer(request.texture_size)
    color = request.cartoon.color
    textures = [(cs.texture, w) for cs, w in blend]
    total = sum(w for _cs, w in blend)
    try:
        solver = cartoon_keys.blend_solver(rec, blend, geom.landmarks3d, request.settings)
        keys = cartoon_keys.build_keys(solver)
    except ValueError as exc:
        raise FaceSketchError(f"the landmarks do not fit: {exc}") from None
    cartoon_slider.set_keys(obj, keys, total)
    t0, t1 = cartoon_keys.texture_end_points(synth, human.human, textures, color)
    cartoon_slider.set_mix_material(obj, bl.CARTOON_OBJECT,
                                    bd.image_from_array(bl.CARTOON_IMAGE + " 0", t0),
                                    bd.image_from_array(bl.CARTOON_IMAGE, t1))
    if s.output == 'HEAD':  # the slider's cartoon head (issue 13): driven by its Cartoon key
        from . import head_objects

        if progress:
            progress(0.96, "cartoon head")
        head_objects.build_slider_cartoon_head(context, rec, obj, keys, solver, human.human, t1)
    return obj


def cartoon_surface(context, rec, human=None, blend=None):
    """FaceSketch Cartoon's surface and placement from the scene's landmarks and cartoon face:
    the pipeline's geometry stage with the scene's cartoon (the object is created if needed;
    its texture is left as it is). Returns (object, CsFace, the pipeline.Geometry: the human
    surface and the cartoon's, its request the scene's with the cartoon). ``human``: the
    face's geometry of these landmarks, if there is one (live update: only the cartoon is
    solved). ``blend``: the (CsFace, weight) list to use (default cartoon_blend). The
    session's last solve stays the face's. A slider cartoon's shape keys are removed (the
    surface is baked)."""
    from . import cartoon_slider

    scene = context.scene
    blend = blend if blend is not None else cartoon_blend(context, rec)
    cs = blend[0][0]
    landmarks = sc.scene_landmarks(scene)
    sess = _session.get()
    try:
        request = scene_request(context, landmarks, scene_cartoon(context, blend))
        geom = sess.solve(rec, request, human)  # a cartoon request: not the face's last solve
    except ValueError as exc:
        raise FaceSketchError(f"the landmarks do not fit: {exc}") from None
    if sess.last_solve is None:  # no face solved yet: this one's human surface is the face's
        from dataclasses import replace

        sess.last_solve = replace(geom, request=replace(request, cartoon=None), cartoon=None,
                                  report={k: v for k, v in geom.report.items() if k != "cartoon"})
    cartoon_slider.clear_keys(bpy.data.objects.get(bl.CARTOON_OBJECT))
    obj = face_object(scene, bl.CARTOON_OBJECT, bl.CARTOON_OBJECT, geom.cartoon, rec,
                      None, bl.CARTOON_OBJECT)
    hp = face_placement(scene, rec, geom.vertices, landmarks)
    cp = face_placement(scene, rec, geom.cartoon, landmarks)
    cp = cp.shifted(bl.CARTOON_GAP * bl.face_width_local(geom.vertices, hp)
                    + hp.translation[0] - cp.translation[0])
    place_object(obj, landmarks[0], cp)
    obj["facesketch_cartoon_of"] = bl.FACE_OBJECT
    # the cartoon head (issue 13) follows its cartoon (the slider keys were just cleared; a
    # slider cartoon head is built after this, by build_cartoon)
    from . import head_objects

    head_objects.follow_cartoon_head(rec, obj, geom.cartoon)
    return obj, cs, geom


def set_cartoon_texture(scene, rec, image) -> None:
    """Give FaceSketch Cartoon its material with ``image``."""
    obj = bpy.data.objects.get(bl.CARTOON_OBJECT)
    if obj is None or obj.type != 'MESH':
        return
    bd.set_material(obj, bd.textured_material(bl.CARTOON_OBJECT, image))
