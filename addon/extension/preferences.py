"""Add-on preferences: model path, texture size, default method."""

import bpy
from bpy.props import EnumProperty, IntProperty, StringProperty

from facesketch.core import blender_logic as bl
from .properties import _items

ADDON_ID = __package__


class FaceSketchPreferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_ID

    model_path: StringProperty(
        name="Model", subtype='DIR_PATH', default="",
        description="Folder of another model bundle (bundle.json); // at the start means the "
                    "folder of the .blend file. Empty: the model bundled with the extension")
    texture_size: IntProperty(name="Texture size", min=64, max=4096, default=1024,
                              description="Width = height of the synthesised texture")
    default_method: EnumProperty(name="Default method", items=_items(bl.METHODS),
                                 default="MESHIK",
                                 description="Method set on a scene's first sketch import")

    def draw(self, context):
        from . import operators

        col = self.layout.column()
        col.prop(self, "model_path")
        try:
            b = bl.check_model_dir(operators.model_dir(context))
            col.label(text=f"Using {b.root}", icon='CHECKMARK')
        except ValueError as exc:
            for line in _wrap(str(exc)):
                col.label(text=line, icon='ERROR')
        problem = native_problem()
        if problem:
            for line in _wrap(problem):
                col.label(text=line, icon='ERROR')
        col.prop(self, "texture_size")
        col.prop(self, "default_method")


def _wrap(text: str, width: int = 90) -> list[str]:
    import textwrap

    return textwrap.wrap(text, width) or [""]


def native_problem() -> str | None:
    """Why the compiled core cannot load here (wrong Python, missing wheel), or None."""
    from facesketch.core import native

    try:
        native.load()
    except ImportError as exc:
        return str(exc)
    return None


def get(context=None):
    context = context or bpy.context
    addon = context.preferences.addons.get(ADDON_ID)
    return addon.preferences if addon else None


def register():
    bpy.utils.register_class(FaceSketchPreferences)


def unregister():
    bpy.utils.unregister_class(FaceSketchPreferences)
