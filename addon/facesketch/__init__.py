"""FaceSketch: a textured 3D face from a single 2D face sketch (Sucontphunt & Neumann).

The package's ``core`` subpackage is bpy-free (the logic, usable from the command line and
tests); the Blender user interface modules (properties, preferences, operators, panels,
handlers) import ``bpy`` only when Blender registers the add-on, so ``import facesketch.core``
works anywhere.
"""

bl_info = {
    "name": "FaceSketch",
    "author": "FaceSketch developers",
    "version": (0, 3, 0),
    "blender": (3, 4, 0),
    "location": "3D View > Sidebar > FaceSketch",
    "description": "A textured 3D face (and cartoon faces) from 83 landmarks on a 2D face sketch",
    "doc_url": "",
    "category": "Mesh",
}

_MODULES = ("properties", "preferences", "operators", "panels", "handlers")


def _modules():
    import importlib

    return [importlib.import_module(f"{__name__}.{m}") for m in _MODULES]


def register():
    for m in _modules():
        m.register()


def unregister():
    for m in reversed(_modules()):
        m.unregister()
