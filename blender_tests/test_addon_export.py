"""Blender scenario: Export writes the face and its cartoon only (issue 12, trip 6).

After the workflow (83 landmark empties, the sketch, a CS-face, the face, the cartoon), the
glTF button (facesketch.export_face) writes 2 nodes, the face and the cartoon, each with no
scale or rotation (life size: 1 unit = 1 m, ~0.15 m wide), and leaves the scene as it was
(matrices, selection). FBX and OBJ write files too.
"""

import json
import struct
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import REPO, Checks, install_addon, reconstruct_example  # noqa: E402

c = Checks("addon export")
tmp, facesketch = install_addon()
scene = bpy.context.scene
c.check(not bpy.ops.facesketch.export_face.poll(), "export_face not greyed out with no face")
reconstruct_example(c)
c.equal(bpy.ops.facesketch.import_cs_face(filepath=str(REPO / "data" / "cartoon" / "toon" / "face.obj")),
        {'FINISHED'}, "import_cs_face")
c.equal(bpy.ops.facesketch.make_cartoon(), {'FINISHED'}, "make_cartoon")
face = bpy.data.objects["FaceSketch Face"]
toon = bpy.data.objects["FaceSketch Cartoon"]
sk = bpy.data.objects["FaceSketch Sketch"]
before = {o.name: [list(r) for r in o.matrix_world] for o in (face, toon)}
print(f"face world scale in the scene: {tuple(round(v, 3) for v in face.matrix_world.to_scale())}")
bpy.ops.object.select_all(action='DESELECT')
sk.select_set(True)

glb = tmp / "face.glb"
c.equal(bpy.ops.facesketch.export_face(filepath=str(glb), format='GLTF'), {'FINISHED'}, "export glTF")


def glb_json(path):
    data = path.read_bytes()
    n = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20:20 + n])


if c.check(glb.is_file(), "no .glb written"):
    doc = glb_json(glb)
    nodes = doc.get("nodes", [])
    print(f"glTF: {len(nodes)} nodes, {glb.stat().st_size // 1024} KB: {[n.get('name') for n in nodes]}")
    c.equal(sorted(n.get("name") for n in nodes), ["FaceSketch Cartoon", "FaceSketch Face"],
            "exported nodes")
    for n in nodes:
        c.check(np.allclose(n.get("scale", [1, 1, 1]), 1.0, atol=1e-5),
                f"{n.get('name')}: scale {n.get('scale')}")
        c.check(np.allclose(n.get("rotation", [0, 0, 0, 1]), [0, 0, 0, 1], atol=1e-5),
                f"{n.get('name')}: rotation {n.get('rotation')}")
    for m in doc.get("meshes", []):
        acc = doc["accessors"][m["primitives"][0]["attributes"]["POSITION"]]
        width = acc["max"][0] - acc["min"][0]
        c.check(0.10 < width < 0.25, f"{m.get('name')}: {width:.3f} m wide, not life size")
    c.check(glb.stat().st_size < 700_000, f"{glb.stat().st_size} bytes: more than the two faces?")
after = {o.name: [list(r) for r in o.matrix_world] for o in (face, toon)}
c.check(all(np.allclose(before[k], after[k]) for k in before), "export moved the objects")
c.check(sk.select_get() and not face.select_get(), "export changed the selection")

for fmt, ext in (("FBX", ".fbx"), ("OBJ", ".obj")):
    out = tmp / f"face{ext}"
    try:
        r = bpy.ops.facesketch.export_face(filepath=str(out), format=fmt)
    except RuntimeError as exc:
        r = str(exc)
    c.equal(r, {'FINISHED'}, f"export {fmt}")
    c.check(out.is_file() and out.stat().st_size > 10000, f"{fmt}: no file")
obj = (tmp / "face.obj").read_text(errors="replace") if (tmp / "face.obj").is_file() else ""
c.equal(obj.count("\no "), 2, "OBJ objects")
c.finish()
