"""Blender scenario: the extension's whole life on this Blender, from the zip alone.

install (Blender's extension installer, fresh user folders) -> enable -> the bundled model is
found with no preference set -> import_sketch -> detect_landmarks -> reconstruct (textured) ->
import_cs_face + make_cartoon -> live update (a moved empty changes the mesh) -> glTF export of
the selected face only, re-imported -> disable and uninstall (operators gone, files removed).
Nothing may be read from the checkout (fs_addon_util's audit hook).
"""

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import EXAMPLE, MODULE, REPO, REPOSITORY, Checks, install_extension  # noqa: E402

c = Checks(f"extension lifecycle on Blender {bpy.app.version_string}")
tmp, fs = install_extension()
ops = bpy.ops.facesketch
scene = bpy.context.scene
ext_dir = Path(fs.package.__file__).resolve().parent
c.check((ext_dir / "model" / "bundle.json").is_file(), f"no model bundle in {ext_dir}")
c.check(fs.preferences.model_dir().resolve() == (ext_dir / "model").resolve(),
        f"model resolved to {fs.preferences.model_dir()}, not the bundled one")

c.equal(ops.import_sketch(filepath=str(EXAMPLE / "sketch.png")), {'FINISHED'}, "import_sketch")
c.equal(ops.detect_landmarks(), {'FINISHED'}, "detect_landmarks")
coll = bpy.data.collections.get("FaceSketch Landmarks")
c.check(coll is not None and len(coll.objects) == 83, "83 landmark empties after detection")
c.equal(ops.reconstruct(), {'FINISHED'}, "reconstruct")
face = bpy.data.objects.get("FaceSketch Face")
c.check(face is not None and len(face.data.vertices) == 2041, "FaceSketch Face with 2041 vertices")
img = None
if face is not None and face.data.materials:
    nodes = face.data.materials[0].node_tree.nodes
    tex = [n for n in nodes if n.type == 'TEX_IMAGE' and n.image is not None]
    img = tex[0].image if tex else None
c.check(img is not None, "the face has an image texture")
if img is not None:
    px = np.empty(img.size[0] * img.size[1] * img.channels, np.float32)
    img.pixels.foreach_get(px)
    c.check(px.std() > 0.02, "the face texture is not flat")

c.equal(ops.import_cs_face(filepath=str(REPO / "data" / "cartoon" / "toon" / "face.obj")),
        {'FINISHED'}, "import_cs_face")
c.equal(ops.make_cartoon(), {'FINISHED'}, "make_cartoon")
c.check(bpy.data.objects.get("FaceSketch Cartoon") is not None, "FaceSketch Cartoon built")
n_obj = len(bpy.data.objects)
c.equal(ops.new_cs_face(), {'FINISHED'}, "new_cs_face (a sculptable copy of the mean face)")
c.equal(len(bpy.data.objects), n_obj + 1, "new_cs_face adds one object")

# Live update: move one landmark; the handler re-solves (timers do not run in background, so
# the timer's body is called directly, as test_addon_live_update does).
def verts():
    co = np.empty(len(face.data.vertices) * 3, np.float32)
    face.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


scene.facesketch.live_update = True
before = verts()
empties = fs.scene.landmark_empties(scene)
empties[50].location.x += 0.01
bpy.context.view_layer.update()
for _ in range(3):
    fs.handlers.live_step()
moved = np.linalg.norm(verts() - before, axis=1).max()
c.check(moved > 1e-4, f"live update did not change the mesh (max move {moved})")
scene.facesketch.live_update = False

# glTF of the selected face only, re-imported.
out = tmp / "face.glb"
for o in bpy.context.view_layer.objects:
    o.select_set(o == face)
bpy.context.view_layer.objects.active = face
r = bpy.ops.export_scene.gltf(filepath=str(out), use_selection=True, export_format='GLB')
c.equal(r, {'FINISHED'}, "glTF export")
n_before = len(bpy.data.objects)
r = bpy.ops.import_scene.gltf(filepath=str(out))
c.equal(r, {'FINISHED'}, "glTF import")
new = [o for o in bpy.data.objects if o.type == 'MESH'][-1:]
c.equal(len(bpy.data.objects) - n_before, 1, "the glTF holds one object")
if new:
    c.equal(len(new[0].data.vertices) >= 2041, True, "re-imported face vertices")

# Uninstall.
bpy.ops.preferences.addon_disable(module=MODULE)
c.check(not hasattr(bpy.types, "FACESKETCH_OT_reconstruct"), "operators still registered after disable")
r = bpy.ops.extensions.package_uninstall(repo_index=[r.module for r in
                                                     bpy.context.preferences.extensions.repos].index(REPOSITORY),
                                         pkg_id="facesketch")
c.equal(r, {'FINISHED'}, "package_uninstall")
c.check(not ext_dir.exists(), f"{ext_dir} left after uninstall")
c.finish()
