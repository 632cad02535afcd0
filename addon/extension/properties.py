"""Scene settings: ``bpy.context.scene.facesketch`` (INTERFACE.md)."""

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty,
                       FloatVectorProperty, IntProperty, PointerProperty, StringProperty)

from facesketch.core import blender_head as bh
from facesketch.core import blender_logic as bl

_LABELS = {"meshik": ("MeshIK", "The best fit: bends a learned face shape to every landmark"),
           "rbf": ("RBF", "Simpler: smoothly warps the average face to the landmarks"),
           "linear": ("Linear", "Simpler: the closest blend of the learned face shapes"),
           "mean": ("Mean face", "The average face, only moved and scaled onto the sketch"),
           "surface-only": ("Surface only", "The cartoon face's own shape, fitted to your "
                                            "landmarks"),
           "blend": ("Blend", "A mix of the human face and the cartoon face, set by Weight"),
           "rgb": ("RGB", "Copy the sketch face's skin detail in full colour"),
           "hsv": ("HSV", "Copy only brightness and saturation: keeps the cartoon's own colours"),
           "file": ("Automatic", "The camera saved with loaded landmarks, else perspective"),
           "perspective": ("Perspective", "The sketch was drawn as a camera sees (foreshortened)"),
           "parallel": ("Parallel", "The sketch was drawn flat, without foreshortening"),
           "female": ("Female", "Use the female faces of the model"),
           "male": ("Male", "Use the male faces of the model"),
           "european": ("European", "Use the faces of European descent"),
           "asian": ("Asian", "Use the faces of Asian descent"),
           "african": ("African", "Use the faces of African descent")}


def _items(words):
    return [(bl.enum_id(w), *(_LABELS.get(w, (w.capitalize(), w.capitalize())))) for w in words]


_BUNDLED_ITEMS = []  # kept referenced: Blender needs the strings to outlive the callback


def _bundled_items(self, context):
    from facesketch.core import session

    _BUNDLED_ITEMS[:] = [(name, name.capitalize(), str(path))
                         for name, path in session.Session.bundled_cs_faces()] \
        or [("NONE", "(none bundled)", "")]
    return _BUNDLED_ITEMS


def _is_cartoon_face(self, obj):
    """Only meshes on FaceSketch's face topology can be picked as the cartoon face."""
    from . import operators

    try:
        return obj is not None and operators.cartoon_face_problem(obj) is None
    except Exception:  # noqa: BLE001 - a poll must never raise
        return False


def _landmark_size_changed(self, context):
    from . import operators

    operators.apply_landmark_size(context.scene)


def _overlay_changed(self, context):
    from . import operators

    operators.apply_overlay(context)


def _live_update_changed(self, context):
    from . import handlers

    if self.live_update:
        handlers.live_request(context.scene)


def _swatch_color(self):
    return tuple(self.stored)


class FaceSketchSwatch(bpy.types.PropertyGroup):
    # shown read-only: a swatch selects a tone (the number button under it), it is not edited
    stored: FloatVectorProperty(size=3, min=0.0, max=1.0, options={'HIDDEN'})
    color: FloatVectorProperty(name="Skin tone", subtype='COLOR_GAMMA', size=3, min=0.0, max=1.0,
                               get=_swatch_color,
                               description="A skin tone of the model: click the number under "
                                           "it to use it")


