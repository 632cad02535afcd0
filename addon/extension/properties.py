"""Scene settings: ``bpy.context.scene.facesketch`` (INTERFACE.md)."""

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty,
                       FloatVectorProperty, IntProperty, PointerProperty, StringProperty)

from . import faces, handlers
from . import scene as sc
from facesketch.core import options
from facesketch.core import session


_BUNDLED_ITEMS = []  # kept referenced: Blender needs the strings to outlive the callback


def _bundled_items(self, context):
    """The bundled CS-faces and those in the designer's folders (Preferences)."""
    from . import cartoon_styles

    try:
        lib = cartoon_styles.cached_library(context)  # no file read on a redraw
    except Exception:  # noqa: BLE001 - an enum callback must never raise
        lib = [(name, name.capitalize(), path)
               for name, path in session.Session.bundled_cs_faces()]
    _BUNDLED_ITEMS[:] = [(ident, label, str(path)) for ident, label, path in lib] \
        or [("NONE", "(none bundled)", "")]
    return _BUNDLED_ITEMS


def _use_styles_changed(self, context):
    if self.cartoon_use_styles:
        from . import cartoon_styles

        try:  # an update callback cannot report: the console says why a folder is missing
            problems = cartoon_styles.refresh(context.scene, context)
        except Exception as exc:  # noqa: BLE001 - never let an exception escape into Blender
            problems = [f"the cartoon styles could not be listed: {exc}"]
        for p in problems:
            print(f"FaceSketch: {p} (Cartoon > Blend styles)")


def _is_cartoon_face(self, obj):
    """Only meshes on FaceSketch's face topology can be picked as the cartoon face."""
    try:
        return obj is not None and faces.cartoon_face_problem(obj) is None
    except Exception:  # noqa: BLE001 - a poll must never raise
        return False


def _landmark_size_changed(self, context):
    sc.apply_landmark_size(context.scene)


def _overlay_changed(self, context):
    sc.apply_overlay(context)


def _live_update_changed(self, context):
    if self.live_update:
        handlers.live_request(context.scene)


def _enum(option, name, description, extra=(), default=None, **kw):
    """An EnumProperty of a registry option (facesketch.core.options): its choices (``extra``
    first) and its add-on default (or ``default``, an identifier)."""
    return EnumProperty(name=name, items=option.enum_items(extra),
                        default=option.enum_default() if default is None else default,
                        description=description, **kw)


def _number(option, name, description, **kw):
    """An IntProperty (when the option's limits and default are all ints) or a FloatProperty
    of a numeric registry option: its limits and default (``default`` in ``kw`` overrides it)."""
    lo, hi = option.limits
    ints = all(isinstance(x, int) and not isinstance(x, bool) for x in (lo, hi, option.default))
    prop = IntProperty if ints else FloatProperty
    kw.setdefault("default", option.default)
    return prop(name=name, min=lo, max=hi, description=description, **kw)


def _swatch_color(self):
    return tuple(self.stored)


class FaceSketchSwatch(bpy.types.PropertyGroup):
    # shown read-only: a swatch selects a tone (the number button under it), it is not edited
    stored: FloatVectorProperty(size=3, min=0.0, max=1.0, options={'HIDDEN'})
    color: FloatVectorProperty(name="Skin tone", subtype='COLOR_GAMMA', size=3, min=0.0, max=1.0,
                               get=_swatch_color,
                               description="A skin tone of the model: click the number under "
                                           "it to use it")


class FaceSketchCartoonStyle(bpy.types.PropertyGroup):
    """One style of the library (a bundled or a designer's CS-face) and its blend weight."""
    # name: the label shown (PropertyGroup's own name property)
    path: StringProperty(name="CS-face", subtype='FILE_PATH', options={'HIDDEN'})
    weight: _number(options.CARTOON_WEIGHT, "Weight", "How much of this style Make Cartoon "
                    "blends in (the weights of all styles sum to at most 1)", default=0.0,
                    subtype='FACTOR')


