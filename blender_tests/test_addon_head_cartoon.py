"""Blender scenario: Make Cartoon with Output: Head (issue 13) builds a cartoon head.

With Output: Head, make_cartoon builds FaceSketch Cartoon (the cartoon face, hidden under the
head) and FaceSketch Cartoon Head: the cartoon face stitched into the hm08 head (its face region
equals the cartoon face), with its five parts as children (FaceSketch Cartoon Eyes, ...) and the
57 expression keys; its texture has the cartoon's colour across the whole head (the skin away
from the face within 0.08 of the texture's mean face colour, as the CLI's --output head
--cartoon makes it); FaceSketch Head is left as it is; Export writes both heads with their
parts, not the hidden faces. With Output: Face, no cartoon head.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import (REPO, Checks, counts, install_addon, reconstruct_example,  # noqa: E402
                           captured)

c = Checks("addon head cartoon")
tmp, fs = install_addon()
core = fs.core
scene = bpy.context.scene
s = scene.facesketch
CARTOON_PARTS = ("FaceSketch Cartoon Eyes", "FaceSketch Cartoon Eyebrows",
                 "FaceSketch Cartoon Eyelashes", "FaceSketch Cartoon Teeth",
                 "FaceSketch Cartoon Tongue")
reconstruct_example(c)
c.equal(bpy.ops.facesketch.import_cs_face(
    filepath=str(REPO / "data" / "cartoon" / "goblin" / "face.obj")), {'FINISHED'},
    "import_cs_face")
s.cartoon_mode, s.cartoon_color, s.cartoon_weight = "BLEND", "HSV", 0.8
c.equal(bpy.ops.facesketch.make_cartoon(), {'FINISHED'}, "make_cartoon (Output: Face)")
c.check(bpy.data.objects.get("FaceSketch Cartoon Head") is None,
        "Output: Face made a cartoon head")

s.output = 'HEAD'
c.equal(bpy.ops.facesketch.reconstruct(), {'FINISHED'}, "reconstruct (Output: Head)")
head = bpy.data.objects["FaceSketch Head"]
head_co = fs.blender_data.mesh_vertices_mm(head.data)
c.equal(bpy.ops.facesketch.make_cartoon(), {'FINISHED'}, "make_cartoon (Output: Head)")
toon = bpy.data.objects["FaceSketch Cartoon"]
th = bpy.data.objects.get("FaceSketch Cartoon Head")
if not c.check(th is not None and th.type == 'MESH', "no FaceSketch Cartoon Head"):
    c.finish()
rec = core.session.get().reconstructor(fs.preferences.model_dir())
hm = core.head.head_model(rec)
tv = fs.blender_data.mesh_vertices_mm(th.data)
c.equal(len(tv), hm.n_head, "cartoon head vertices")
face_mm = fs.blender_data.mesh_vertices_mm(toon.data)
c.check(np.abs(tv[hm.face_index] - face_mm).max() < 0.01,
        "the cartoon head's face region is not the cartoon face")
c.check(np.allclose(np.array(th.matrix_world), np.array(toon.matrix_world)),
        "the cartoon head is not placed like the cartoon")
c.check(toon.hide_render and not toon.visible_get(), "the cartoon face is not hidden under it")
c.check(np.abs(fs.blender_data.mesh_vertices_mm(head.data) - head_co).max() == 0,
        "make_cartoon changed FaceSketch Head")
keys = th.data.shape_keys
c.equal(len(keys.key_blocks) if keys else 0, 58, "cartoon head shape keys")
for name in CARTOON_PARTS:
    p = bpy.data.objects.get(name)
    if c.check(p is not None and p.parent == th, f"{name} is not a child of the cartoon head"):
        pk = p.data.shape_keys
        c.equal(len(pk.key_blocks) if pk else 0, 58, f"{name} shape keys")
        c.check(p.data.materials[0] != bpy.data.objects[name.replace("Cartoon ", "")]
                .data.materials[0], f"{name} shares the human part's material")
# the cartoon's colour across the head: the skin away from the face near the face's mean
img = fs.blender_data.image_to_array(fs.blender_data.material_image(th))
tx = core.head.head_texturer(rec, img.shape[0])
skin = img[tx.valid & ~np.asarray(tx.face_raster.inside)].mean(0)
cart_img = fs.blender_data.image_to_array(fs.blender_data.material_image(toon))
guide = np.asarray(rec.fs.resample_texture(np.ascontiguousarray(cart_img, np.float32), rec.uv,
                                           tx._tri32, tx.face_raster, 0.0))
face_mean = guide[tx.band].mean(0)
human = fs.blender_data.image_to_array(fs.blender_data.material_image(head))
human_skin = human[tx.valid & ~np.asarray(tx.face_raster.inside)].mean(0)
print(f"cartoon head skin {np.round(skin, 3)}, cartoon face mean {np.round(face_mean, 3)}, "
      f"human head skin {np.round(human_skin, 3)}")
c.check(np.abs(skin - face_mean).max() < 0.08, "the cartoon head's skin is not the cartoon's colour")
c.check(np.abs(skin - human_skin).max() > 0.03, "the cartoon head's skin is the human's")
# Export (Output: Head): the head and the cartoon head with their parts, not the hidden faces
glb = tmp / "heads.glb"
c.equal(bpy.ops.facesketch.export_face(filepath=str(glb), format='GLTF'), {'FINISHED'},
        "export_face glTF")
if c.check(glb.is_file(), "no glb written"):
    import json
    import struct

    raw = glb.read_bytes()
    doc = json.loads(raw[20:20 + struct.unpack_from("<I", raw, 12)[0]])
    nodes = sorted(nd.get("name") for nd in doc.get("nodes", []))
    print(f"glTF nodes: {nodes}")
    c.check("FaceSketch Cartoon Head" in nodes and all(p in nodes for p in CARTOON_PARTS)
            and "FaceSketch Head" in nodes, f"glTF nodes {nodes}")
    c.check("FaceSketch Cartoon" not in nodes and "FaceSketch Face" not in nodes,
            f"the hidden faces were exported: {nodes}")
# again: replaced in place, nothing leaks
before = counts() + (len(bpy.data.shape_keys),)
c.equal(bpy.ops.facesketch.make_cartoon(), {'FINISHED'}, "make_cartoon again")
c.equal(counts() + (len(bpy.data.shape_keys),), before, "datablocks after make_cartoon again")


def reported(call):
    """call()'s result and its printed reports, as one text."""
    r, lines = captured(call)
    return r, "\n".join(lines)


