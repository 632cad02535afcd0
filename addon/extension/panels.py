"""The 3D View sidebar tab "FaceSketch": Sketch, Landmarks, Descriptors, Reconstruct, Cartoon,
Export."""

import bpy

from . import export, preferences
from facesketch.core import blender_logic as bl
from facesketch.core import cartoon_keys
from facesketch.core import options
from facesketch.core.landmark_file import NUM_LANDMARKS
from facesketch.core import session as _session


class _Panel:
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "FaceSketch"


class FACESKETCH_PT_sketch(_Panel, bpy.types.Panel):
    bl_label = "1. Sketch"
    bl_order = 0

    def draw(self, context):
        s = context.scene.facesketch
        col = self.layout.column(align=True)
        col.operator("facesketch.import_sketch", icon='IMAGE_REFERENCE')
        sk = s.sketch_object
        if sk is not None and sk.data is not None:
            col.label(text=f"{sk.data.name}: {sk.data.size[0]} x {sk.data.size[1]} px", icon='IMAGE_DATA')
        else:
            col.label(text="No sketch yet")
            return
        # compare the drawing with the mesh
        col = self.layout.column(align=True)
        col.label(text="Show the face as:")
        col.row(align=True).prop(s, "face_display", expand=True)
        col.prop(s, "sketch_in_front")
        col.prop(s, "sketch_opacity", slider=True, text="Opacity")


class FACESKETCH_PT_landmarks(_Panel, bpy.types.Panel):
    bl_label = "2. Landmarks"
    bl_order = 1

    def draw(self, context):
        scene = context.scene
        s = scene.facesketch
        layout = self.layout
        col = layout.column(align=True)
        col.operator("facesketch.place_landmarks", icon='EMPTY_DATA')
        row = col.row(align=True)
        row.operator("facesketch.load_landmarks", icon='FILE_FOLDER', text="Load")
        row.operator("facesketch.save_landmarks", icon='FILE_TICK', text="Save")
        row = col.row(align=True)
        row.operator("facesketch.detect_landmarks", icon='VIEWZOOM', text="Detect")
        row.operator("facesketch.detect_landmarks", icon='EMPTY_DATA',
                     text="Refine").from_landmarks = True
        row = layout.row(align=True)
        row.prop(s, "mirror", icon='MOD_MIRROR')
        row.operator("facesketch.mirror_landmarks", text="Mirror Now")
        layout.prop(s, "landmark_size", slider=True)
        coll = bpy.data.collections.get(bl.LANDMARK_COLLECTION)
        n = len(coll.objects) if coll else 0
        layout.label(text=f"{n} / {NUM_LANDMARKS} landmarks",
                     icon='CHECKMARK' if n == NUM_LANDMARKS else 'INFO')
        if s.landmark_source:
            layout.label(text=bpy.path.basename(s.landmark_source), icon='FILE')
        if s.detection_confidence >= 0:
            low = s.detection_confidence < bl.LOW_CONFIDENCE
            layout.label(text=f"detected, confidence {s.detection_confidence:.2f}"
                         + (": check the points" if low else ""),
                         icon='ERROR' if low else 'CHECKMARK')


class FACESKETCH_PT_descriptors(_Panel, bpy.types.Panel):
    bl_label = "3. Descriptors"
    bl_order = 2

    def draw(self, context):
        s = context.scene.facesketch
        layout = self.layout
        # labels above their fields: nothing is cut off at the default sidebar width
        col = layout.column(align=True)
        col.label(text="Gender:")
        col.prop(s, "gender", text="")
        col.label(text="Ethnicity:")
        col.prop(s, "ethnicity", text="")
        layout.label(text=f"Skin tone: {s.skin_tone}")
        if len(s.skin_swatches) == options.SKIN_TONES:
            grid = layout.grid_flow(row_major=True, columns=5, even_columns=True, align=True)
            for i, sw in enumerate(s.skin_swatches):
                cell = grid.column(align=True)
                swatch = cell.row()
                swatch.enabled = False  # shows the tone; the number below selects it
                swatch.prop(sw, "color", text="")
                op = cell.operator("facesketch.set_skin_tone", text=str(i),
                                   depress=(i == s.skin_tone))
                op.index = i
        else:
            layout.operator("facesketch.load_model", text="Load Model (skin tones)", icon='IMPORT')


class FACESKETCH_PT_reconstruct(_Panel, bpy.types.Panel):
    bl_label = "4. Reconstruct"
    bl_order = 3

    def draw(self, context):
        s = context.scene.facesketch
        layout = self.layout
        col = layout.column(align=True)
        col.label(text="Method:")
        col.prop(s, "method", text="")
        col.label(text="Sketch drawn as:")
        col.prop(s, "projection", text="")
        col.label(text="Eye distance (mm):")
        col.prop(s, "known_ipd_mm", text="")
        col = layout.column(align=True)
        col.label(text="Output:")
        col.row(align=True).prop(s, "output", expand=True)
        if s.output == 'HEAD':
            col = layout.column(align=True)
            col.label(text="Iris:")
            col.prop(s, "iris", text="")
            col.label(text="Eyebrows:")
            col.prop(s, "eyebrows", text="")
        row = layout.row(align=True)
        row.prop(s, "live_update", icon='PLAY')
        if bpy.data.objects.get(bl.CARTOON_OBJECT) is not None:
            row.prop(s, "cartoon_follows", text="Cartoon", toggle=True)
        layout.operator("facesketch.reconstruct", icon='USER')
        for text, icon in panel_live_status(context):
            layout.label(text=text, icon=icon)
        t = _session.get().timings
        if t and s.live_update:
            layout.label(text=f"last live re-solve: {t[-1]:.1f} ms")


