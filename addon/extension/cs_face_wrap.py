"""Operators wrapping the selected mesh as a CS-face (issue 17): "Place CS-Face Landmarks" and
"Make CS-Face from Selected". The logic is ``facesketch.core.wrap``; this is the glue: the
selected object's evaluated mesh (modifiers applied, object transform applied, metres -> mm in
the model frame), its UVs and image or base colour, the landmark empties, the output folder
and the import through ``import_cs_face``.
"""

import re
from pathlib import Path

import bpy
import numpy as np
from bpy.props import StringProperty

from . import blender_data as bd
from . import preferences
from .errors import FaceSketchError
from .feedback import Progress
from .operators import _Base
from facesketch.core import blender_logic as bl

#: The collection of the character's landmark empties (its "fs_character": the object's name).
COLLECTION = "FaceSketch CS-Face Landmarks"
#: Empties are detected points while they stay within this (mm) of where they were placed.
MOVED_MM = 0.05
#: The landmark empties are named this plus the landmark's name ("CS nose.tip").
EMPTY_PREFIX = "CS "


def _character(context):
    obj = context.active_object
    if obj is None or obj.type != 'MESH':
        raise FaceSketchError("select the character's mesh object (the active object must be "
                              "a mesh)")
    return obj


def character_mesh(context, obj):
    """The object's evaluated mesh as a meshfile.CharacterMesh in the model frame (mm)."""
    from facesketch.core import meshfile

    dg = context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    me = ev.to_mesh()
    try:
        me.calc_loop_triangles()
        n = len(me.vertices)
        co = np.empty(n * 3, np.float32)
        me.vertices.foreach_get("co", co)
        m = np.asarray(obj.matrix_world, np.float64)
        world = co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]
        lt = me.loop_triangles
        tri = np.empty(len(lt) * 3, np.int32)
        lt.foreach_get("vertices", tri)
        loops = np.empty(len(lt) * 3, np.int32)
        lt.foreach_get("loops", loops)
        cuv = None
        if me.uv_layers.active is not None and len(me.loops):
            uv = np.empty(len(me.loops) * 2, np.float32)
            me.uv_layers.active.data.foreach_get("uv", uv)
            cuv = uv.reshape(-1, 2)[loops].reshape(-1, 3, 2).astype(np.float64)
    finally:
        ev.to_mesh_clear()
    if n > meshfile.MAX_VERTICES:
        raise FaceSketchError(f"'{obj.name}': {n} vertices, at most {meshfile.MAX_VERTICES} are "
                              "wrapped (decimate it)")
    tex, color = None, np.asarray(meshfile.DEFAULT_COLOR)
    im = bd.material_image(obj)
    if im is not None and cuv is not None:
        try:
            tex = np.ascontiguousarray(bd.image_to_array(im)[..., :3], np.float32)
        except FaceSketchError:
            tex = None
    for slot in obj.material_slots:
        nt = bd.node_tree(slot.material) if slot.material is not None else None
        bsdf = next((x for x in nt.nodes if x.type == 'BSDF_PRINCIPLED'), None) if nt else None
        if bsdf is not None:
            color = np.clip(np.asarray(bd.bsdf_input(bsdf, "Base Color").default_value[:3]), 0, 1)
            break
    return meshfile.CharacterMesh(bl.blender_to_model(world), tri.reshape(-1, 3).astype(np.int64),
                                  cuv, tex, color, f"'{obj.name}'")


def _wrap_model(context, progress):
    from facesketch.core import wrap

    progress(0.05, "loading the model")
    return wrap.load_model(preferences.model_dir(context))


def _empties(obj):
    coll = bpy.data.collections.get(COLLECTION)
    if coll is None or coll.get("fs_character") != obj.name:
        return None
    return sorted((o for o in coll.objects if o.type == 'EMPTY' and "fs_index" in o),
                  key=lambda o: o["fs_index"])


def _remove_collection():
    coll = bpy.data.collections.get(COLLECTION)
    if coll is not None:
        for o in list(coll.objects):
            bpy.data.objects.remove(o, do_unlink=True)
        bpy.data.collections.remove(coll)


def _unmoved(empty, model_pos) -> bool:
    """Whether an empty is still where Place CS-Face Landmarks put it (its ``fs_detected``
    position, model mm, within MOVED_MM). An empty without it (added by hand) is given."""
    d = empty.get("fs_detected")
    if d is None or len(d) != 3:
        return False
    return bool(np.linalg.norm(np.asarray(d, np.float64) - model_pos) <= MOVED_MM)


