"""FaceSketch: a textured 3D face from a single 2D face sketch (Sucontphunt & Neumann).

The runtime library behind the command line, the Blender extension and headless scripts.
``facesketch.core`` is bpy-free; the compiled core is the private module ``facesketch._core``
(numpy arrays in and out, no image or file libraries), and ``facesketch._imageio`` (OpenImageIO,
only in a source build) reads formats other than PNG. See ``facesketch.api`` for the documented
scripting API.
"""

__version__ = "0.4.0"