class FACESKETCH_PT_cartoon(_Panel, bpy.types.Panel):
    bl_label = "5. Cartoon"
    bl_order = 4

    def draw(self, context):
        s = context.scene.facesketch
        layout = self.layout
        row = layout.row(align=True)
        row.prop(s, "bundled_cs_face", text="")
        row.operator("facesketch.import_bundled_cs_face", text="Import", icon='IMPORT')
        row = layout.row(align=True)
        row.operator("facesketch.import_cs_face", text="Import OBJ", icon='FILE_FOLDER')
        row.operator("facesketch.new_cs_face", text="New", icon='ADD')
        row = layout.row(align=True)  # any mesh (issue 17): the selected object, wrapped
        row.operator("facesketch.place_cs_face_landmarks", text="Landmarks", icon='EMPTY_DATA')
        row.operator("facesketch.make_cs_face_from_selected", text="From Selected",
                     icon='MESH_DATA')
        layout.prop(s, "cartoon_use_styles")
        if s.cartoon_use_styles:
            row = layout.row()
            row.template_list("FACESKETCH_UL_cartoon_styles", "", s, "cartoon_styles", s,
                              "cartoon_styles_index", rows=4)
            row.operator("facesketch.refresh_cartoon_styles", text="", icon='FILE_REFRESH')
            total = sum(st.weight for st in s.cartoon_styles)
            over = total > 1.0 + options.WEIGHT_SUM_TOLERANCE  # float32 weights: 0.6 + 0.4 is 1
            layout.label(text=f"weights sum to {total:.2f}" + (" (at most 1!)" if over else ""),
                         icon='ERROR' if over else 'INFO')
        else:
            layout.prop(s, "cartoon_object")
        layout.prop(s, "cartoon_mode")
        if not s.cartoon_use_styles:
            layout.prop(s, "cartoon_weight", slider=True)
        layout.prop(s, "cartoon_color", expand=True)
        layout.prop(s, "cartoon_as_shape_key")
        layout.operator("facesketch.make_cartoon", icon='MONKEY')
        toon = bpy.data.objects.get(bl.CARTOON_OBJECT)
        keys = toon.data.shape_keys if toon is not None and toon.type == 'MESH' else None
        if keys is not None and cartoon_keys.KEY_NAME in keys.key_blocks:
            layout.prop(keys.key_blocks[cartoon_keys.KEY_NAME], "value", text="Cartoon slider",
                        slider=True)


class FACESKETCH_UL_cartoon_styles(bpy.types.UIList):
    """The style library: one row per CS-face with its weight."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname,
                  index=0):
        row = layout.row(align=True)
        row.label(text=item.name, icon='MONKEY')
        row.prop(item, "weight", text="", slider=True)


class FACESKETCH_PT_export(_Panel, bpy.types.Panel):
    bl_label = "6. Export"
    bl_order = 5

    def draw(self, context):
        col = self.layout.column(align=True)
        col.label(text="The face (or head) and cartoon:")
        for fmt, text in (("GLTF", "glTF 2.0 (.glb)"), ("FBX", "FBX (.fbx)"),
                          ("OBJ", "Wavefront (.obj)")):
            if export.exporter_available(fmt):  # glTF and FBX are add-ons one can disable
                col.operator("facesketch.export_face", text=text, icon='EXPORT').format = fmt


def panel_live_status(context):
    """The Reconstruct panel's live-update lines: [(text, icon)]."""
    s = context.scene.facesketch
    try:
        loaded = _session.get().loaded(preferences.model_dir(context)) is not None  # one stat
    except ValueError:  # a model path that cannot be resolved: not loaded
        loaded = False
    st = bl.live_status(bool(s.live_update), bpy.data.objects.get(bl.FACE_OBJECT) is not None,
                        loaded, bpy.data.objects.get(bl.CARTOON_OBJECT) is not None,
                        bool(s.cartoon_follows))
    out = [st] if st else []
    job = _session.get().job
    if job is not None and job.feedback:
        out.append((f"Updating the texture… {int(100 * job.fraction)}%", 'TIME'))
    return out


CLASSES = (FACESKETCH_PT_sketch, FACESKETCH_PT_landmarks, FACESKETCH_PT_descriptors,
           FACESKETCH_PT_reconstruct, FACESKETCH_UL_cartoon_styles, FACESKETCH_PT_cartoon,
           FACESKETCH_PT_export)


register, unregister = bpy.utils.register_classes_factory(CLASSES)
