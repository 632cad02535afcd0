"""Scene settings: ``bpy.context.scene.facesketch`` (INTERFACE.md)."""

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty,
                       FloatVectorProperty, IntProperty, PointerProperty, StringProperty)

from facesketch.core import blender_logic as bl

_LABELS = {"meshik": ("MeshIK", "The paper's method: MeshIK over the deformation-gradient PCA"),
           "rbf": ("RBF", "Baseline: RBF deformation of the mean face"),
           "linear": ("Linear", "Baseline: linear vertex-PCA fit"),
           "mean": ("Mean face", "Baseline: the aligned mean face"),
           "surface-only": ("Surface only", "The CS-face alone, morphed to the landmarks"),
           "blend": ("Blend", "Eq. 5: human and CS-face surfaces blended by the weight"),
           "rgb": ("RGB", "Transfer the human detail on R, G and B"),
           "hsv": ("HSV", "Transfer only saturation and value: keeps the CS-face's hue"),
           "file": ("From file", "The landmark file's camera (perspective without one)"),
           "perspective": ("Perspective", "Perspective camera"),
           "parallel": ("Parallel", "Orthographic camera")}


def _items(words):
    return [(bl.enum_id(w), *(_LABELS.get(w, (w.capitalize(), w.capitalize())))) for w in words]


_BUNDLED_ITEMS = []  # kept referenced: Blender needs the strings to outlive the callback


def _bundled_items(self, context):
    from facesketch.core import session

    _BUNDLED_ITEMS[:] = [(name, name.capitalize(), str(path))
                         for name, path in session.Session.bundled_cs_faces()] \
        or [("NONE", "(none bundled)", "")]
    return _BUNDLED_ITEMS


def _is_mesh(self, obj):
    return obj is not None and obj.type == 'MESH'


def _live_update_changed(self, context):
    from . import handlers

    if self.live_update:
        handlers.live_request(context.scene)


class FaceSketchSwatch(bpy.types.PropertyGroup):
    color: FloatVectorProperty(name="Colour", subtype='COLOR_GAMMA', size=3, min=0.0, max=1.0)


class FaceSketchSettings(bpy.types.PropertyGroup):
    gender: EnumProperty(name="Gender", items=_items(bl.GENDERS), default="FEMALE")
    ethnicity: EnumProperty(name="Ethnicity", items=_items(bl.ETHNICITIES), default="EUROPEAN")
    skin_tone: IntProperty(name="Skin tone", min=0, max=9, default=0,
                           description="Skin-tone base of the model's GMM (0 light .. 9 dark)")
    method: EnumProperty(name="Method", items=_items(bl.METHODS), default="MESHIK")
    projection: EnumProperty(name="Projection", items=_items(bl.PROJECTIONS), default="FILE")
    mirror: BoolProperty(name="Mirror", default=True,
                         description="Moving a landmark moves its left/right partner")
    live_update: BoolProperty(name="Live update", default=False, update=_live_update_changed,
                              description="Re-solve the face while landmarks are moved")
    cartoon_object: PointerProperty(name="CS-face", type=bpy.types.Object, poll=_is_mesh,
                                    description="A mesh on the template topology with a texture")
    cartoon_mode: EnumProperty(name="Mode", items=_items(bl.CARTOON_MODES), default="BLEND")
    cartoon_weight: FloatProperty(name="Weight", min=0.0, max=1.0, default=0.5,
                                  description="0 = human .. 1 = cartoon")
    cartoon_color: EnumProperty(name="Colour", items=_items(bl.CARTOON_COLORS), default="HSV")
    bundled_cs_face: EnumProperty(name="Bundled CS-face", items=_bundled_items)
    # state
    sketch_object: PointerProperty(name="Sketch", type=bpy.types.Object)
    camera_json: StringProperty(name="Camera", default="",
                                description="The loaded landmark file's camera (JSON)")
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
