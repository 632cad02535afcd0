"""Add-on preferences: model path, texture size, default method."""

import bpy
from bpy.props import EnumProperty, IntProperty, StringProperty

from .core import blender_logic as bl
from .properties import _items

ADDON_ID = __package__


class FaceSketchPreferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_ID

    model_path: StringProperty(
        name="Model", subtype='DIR_PATH', default="",
        description="Folder of the built model (model.fsm). Empty: $FACESKETCH_MODEL, else the "
                    "model of the checkout the add-on was packaged from")
    texture_size: IntProperty(name="Texture size", min=64, max=4096, default=1024,
                              description="Width = height of the synthesised texture")
    default_method: EnumProperty(name="Default method", items=_items(bl.METHODS),
                                 default="MESHIK",
                                 description="Method set on a scene's first sketch import")

    def draw(self, context):
        from . import operators

        col = self.layout.column()
        col.prop(self, "model_path")
        d = operators.model_dir(context)
        try:
            f = bl.check_model_dir(d)
            col.label(text=f"Using {f}", icon='CHECKMARK')
        except FileNotFoundError:
            col.label(text=f"No model at {d}: {bl.MODEL_BUILD_HINT}", icon='ERROR')
        col.prop(self, "texture_size")
        col.prop(self, "default_method")


def get(context=None):
    context = context or bpy.context
    addon = context.preferences.addons.get(ADDON_ID)
    return addon.preferences if addon else None


def register():
    bpy.utils.register_class(FaceSketchPreferences)


def unregister():
    bpy.utils.unregister_class(FaceSketchPreferences)
