"""Worked example: the FaceSketch operators from a headless Blender, with explicit arguments.

    blender --background --python blender_batch.py -- SKETCH.png OUT.blend
    # or, with Blender as a Python module (pip install bpy):  python blender_batch.py SKETCH.png OUT.blend

The FaceSketch extension must be installed (Preferences > Get Extensions > Install from Disk, or
``bpy.ops.extensions.package_install_files(filepath="facesketch-extension.zip",
repo="user_default", enable_on_install=True)``); its module is ``bl_ext.user_default.facesketch``.
blender_tests/test_extension_scripting.py runs this script on every Blender of the test matrix.
"""

import sys

import bpy

MODULE = "bl_ext.user_default.facesketch"
args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
sketch, out = args[0], args[1]

if MODULE not in bpy.context.preferences.addons:
    bpy.ops.preferences.addon_enable(module=MODULE)

s = bpy.context.scene.facesketch
s.gender, s.ethnicity, s.skin_tone, s.method = "MALE", "AFRICAN", 6, "MESHIK"
for op, kwargs in ((bpy.ops.facesketch.import_sketch, {"filepath": sketch}),
                   (bpy.ops.facesketch.detect_landmarks, {}),
                   (bpy.ops.facesketch.reconstruct, {})):
    result = op(**kwargs)
    if result != {'FINISHED'}:
        sys.exit(f"{op.idname_py()} returned {result}")
face = bpy.data.objects["FaceSketch Face"]
print(f"{face.name}: {len(face.data.vertices)} vertices")
bpy.ops.wm.save_as_mainfile(filepath=out)
