"""Operators ``bpy.ops.facesketch.*``: thin, each reads the scene, calls the helpers (scene,
faces, head_objects, export, blender_data) and the core, and reports errors.

The logic lives in ``core`` (blender_logic, session, pipeline, cartoon, texture); the bpy
helpers in this package's scene, faces, blender_data and export modules.
"""

import json
import os
import traceback
from pathlib import Path

import bpy
import numpy as np
from bpy.props import BoolProperty, IntProperty, StringProperty

from . import export, faces, head_objects, uncertainty_attr
from . import blender_data as bd
from . import scene as sc
from .errors import FaceSketchError
from .feedback import Progress
from facesketch.core import blender_head as bh
from facesketch.core import blender_logic as bl
from facesketch.core import session as _session
from facesketch.core.landmark_file import NUM_LANDMARKS


# ---------------------------------------------------------------- poll: greyed out, and why
def missing_step(context, needs=("sketch",)) -> str | None:
    """Why an operator cannot run yet (shown in its tooltip), or None. Cheap: runs on redraw."""
    scene = getattr(context, "scene", None)
    if scene is None or not hasattr(scene, "facesketch"):
        return "no scene"
    if "sketch" in needs and sc.sketch_object(scene, required=False) is None:
        return "Import a sketch first (1. Sketch)"
    if "landmarks" in needs and sc.landmark_empties(scene, required=False) is None:
        return "Place, load or detect the 83 landmarks first (2. Landmarks)"
    if "cartoon" in needs and not scene.facesketch.cartoon_use_styles:
        cs = scene.facesketch.cartoon_object
        if cs is None:
            return "Choose a cartoon face first (Cartoon face: Import or New)"
        why = faces.cartoon_face_problem(cs)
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
        old = sc.sketch_object(scene, required=False)
        old_image = old.data if old is not None else None
        had_landmarks = sc.landmark_empties(scene, required=False) is not None
        try:
            obj = sc.load_sketch(context, self.filepath)
        except ValueError as exc:
            raise FaceSketchError(str(exc)) from None
        if had_landmarks and obj.data != old_image:
            self.report({'WARNING'}, self._previous_landmarks(context, obj))
        hidden = []
        for o in sc.enclosing_objects(context.scene, obj):
            o.hide_set(True)
            o.hide_render = True  # else a render still shows it (the sketch and face inside)
            hidden.append(o.name)
        if hidden:
            self.report({'WARNING'}, f"hid {', '.join(hidden)} in the viewport and renders: it "
                                     "enclosed the sketch (Alt+H shows it again; the "
                                     "Outliner's camera icon renders it again)")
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
            sc.place_mean_landmarks(context, scene, sketch)
        except FaceSketchError as exc:  # no model: the old landmarks cannot be re-placed
            coll = sc.landmark_collection(scene)
            for o in [o for o in coll.objects if "fs_index" in o]:
                bpy.data.objects.remove(o)
            return (f"new sketch: the landmarks of the previous sketch were removed ({exc}); "
                    "place or detect them again")
        return ("new sketch: the 83 landmarks of the previous sketch were reset to the average "
                "face: Detect Landmarks or drag them into place (import with Keep landmarks to "
                f"keep them){face}")


