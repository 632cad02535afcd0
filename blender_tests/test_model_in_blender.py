"""Blender scenario: Blender's embedded Python loads the bpy-free layer, the native module and the
built model, and builds the mean face as a mesh with UVs through foreach_set.

Run: blender --background --factory-startup --python-exit-code 1 --python <this file>
(with PYTHONPATH=<repo>/addon, FACESKETCH_NATIVE_DIR=<build>/python, FACESKETCH_MODEL=<model>).
"""

import sys

import bpy
import numpy as np

from facesketch.core import native
from facesketch.core.paths import model_dir

fs = native.load()
model = fs.load_statistical_model(str(model_dir() / "model.fsm"))
v = np.asarray(model.mean_vertices)
f = np.asarray(model.triangles)
uv = np.asarray(model.uv)

# Model frame (+Y up, facing +Z) to Blender (Z up, facing -Y): (x, y, z) -> (x, -z, y).
verts = np.column_stack([v[:, 0], -v[:, 2], v[:, 1]]) / 1000.0
mesh = bpy.data.meshes.new("FaceSketch Mean")
mesh.vertices.add(len(verts))
mesh.vertices.foreach_set("co", verts.astype(np.float32).ravel())
mesh.loops.add(f.size)
mesh.loops.foreach_set("vertex_index", f.astype(np.int32).ravel())
mesh.polygons.add(len(f))
mesh.polygons.foreach_set("loop_start", (np.arange(len(f)) * 3).astype(np.int32))
mesh.polygons.foreach_set("loop_total", np.full(len(f), 3, np.int32))
layer = mesh.uv_layers.new(name="UVMap")
layer.data.foreach_set("uv", uv[f.ravel()].astype(np.float32).ravel())
mesh.update(calc_edges=True)
ok = mesh.validate(verbose=True) is False  # validate() returns True when it had to fix things
obj = bpy.data.objects.new("FaceSketch Mean", mesh)
bpy.context.scene.collection.objects.link(obj)

errors = []
if len(mesh.vertices) != model.num_vertices:
    errors.append(f"vertex count {len(mesh.vertices)} != {model.num_vertices}")
if len(mesh.polygons) != model.num_triangles:
    errors.append(f"triangle count {len(mesh.polygons)} != {model.num_triangles}")
if not ok:
    errors.append("mesh.validate() had to repair the mesh")
back = np.empty(len(verts) * 3, np.float32)
mesh.vertices.foreach_get("co", back)
if np.abs(back.reshape(-1, 3) - verts).max() > 1e-6:
    errors.append("vertex positions did not round-trip")
dims = obj.dimensions
if not (0.10 < dims.x < 0.2 and 0.15 < dims.z < 0.25):
    errors.append(f"unexpected face size in metres: {tuple(dims)}")
if errors:
    print("FAIL: " + "; ".join(errors))
    sys.exit(1)
print(f"ok: {len(mesh.vertices)} vertices, {len(mesh.polygons)} triangles, size {tuple(round(d, 3) for d in dims)} m")