class FaceSketchSettings(bpy.types.PropertyGroup):
    gender: EnumProperty(name="Gender", items=_items(bl.GENDERS), default="FEMALE")
    ethnicity: EnumProperty(name="Ethnicity", items=_items(bl.ETHNICITIES), default="EUROPEAN")
    skin_tone: IntProperty(name="Skin tone", min=0, max=9, default=0,
                           description="Base skin colour, one of the model's 10 tones "
                                       "(0 light .. 9 dark)")
    method: EnumProperty(name="Method", items=_items(bl.METHODS), default="MESHIK")
    projection: EnumProperty(name="Projection", items=_items(bl.PROJECTIONS), default="FILE")
    mirror: BoolProperty(name="Mirror", default=True,
                         description="Moving a landmark moves its left/right partner")
    live_update: BoolProperty(name="Live update", default=False, update=_live_update_changed,
                              description="Reshape the face while you drag landmarks (after the "
                                          "first Reconstruct); the skin is redone when you stop")
    cartoon_follows: BoolProperty(
        name="Cartoon follows", default=False,
        description="Rebuild the cartoon too when you stop dragging a landmark (takes about 2 s "
                    "each time); off: press Make Cartoon when you are done")
    landmark_size: FloatProperty(name="Marker size", default=0.6, min=0.1, max=3.0,
                                 update=_landmark_size_changed,
                                 description="How big the landmark markers are drawn")
    face_display: EnumProperty(
        name="Face", default="SOLID", update=_overlay_changed,
        items=[("SOLID", "Solid", "Draw the face normally (it covers the sketch)"),
               ("WIRE", "Wire", "Draw the face as a wireframe, to see the sketch through it"),
               ("XRAY", "X-ray", "See-through viewport (X-ray), to compare face and sketch")])
    sketch_in_front: BoolProperty(name="Sketch in front", default=False, update=_overlay_changed,
                                  description="Draw the sketch over the face")
    sketch_opacity: FloatProperty(name="Sketch opacity", default=1.0, min=0.0, max=1.0,
                                  update=_overlay_changed, subtype='FACTOR',
                                  description="How opaque the sketch image is drawn")
    output: EnumProperty(
        name="Output", default="FACE",
        items=[("FACE", "Face", "The face only (FaceSketch Face)"),
               ("HEAD", "Head", "A full head and neck around the face, with eyes, eyebrows, "
                                "eyelashes, teeth, tongue and expression shape keys "
                                "(FaceSketch Head)")],
        description="What Reconstruct builds: the face, or a whole head with expressions")
    iris: EnumProperty(name="Iris", items=bh.iris_items(), default="BROWN",
                       description="The colour of the head's eyes")
    eyebrows: EnumProperty(name="Eyebrows", items=bh.eyebrow_items(), default="001",
                           description="The head's eyebrow style (MakeHuman 001, 006 or 010), "
                                       "coloured from the skin tone")
    cartoon_object: PointerProperty(name="Cartoon face", type=bpy.types.Object,
                                    poll=_is_cartoon_face,
                                    description="The cartoon face to use: a mesh made from "
                                                "FaceSketch's face (Import or New), with a "
                                                "texture")
    cartoon_mode: EnumProperty(name="Mode", items=_items(bl.CARTOON_MODES), default="BLEND")
    cartoon_weight: FloatProperty(name="Weight", min=0.0, max=1.0, default=0.5,
                                  description="0 = the human face .. 1 = the cartoon face")
    cartoon_color: EnumProperty(name="Colour", items=_items(bl.CARTOON_COLORS), default="HSV")
    bundled_cs_face: EnumProperty(name="Bundled cartoon face", items=_bundled_items,
                                  description="A cartoon face that comes with FaceSketch")
    # state
    sketch_object: PointerProperty(name="Sketch", type=bpy.types.Object)
    camera_json: StringProperty(name="Camera", default="",
                                description="The camera saved with the loaded landmarks (JSON)")
    landmark_source: StringProperty(name="Landmark file", default="", subtype='FILE_PATH')
    detection_confidence: FloatProperty(
        name="Detection confidence", default=-1.0, min=-1.0, max=1.0,
        description="Confidence of the last automatic detection (0..1; -1: none yet)")
    skin_swatches: CollectionProperty(type=FaceSketchSwatch)
    initialised: BoolProperty(default=False)


_CLASSES = (FaceSketchSwatch, FaceSketchSettings)


def register():
    for c in _CLASSES:
        bpy.utils.register_class(c)
    bpy.types.Scene.facesketch = PointerProperty(type=FaceSketchSettings)


def unregister():
    del bpy.types.Scene.facesketch
    for c in reversed(_CLASSES):
        bpy.utils.unregister_class(c)