class FACESKETCH_OT_place_landmarks(_Base, bpy.types.Operator):
    """Put the 83 landmarks on the sketch where an average face has them, to drag into place"""
    bl_idname = "facesketch.place_landmarks"
    bl_label = "Place Landmarks"
    needs = ("sketch",)

    def run(self, context):
        scene = context.scene
        sc.place_mean_landmarks(context, scene, sc.sketch_object(scene))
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
        sketch = sc.sketch_object(scene, required=False)
        if sketch is None:
            img = lf.resolved_image_path()
            if img is None or not img.is_file():
                raise FaceSketchError(f"{path}: no sketch in the scene and the file names no "
                                      "readable image: import the sketch first")
            bl.check_fit(lf, lf.width, lf.height, path)
            sketch = sc.load_sketch(context, str(img))
        plane = sc.sketch_plane(sketch)
        try:
            bl.check_fit(lf, plane.width, plane.height, path)
        except ValueError as exc:
            raise FaceSketchError(str(exc)) from None
        px = np.array(lf.points)
        if not lf.observed.all():
            # Unplaced landmarks: the mean face fitted to the placed ones.
            with Progress(context, "loading the model", lazy=True) as progress:
                rec = sc.reconstructor(context, progress)
            mean = rec.landmark_prior_mean(sc.settings_of(scene)).reshape(NUM_LANDMARKS, 3)
            init = bl.initial_landmarks_px(mean, plane.width, plane.height)
            s, t, _ = bl.fit_scale_translation_2d(init[lf.observed], px[lf.observed])
            px[~lf.observed] = s * init[~lf.observed] + t
        empties = sc.ensure_empties(scene, sketch)
        sc.set_landmarks_px(scene, sketch, empties, px, placed=lf.observed)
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
        lf = sc.scene_landmark_file(context.scene, str(path))
        sketch = sc.sketch_object(context.scene)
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
        sketch = sc.sketch_object(scene)
        plane = sc.sketch_plane(sketch)
        image = sketch.data
        init = placed = None
        if self.from_landmarks:
            lf = sc.scene_landmark_file(scene)
            init, placed = lf.points, lf.observed
        moved = ""
        with Progress(context, "detecting the landmarks") as progress:
            rec = sc.reconstructor(context, progress)
            progress(0.6, "detecting the landmarks")
            # the pixels Blender shows (packed or not, whatever the file on disk holds now)
            pixels = bd.image_to_array(image, rgb=False)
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
        empties = sc.ensure_empties(scene, sketch)
        sc.set_landmarks_px(scene, sketch, empties, pts, placed=np.ones(len(pts), bool))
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
        empties = sc.landmark_empties(scene)
        sess = _session.get()
        perm = sess.mirror_permutation()
        local = sc.empties_local(empties)
        sel = [i for i, o in enumerate(empties) if o.select_get()]
        if not sel:
            sel = [i for i, o in enumerate(empties) if "left" in o.get("fs_region", "")] + \
                  [i for i, o in enumerate(empties)
                   if o.get("fs_region") in ("nose", "mouth", "outline") and
                   o.location.x <= bl.mirror_axis_x(local, perm)]
        new = bl.mirror_points(local, sel, perm, bl.mirror_axis_x(local, perm))
        sc.set_empties_local(empties, new)
        sess.tracker.remember(new)


class FACESKETCH_OT_load_model(_Base, bpy.types.Operator):
    """Load the FaceSketch model (once per session) and show its skin tones"""
    bl_idname = "facesketch.load_model"
    bl_label = "Load Model"
    bl_options = {'REGISTER'}

    def run(self, context):
        with Progress(context, "loading the model", lazy=True) as progress:
            rec = sc.reconstructor(context, progress)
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
        sc.sketch_object(scene)
        sc.landmark_empties(scene)
        want_head = scene.facesketch.output == 'HEAD'
        with Progress(context, "reconstructing the face") as progress:
            rec = sc.reconstructor(context, progress)
            if want_head:
                head_objects.head_core(rec)  # a bundle without head assets: ERROR, unchanged
            obj, solve = faces.solve_face(context, rec, with_texture=True, progress=progress)
            unc_warning = uncertainty_attr.take_warning()
            if unc_warning:
                self.report({'WARNING'}, unc_warning)
            head, hidden = None, []
            if want_head:
                progress(0.95, "building the head")
                head, out = head_objects.build(context, rec, obj)
            elif any(bpy.data.objects.get(n) is not None
                     for n in (bh.HEAD_OBJECT, bh.CARTOON_HEAD_OBJECT)):
                hidden = head_objects.show_face(obj)  # the face shown, the heads hidden
        sess = _session.get()
        sess.throttle.textured()
        t = solve.timings_ms
        msg = (f"{obj.name}: {len(obj.data.vertices)} vertices "
               f"({t['landmarks3d']:.1f} + {t['surface']:.1f} ms)")
        if head is not None:
            n = len(head.data.shape_keys.key_blocks) - 1 if head.data.shape_keys else 0
            msg += (f"; {head.name}: {len(head.data.vertices)} vertices, {n} shape keys, "
                    f"{len(head.children)} parts (the face is hidden under it)")
        elif not want_head and hidden:
            heads = [n for n in (bh.HEAD_OBJECT, bh.CARTOON_HEAD_OBJECT) if n in hidden]
            its = "its" if len(heads) == 1 else "their"
            msg += (f"; Output: Face hid {' and '.join(heads) or 'the heads'} and {its} parts "
                    "(Output: Head shows them again; delete them to drop them)")
        self.report({'INFO'}, msg)