def glb_nodes(path):
    import json
    import struct

    raw = path.read_bytes()
    doc = json.loads(raw[20:20 + struct.unpack_from("<I", raw, 12)[0]])
    return sorted(nd.get("name") for nd in doc.get("nodes", []))


# a glTF path without .glb/.gltf: the exporter writes <path>.glb, and the report names it
r, text = reported(lambda: bpy.ops.facesketch.export_face(filepath=str(tmp / "noext"),
                                                         format='GLTF'))
c.equal(r, {'FINISHED'}, "export_face glTF to a path without extension")
c.check((tmp / "noext.glb").is_file(), "no noext.glb written")
c.check(f"exported to {tmp / 'noext.glb'}" in text,
        f"the export report does not name the file written: {text.strip()[-200:]!r}")
# Output: Face hides the cartoon head and its parts too (and says so); Make Cartoon shows the
# cartoon it built, and Export writes it, not the stale cartoon head
HEADS = ("FaceSketch Head", "FaceSketch Cartoon Head") + CARTOON_PARTS
s.output = 'FACE'
r, text = reported(bpy.ops.facesketch.reconstruct)
c.equal(r, {'FINISHED'}, "reconstruct (Output: Face after Output: Head)")
for name in HEADS:
    o = bpy.data.objects[name]
    c.check(o.hide_render and not o.visible_get(), f"Output: Face left {name} visible")
c.check("FaceSketch Cartoon Head" in text, f"the report does not name the cartoon head: {text!r}")
c.equal(bpy.ops.facesketch.make_cartoon(), {'FINISHED'}, "make_cartoon (Output: Face again)")
toon = bpy.data.objects["FaceSketch Cartoon"]
c.check(toon.visible_get() and not toon.hide_render,
        "Make Cartoon (Output: Face) left FaceSketch Cartoon hidden")
for name in HEADS:
    o = bpy.data.objects[name]
    c.check(o.hide_render and not o.visible_get(), f"Make Cartoon (Output: Face) shows {name}")
glb = tmp / "faces.glb"
c.equal(bpy.ops.facesketch.export_face(filepath=str(glb), format='GLTF'), {'FINISHED'},
        "export_face glTF (Output: Face)")
nodes = glb_nodes(glb)
c.check("FaceSketch Cartoon" in nodes and "FaceSketch Cartoon Head" not in nodes,
        f"Output: Face export nodes {nodes}")
# Output: Head + As slider: no cartoon head (a warning), the stale one removed, the slider
# cartoon shown and exported
s.output = 'HEAD'
s.cartoon_as_shape_key = True
r, text = reported(bpy.ops.facesketch.make_cartoon)
c.equal(r, {'FINISHED'}, "make_cartoon (Output: Head, As slider)")
c.check("Warning" in text and "not built in slider mode" in text,
        f"no slider-mode warning: {text!r}")
c.check(all(bpy.data.objects.get(n) is None for n in ("FaceSketch Cartoon Head",) + CARTOON_PARTS),
        "the stale cartoon head is still there")
toon = bpy.data.objects["FaceSketch Cartoon"]
c.check(toon.visible_get() and not toon.hide_render, "the slider cartoon is hidden")
c.check(toon.data.shape_keys is not None and "Cartoon" in toon.data.shape_keys.key_blocks,
        "the slider cartoon has no Cartoon key")
glb = tmp / "slider.glb"
c.equal(bpy.ops.facesketch.export_face(filepath=str(glb), format='GLTF'), {'FINISHED'},
        "export_face glTF (Output: Head, As slider)")
nodes = glb_nodes(glb)
c.check("FaceSketch Cartoon" in nodes and "FaceSketch Cartoon Head" not in nodes,
        f"slider export nodes {nodes}")
c.finish()
