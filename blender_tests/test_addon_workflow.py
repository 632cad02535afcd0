"""Blender scenario: the whole add-on workflow from the installed zip, on the bundled example.

package-addon -> addon_install/enable -> import_sketch, place_landmarks, load_landmarks (83
empties, names, regions) -> reconstruct (2041 vertices, UVs, smooth, packed texture) ->
import_cs_face (toon) -> make_cartoon -> save .blend, reopen, check -> glTF export and re-import
-> save_landmarks round trip (0.01 px).
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import EXAMPLE, REPO, Checks, install_addon, reconstruct_example  # noqa: E402

c = Checks("addon workflow")
tmp, facesketch = install_addon()
scene = bpy.context.scene
reconstruct_example(c)
c.equal(bpy.ops.facesketch.import_cs_face(filepath=str(REPO / "data" / "cartoon" / "toon" / "face.obj")),
        {'FINISHED'}, "import_cs_face")
c.check(scene.facesketch.cartoon_object is not None, "import_cs_face did not set cartoon_object")
scene.facesketch.cartoon_mode, scene.facesketch.cartoon_weight = "BLEND", 0.6
scene.facesketch.cartoon_color = "HSV"
c.equal(bpy.ops.facesketch.make_cartoon(), {'FINISHED'}, "make_cartoon")

lm_doc = json.loads((REPO / "data" / "landmarks83.json").read_text())["landmarks"]


def check_scene(where):
    coll = bpy.data.collections.get("FaceSketch Landmarks")
    if not c.check(coll is not None, f"{where}: collection 'FaceSketch Landmarks' missing"):
        return
    empties = sorted([o for o in coll.objects if o.type == 'EMPTY'], key=lambda o: o["fs_index"])
    c.equal(len(empties), 83, f"{where}: landmark empties")
    if len(empties) == 83:
        # named by position (mouth.outer.upper.L.2); landmarks83.json's id kept in fs_name
        c.equal([o.name for o in empties], list(facesketch.core.blender_logic.LANDMARK_NAMES),
                f"{where}: empty names")
        c.equal([o["fs_name"] for o in empties], [e["name"] for e in lm_doc],
                f"{where}: empty fs_name")
        c.equal([o["fs_region"] for o in empties], [e["region"] for e in lm_doc],
                f"{where}: empty regions")
    for name in ("FaceSketch Face", "FaceSketch Cartoon"):
        obj = bpy.data.objects.get(name)
        if not c.check(obj is not None and obj.type == 'MESH', f"{where}: {name} missing"):
            continue
        me = obj.data
        c.equal(len(me.vertices), 2041, f"{where}: {name} vertices")
        c.equal(len(me.polygons), 3940, f"{where}: {name} triangles")
        c.check(len(me.uv_layers) == 1, f"{where}: {name} has no UVs")
        smooth = np.zeros(len(me.polygons), bool)
        me.polygons.foreach_get("use_smooth", smooth)
        c.check(smooth.all(), f"{where}: {name} is not smooth shaded")
        mat = me.materials[0] if me.materials else None
        ok = mat is not None and mat.use_nodes
        bsdf = next((n for n in mat.node_tree.nodes if n.type == 'BSDF_PRINCIPLED'), None) if ok else None
        c.check(bsdf is not None, f"{where}: {name} has no Principled BSDF")
        if bsdf is not None:
            link = bsdf.inputs["Base Color"].links
            src = link[0].from_node if link else None
            c.check(src is not None and src.type == 'TEX_IMAGE' and src.image is not None,
                    f"{where}: {name} base colour is not an image texture")
            if src is not None and src.image is not None:
                im = src.image
                c.check(im.packed_file is not None, f"{where}: {name} texture not packed")
                c.check(tuple(im.size) == (256, 256), f"{where}: {name} texture size {tuple(im.size)}")
                px = np.empty(im.size[0] * im.size[1] * im.channels, np.float32)
                im.pixels.foreach_get(px)
                c.check(px.std() > 0.02, f"{where}: {name} texture is flat")
    sk = bpy.data.objects.get("FaceSketch Sketch")
    c.check(sk is not None and sk.data is not None and sk.data.packed_file is not None,
            f"{where}: sketch image missing or not packed")


check_scene("after the workflow")
# The face lies over the sketch: its landmark vertices project onto the empties (front view).
face = bpy.data.objects["FaceSketch Face"]
rec = facesketch.core.session.get().reconstructor(facesketch.preferences.model_dir())
lmv = rec.landmark_vertices
mw = np.array(face.matrix_world)
co = np.empty(len(face.data.vertices) * 3, np.float32)
face.data.vertices.foreach_get("co", co)
world = co.reshape(-1, 3)[lmv] @ mw[:3, :3].T + mw[:3, 3]
emp = np.array([o.matrix_world.translation[:] for o in
                sorted(bpy.data.collections["FaceSketch Landmarks"].objects, key=lambda o: o["fs_index"])])
err = np.linalg.norm((world - emp)[:, [0, 2]], axis=1)
px = 0.3 / 1024
print(f"landmark fit in the front view: median {np.median(err) / px:.1f} px, max {err.max() / px:.1f} px")
c.check(np.median(err) < 15 * px, f"face landmarks are {np.median(err) / px:.1f} px from the empties")
c.check(face.dimensions.z > 0.1, f"face too small: {tuple(face.dimensions)}")
cart = bpy.data.objects["FaceSketch Cartoon"]
c.check(cart.matrix_world.translation.x - face.matrix_world.translation.x > 0.1,
        "the cartoon is not beside the face")

# save_landmarks round trip
out = tmp / "saved_landmarks.json"
c.equal(bpy.ops.facesketch.save_landmarks(filepath=str(out)), {'FINISHED'}, "save_landmarks")
a = json.loads((EXAMPLE / "sketch_landmarks.json").read_text())
b = json.loads(out.read_text())
pa, pb = np.array(a["points"], float), np.array(b["points"], float)
d = np.abs(pa - pb).max()
print(f"save_landmarks round trip: max {d:.5f} px")
c.check(d <= 0.01, f"save_landmarks round trip differs by {d} px")
c.equal(b["image"]["width"], 1024, "saved width")
c.equal(b.get("camera"), a.get("camera"), "saved camera")
c.check(Path(out.parent / b["image"]["path"]).resolve() == (EXAMPLE / "sketch.png").resolve(),
        f"saved image path {b['image'].get('path')}")

# save, reopen
blend = tmp / "workflow.blend"
bpy.ops.wm.save_as_mainfile(filepath=str(blend))
bpy.ops.wm.open_mainfile(filepath=str(blend))
check_scene("after reopening the .blend")
c.check(bpy.context.scene.facesketch.cartoon_object is not None, "cartoon_object lost on reopen")

# glTF export and re-import
glb = tmp / "face.glb"
bpy.ops.object.select_all(action='DESELECT')
bpy.data.objects["FaceSketch Face"].select_set(True)
r = bpy.ops.export_scene.gltf(filepath=str(glb), export_format='GLB', use_selection=True)
c.equal(r, {'FINISHED'}, "glTF export")
c.check(glb.is_file() and glb.stat().st_size > 50000, "glTF file missing or too small")
bpy.ops.wm.read_homefile(use_empty=True)
# Debian's Blender 3.4.1 glTF importer uses np.bool, which the system numpy (1.24+) removed:
# a Blender/Debian incompatibility, not FaceSketch's. Shim it for the importer only.
if not hasattr(np, "bool"):
    np.bool = bool
r = bpy.ops.import_scene.gltf(filepath=str(glb))
c.equal(r, {'FINISHED'}, "glTF import")
meshes = [o for o in bpy.data.objects if o.type == 'MESH']
c.equal(len(meshes), 1, "imported meshes")
if meshes:
    me = meshes[0].data
    c.equal(len(me.polygons), 3940, "glTF triangles")
    c.check(len(me.vertices) >= 2041, f"glTF vertices {len(me.vertices)}")
    c.check(len(me.uv_layers) >= 1, "glTF UVs")
    im = [n.image for m in me.materials if m and m.use_nodes for n in m.node_tree.nodes
          if n.type == 'TEX_IMAGE' and n.image is not None]
    c.check(bool(im), "glTF material has no image texture")
    c.check(0.1 < meshes[0].dimensions.z < 0.4, f"glTF face size {tuple(meshes[0].dimensions)}")
c.finish()