class FACESKETCH_OT_new_cs_face(_Base, bpy.types.Operator):
    """Create a cartoon face to sculpt and paint, starting from the average face"""
    bl_idname = "facesketch.new_cs_face"
    bl_label = "New CS-Face"

    def run(self, context):
        with Progress(context, "loading the model", lazy=True) as progress:
            rec = sc.reconstructor(context, progress)
        from facesketch.core import images

        img = np.asarray(images.read_image(rec.bundle.mean_texture_file), np.float32)
        obj = faces.add_cs_face_object(context, bl.CS_FACE_OBJECT, rec.mean, rec, img)
        self.report({'INFO'}, f"{obj.name}: sculpt and paint it, then Make Cartoon")


class FACESKETCH_OT_import_cs_face(_FileOp, bpy.types.Operator):
    """Import a cartoon face: an OBJ made from FaceSketch's face, with its texture beside it"""
    bl_idname = "facesketch.import_cs_face"
    bl_label = "Import CS-Face"
    filter_glob: StringProperty(default="*.obj", options={'HIDDEN'})

    def run(self, context):
        from facesketch.core import cartoon

        path = Path(bpy.path.abspath(self.filepath))
        with Progress(context, "loading the model", lazy=True) as progress:
            rec = sc.reconstructor(context, progress)
        cs = cartoon.load_cs_face(path, rec.triangles, rec.fs)  # ValueError naming the problem
        replaced = faces.imported_cs_face(path) is not None
        name = f"CS-Face {path.parent.name}" if path.stem == "face" else f"CS-Face {path.stem}"
        obj = faces.add_cs_face_object(context, name, cs.vertices, rec, cs.texture,
                                       source=path)
        self.report({'INFO'}, f"{obj.name} imported from {path}" + (
            " (replacing the one imported from it before)" if replaced else ""))


class FACESKETCH_OT_import_bundled_cs_face(_Base, bpy.types.Operator):
    """Import the cartoon face chosen in the list"""
    bl_idname = "facesketch.import_bundled_cs_face"
    bl_label = "Import Bundled CS-Face"

    def run(self, context):
        from . import cartoon_styles

        name = context.scene.facesketch.bundled_cs_face
        lib = {ident: path for ident, _label, path in cartoon_styles.library(context)}
        if name not in lib:
            raise FaceSketchError("no bundled CS-faces found in the add-on's data/cartoon")
        return bpy.ops.facesketch.import_cs_face(filepath=str(lib[name]))


