"""Add-on preferences (model path, texture size, default method) and what they resolve to: the
model bundle folder and the texture size."""

import os
from pathlib import Path

import bpy
from bpy.props import EnumProperty, IntProperty, StringProperty

from facesketch.core import blender_logic as bl
from facesketch.core import options

ADDON_ID = __package__
#: The installed extension's folder (its model bundle is in model/).
EXTENSION_DIR = Path(__file__).resolve().parent


class FaceSketchPreferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_ID

    model_path: StringProperty(
        name="Model", subtype='DIR_PATH', default="",
        description="Folder of another model bundle (bundle.json); // at the start means the "
                    "folder of the .blend file. Empty: the model bundled with the extension")
    texture_size: IntProperty(name="Texture size", min=options.TEXTURE_SIZE.limits[0],
                              max=options.TEXTURE_SIZE.limits[1],
                              default=options.TEXTURE_SIZE.default,
                              description="Width = height of the synthesised texture")
    default_method: EnumProperty(name="Default method", items=options.METHOD.enum_items(),
                                 default=options.METHOD.enum_default(),
                                 description="Method set on a scene's first sketch import")
    cs_face_folders: StringProperty(
        name="Cartoon face folders", default="",
        description="Your own CS-face folders, separated by ';': each holds a face.obj with its "
                    "texture, or one sub-folder per CS-face (like the add-on's data/cartoon). "
                    "They appear with the bundled styles in the Cartoon panel")

    def draw(self, context):
        col = self.layout.column()
        col.prop(self, "model_path")
        try:
            b = bl.check_model_dir(model_dir(context))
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
        col.prop(self, "cs_face_folders")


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


class ModelPathError(ValueError):
    """The model preference cannot be resolved (a ``//`` path in an unsaved .blend)."""


def model_dir(context=None) -> Path:
    """The model bundle folder: the preference (``//`` is the .blend file's folder, as
    everywhere in Blender: bpy.path.abspath), else the bundled one (blender_logic.resolve_model_dir)."""
    p = get(context)
    pref = (p.model_path if p else "").strip()
    if pref.startswith("//"):
        if not bpy.data.filepath:
            raise ModelPathError(f"the model path {pref} is relative to the .blend file, which is "
                                 "not saved yet: save the .blend, or give an absolute path in the "
                                 "add-on preferences")
        pref = os.path.normpath(bpy.path.abspath(pref))
    return bl.resolve_model_dir(pref, EXTENSION_DIR)


def texture_size(context=None) -> int:
    p = get(context)
    return int(p.texture_size) if p else options.TEXTURE_SIZE.default


def register():
    bpy.utils.register_class(FaceSketchPreferences)


def unregister():
    bpy.utils.unregister_class(FaceSketchPreferences)
