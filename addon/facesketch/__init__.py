"""FaceSketch: a textured 3D face from a single 2D face sketch (Sucontphunt & Neumann).

The package's ``core`` subpackage is bpy-free (the logic, usable from the command line and
tests); the Blender user interface modules import ``bpy`` only when Blender registers them.
"""