class FACESKETCH_OT_refresh_cartoon_styles(_Base, bpy.types.Operator):
    """List the bundled cartoon styles and those in your folders (Preferences), keeping the
    weights already set"""
    bl_idname = "facesketch.refresh_cartoon_styles"
    bl_label = "Refresh Cartoon Styles"
    needs = ()

    def run(self, context):
        from . import cartoon_styles

        problems = cartoon_styles.refresh(context.scene, context)
        n = len(context.scene.facesketch.cartoon_styles)
        if problems:
            self.report({'WARNING'}, f"{n} cartoon styles; " + "; ".join(problems))
        else:
            self.report({'INFO'}, f"{n} cartoon styles")


class FACESKETCH_OT_make_cartoon(_Base, bpy.types.Operator):
    """Build the cartoon version of the sketched face (FaceSketch Cartoon)"""
    bl_idname = "facesketch.make_cartoon"
    bl_label = "Make Cartoon"
    needs = ("sketch", "landmarks", "cartoon")

    def run(self, context):
        scene = context.scene
        s = scene.facesketch
        sc.sketch_object(scene)
        sc.landmark_empties(scene)
        with Progress(context, "building the cartoon") as progress:
            rec = sc.reconstructor(context, progress)
            obj = faces.build_cartoon(context, rec, progress)
        # the object just built is what the user sees (and Export writes): a stale cartoon
        # head of an earlier Output: Head build must not stay in front of it. With Output:
        # Head, build_cartoon made FaceSketch Cartoon Head (As slider: the human head with the
        # slider's keys, driven by the cartoon's Cartoon key) and hid the cartoon under it.
        if s.output != 'HEAD':
            head_objects.show_object(obj)
            stale = head_objects.head_objects(scene, cartoon=True)
            if stale:
                head_objects.hide_heads(stale)
        if s.cartoon_use_styles:
            what = ", ".join(f"{st.name} {st.weight:.2f}" for st in s.cartoon_styles
                             if st.weight > 0)
        else:
            what = f"weight {s.cartoon_weight:.2f}"
        slider = ""
        if s.cartoon_as_shape_key:
            slider = f"; slider: {obj.name}'s Cartoon shape key" + (
                f", which drives {bh.CARTOON_HEAD_OBJECT}" if s.output == 'HEAD' else "")
        self.report({'INFO'}, f"{obj.name} built ({bl.cli_word(s.cartoon_mode)}, {what}{slider})")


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
            self.filepath = "face" + export.EXPORTERS[self.format][2]
        return super().invoke(context, event)

    def run(self, context):
        if not self.filepath:
            raise FaceSketchError("no output file given")
        if not export.exporter_available(self.format):
            raise FaceSketchError(f"Blender's {self.format} exporter is not enabled "
                                  "(Preferences > Add-ons)")
        path = export.written_path(Path(bpy.path.abspath(self.filepath)), self.format)
        if not path.parent.is_dir():
            raise FaceSketchError(f"{path.parent}: no such folder")
        scene = context.scene
        objs = export.export_objects(scene)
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
            for o, m in zip(objs, export.export_layout(objs)):
                o.hide_set(False)
                o.hide_viewport = False
                o.matrix_world = m
                o.select_set(True)
            vl.objects.active = objs[0]
            vl.update()
            module, name, _ext = export.EXPORTERS[self.format]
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
                    extra = export.obj_textures(path, objs)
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


CLASSES = (FACESKETCH_OT_import_sketch, FACESKETCH_OT_place_landmarks,
           FACESKETCH_OT_load_landmarks, FACESKETCH_OT_save_landmarks,
           FACESKETCH_OT_detect_landmarks, FACESKETCH_OT_mirror_landmarks,
           FACESKETCH_OT_load_model, FACESKETCH_OT_set_skin_tone, FACESKETCH_OT_reconstruct,
           FACESKETCH_OT_new_cs_face, FACESKETCH_OT_import_cs_face,
           FACESKETCH_OT_import_bundled_cs_face, FACESKETCH_OT_refresh_cartoon_styles,
           FACESKETCH_OT_make_cartoon,
           FACESKETCH_OT_export_face)


register, unregister = bpy.utils.register_classes_factory(CLASSES)