class FaceSketchSettings(bpy.types.PropertyGroup):
    gender: _enum(options.GENDER, "Gender", "The model's faces to use: female or male "
                                            "(gender of the sketched person)")
    ethnicity: _enum(options.ETHNICITY, "Ethnicity", "The model's faces to use: the ethnic "
                                                     "group whose faces shape the reconstruction")
    skin_tone: _number(options.SKIN_TONE, "Skin tone",
                       f"Base skin colour, one of the model's {options.SKIN_TONES} tones "
                       f"(0 light .. {options.SKIN_TONES - 1} dark)")
    method: _enum(options.METHOD, "Method",
                  "Surface method: how the 3D face is fitted to the landmarks")
    projection: _enum(options.PROJECTION, "Projection",
                      "Camera model of the sketch: how the drawing projects the 3D face",
                      extra=(options.PROJECTION_FROM_FILE,),
                      default=options.PROJECTION_FROM_FILE.enum_id)
    known_ipd_mm: FloatProperty(
        name="Known size (IPD)", default=0.0, min=0.0, max=options.IPD_MM.limits[1],
        description=f"The face's interpupillary distance in mm if you know it "
                    f"({options.IPD_MM.limits[0]:g}..{options.IPD_MM.limits[1]:g}); it fixes the "
                    f"size, which one drawing cannot show (distance between the pupils). 0: unknown, the "
                    f"model's size prior")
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
        description="How the reconstructed face is drawn over the sketch in the viewport",
        items=[("SOLID", "Solid", "Draw the face normally (it covers the sketch)"),
               ("WIRE", "Wire", "Draw the face as a wireframe, to see the sketch through it"),
               ("XRAY", "X-ray", "See-through viewport (X-ray), to compare face and sketch")])
    sketch_in_front: BoolProperty(name="Sketch in front", default=False, update=_overlay_changed,
                                  description="Draw the sketch over the face")
    sketch_opacity: FloatProperty(name="Sketch opacity", default=1.0, min=0.0, max=1.0,
                                  update=_overlay_changed, subtype='FACTOR',
                                  description="How opaque the sketch image is drawn")
    output: _enum(options.OUTPUT, "Output",
                  "What Reconstruct builds: the face, or a whole head with expressions")
    iris: _enum(options.IRIS, "Iris", "The colour of the head's eyes")
    eyebrows: _enum(options.EYEBROWS, "Eyebrows", "The head's eyebrow style (MakeHuman 001, 006 "
                                                  "or 010), coloured from the skin tone")
    cartoon_object: PointerProperty(name="Cartoon face", type=bpy.types.Object,
                                    poll=_is_cartoon_face,
                                    description="The cartoon face to use: a mesh made from "
                                                "FaceSketch's face (Import or New), with a "
                                                "texture")
    cartoon_mode: _enum(options.CARTOON_MODE, "Mode", "Cartoon surface: how the cartoon face is "
                                                      "made from the human face and the "
                                                      "cartoon face(s)")
    cartoon_weight: _number(options.CARTOON_WEIGHT, "Weight",
                            "The cartoon's share: 0 = the human face's shape with the cartoon "
                            "face's colour (its texture stays the base) .. 1 = the cartoon face")
    cartoon_color: _enum(options.CARTOON_COLOR, "Colour",
                         "Cartoon texture colour space: in which colours the sketched face's "
                         "detail is carried onto the cartoon face's texture")
    bundled_cs_face: EnumProperty(name="Bundled cartoon face", items=_bundled_items,
                                  description="A cartoon face that comes with FaceSketch, or "
                                              "one from your folders (Preferences)")
    cartoon_as_shape_key: BoolProperty(
        name="As slider", default=False,
        description="Make Cartoon builds FaceSketch Cartoon on the human face with a shape key "
                    "'Cartoon' whose value (0..1) is the blend weight, the texture following: "
                    "keyframe it to animate; glTF export carries it as a morph target")
    cartoon_use_styles: BoolProperty(
        name="Blend styles", default=False, update=_use_styles_changed,
        description="Blend several cartoon styles, one weight each (summing to at most 1), "
                    "instead of the one Cartoon face")
    cartoon_styles: CollectionProperty(type=FaceSketchCartoonStyle)
    cartoon_styles_index: IntProperty(default=0, options={'HIDDEN'})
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


_CLASSES = (FaceSketchSwatch, FaceSketchCartoonStyle, FaceSketchSettings)


def register():
    for c in _CLASSES:
        bpy.utils.register_class(c)
    bpy.types.Scene.facesketch = PointerProperty(type=FaceSketchSettings)


def unregister():
    del bpy.types.Scene.facesketch
    for c in reversed(_CLASSES):
        bpy.utils.unregister_class(c)