class FACESKETCH_OT_place_cs_face_landmarks(_Base, bpy.types.Operator):
    """Find the 83 landmarks on the selected mesh (a front drawing of it and the detector) and
    put them on it as empties you can move before Make CS-Face from Selected"""
    bl_idname = "facesketch.place_cs_face_landmarks"
    bl_label = "Place CS-Face Landmarks"

    def run(self, context):
        from facesketch.core import wrap

        obj = _character(context)
        with Progress(context, "placing the CS-face landmarks") as progress:
            wm = _wrap_model(context, progress)
            progress(0.2, "reading the mesh")
            mesh, _ = wrap.prepare_mesh(character_mesh(context, obj), f"'{obj.name}'",
                                        caller="blender")
            progress(0.4, "detecting the landmarks on a front drawing")
            _, ok, info = wrap.detect_landmarks(wm, mesh, where=f"'{obj.name}'",
                                                caller="blender")
            pts = info["all_points"]
        # nothing was added before here: a refusal leaves the scene as it was
        _remove_collection()
        coll = bpy.data.collections.new(COLLECTION)
        context.scene.collection.children.link(coll)
        coll["fs_character"] = obj.name
        pos = bl.model_to_blender(pts)
        size = 0.004 * max(obj.dimensions) / 0.25 if max(obj.dimensions) > 0 else 0.004
        for i in range(83):
            e = bpy.data.objects.new(f"{EMPTY_PREFIX}{bl.landmark_name(i)}", None)
            sure = bool(ok[i])
            # unsure points (outline, unpainted brows, no line under them): a smaller cube,
            # not given to the fit unless moved
            e.empty_display_type = 'SPHERE' if sure else 'CUBE'
            e.empty_display_size = size if sure else 0.5 * size
            e.location = pos[i]
            e["fs_index"] = i
            e["fs_detected"] = [float(c) for c in pts[i]]
            e["fs_unsure"] = not sure
            coll.objects.link(e)
        self.report({'INFO'}, f"83 landmarks on '{obj.name}': {int(ok.sum())} sure (spheres), "
                              f"{83 - int(ok.sum())} unsure (small cubes, left to the surface "
                              "fit unless you move them); move the wrong ones, then Make "
                              "CS-Face")


class FACESKETCH_OT_make_cs_face_from_selected(_Base, bpy.types.Operator):
    """Wrap the selected mesh (any topology) as a CS-face: the template registered onto it, its
    texture or colour transferred; written into a folder and imported as the cartoon face"""
    bl_idname = "facesketch.make_cs_face_from_selected"
    bl_label = "Make CS-Face from Selected"
    directory: StringProperty(
        name="Folder", subtype='DIR_PATH', default="",
        description="Where the CS-face folder is written (empty: the extension's user folder "
                    "cs_faces/<object name>)")

    def run(self, context):
        from facesketch.core import safeio, wrap

        obj = _character(context)
        empties = _empties(obj)
        with Progress(context, "making the CS-face") as progress:
            wm = _wrap_model(context, progress)
            progress(0.15, "reading the mesh")
            mesh = character_mesh(context, obj)
            landmarks, detected = None, False
            if empties:
                pts = np.zeros((83, 3))
                obs = np.zeros(83, bool)
                # only the empties the artist moved are given (full weight); the others stay
                # detected points (soft, released in the fine levels of the fit)
                detected = np.zeros(83, bool)
                for e in empties:
                    i = int(e["fs_index"])
                    if 0 <= i < 83:
                        pts[i] = bl.blender_to_model(np.asarray(e.matrix_world.translation))[0]
                        unmoved = _unmoved(e, pts[i])
                        # an unsure point the artist left alone is not used (the surface fits
                        # it); moved, it is given
                        obs[i] = not (unmoved and e.get("fs_unsure", False))
                        detected[i] = unmoved
                landmarks = (pts, obs)
            progress(0.3, "fitting the template" if empties else "detecting the landmarks")

            def say(msg):
                progress(0.5 if "fit" in msg else 0.35 if "landmarks" in msg else 0.8,
                         msg.strip())

            w = wrap.wrap_mesh(mesh, wm, landmarks, progress=say, where=f"'{obj.name}'",
                               detected=detected, caller="blender")
            out = self._folder(obj)
            progress(0.9, f"writing {out}")
            safeio.write_dir(out, w.files)
        r = bpy.ops.facesketch.import_cs_face(filepath=str(out / "face.obj"))
        if r != {'FINISHED'}:
            raise FaceSketchError(f"{out / 'face.obj'}: written but could not be imported")
        lr = w.report["landmark_residual_mm"]
        src = w.report["landmarks"]["source"]
        self.report({'INFO'}, f"CS-face of '{obj.name}' in {out}: landmarks {src}, landmark "
                              f"residual mean {lr['mean']:.2f} mm, no folds")

    def _folder(self, obj) -> Path:
        name = re.sub(r"[^A-Za-z0-9_.-]+", "_", obj.name).strip("._") or "character"
        if self.directory:
            return Path(bpy.path.abspath(self.directory)) / name
        try:
            base = bpy.utils.extension_path_user(preferences.ADDON_ID, path="cs_faces",
                                                 create=True)
        except (ValueError, AttributeError):  # a legacy add-on install
            base = bpy.utils.user_resource('DATAFILES', path="facesketch/cs_faces", create=True)
        return Path(base) / name


CLASSES = (FACESKETCH_OT_place_cs_face_landmarks, FACESKETCH_OT_make_cs_face_from_selected)

register, unregister = bpy.utils.register_classes_factory(CLASSES)
