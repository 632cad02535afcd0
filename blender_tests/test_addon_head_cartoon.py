"""Blender scenario: Make Cartoon with Output: Head (issue 13) builds a cartoon head.

With Output: Head, make_cartoon builds FaceSketch Cartoon (the cartoon face, hidden under the
head) and FaceSketch Cartoon Head: the cartoon face stitched into the hm08 head (its face region
equals the cartoon face), with its five parts as children (FaceSketch Cartoon Eyes, ...) and the
57 expression keys; its texture has the cartoon's colour across the whole head (the skin away
from the face within 0.08 of the texture's mean face colour, as the CLI's --output head
--cartoon makes it); FaceSketch Head is left as it is; Export writes both heads with their
parts, not the hidden faces. With Cartoon follows, a drag's end re-solves the cartoon and the
cartoon head (and its parts and keys) follows. With Output: Face, no cartoon head. With
As slider, the cartoon head is the human head with the slider's keys, driven by the slider
cartoon's Cartoon key: at 0.25/0.5/0.75 it (and its parts) is within 0.3 mm of the head of
the true blend, jawOpen still adds on top, and glTF has its Cartoon morph target.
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

# Cartoon follows: a drag's end re-solves the cartoon and the cartoon head follows it (its face
# region is the new cartoon face, its parts and every expression key move with it)
sess = core.session.get()
handlers = fs.handlers
s.live_update = True
s.cartoon_follows = True
th = bpy.data.objects["FaceSketch Cartoon Head"]
toon = bpy.data.objects["FaceSketch Cartoon"]
eyes = bpy.data.objects["FaceSketch Cartoon Eyes"]


def flat_co(obj, key=None):
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    (obj.data.shape_keys.key_blocks[key].data if key else obj.data.vertices).foreach_get("co", co)
    return co


th0, e0, jaw0 = flat_co(th), flat_co(eyes), flat_co(th, "jawOpen")
empties = fs.scene.landmark_empties(scene)
i = [o["fs_name"] for o in empties].index("mouth_0")
empties[i].location.x += 0.012
bpy.context.view_layer.update()
if not sess.throttle.pending:
    handlers.landmarks_changed(scene)
sess.throttle.last_run = -1e9
handlers.live_step()                      # the drag's re-solve
sess.throttle.last_change = -1e9          # the drag ended: the cartoon follows
handlers.live_step()
import importlib  # noqa: E402

importlib.import_module(f"{fs.package.__name__}.texture_job").finish_now(bpy.context)
th1, e1, jaw1 = flat_co(th), flat_co(eyes), flat_co(th, "jawOpen")
tv = fs.blender_data.mesh_vertices_mm(th.data)
face_mm = fs.blender_data.mesh_vertices_mm(toon.data)
moved = np.abs(th1 - th0).max()
print(f"cartoon follows: the cartoon head moved up to {moved * 1000:.2f} mm")
c.check(moved > 1e-5, "the cartoon head did not follow the cartoon's re-solve")
c.check(np.abs(tv[hm.face_index] - face_mm).max() < 0.01,
        "after the drag the cartoon head's face region is not the cartoon face")
c.check(np.abs(tv - hm.solve(face_mm).vertices).max() < 0.01,
        "the cartoon head is not HeadModel.solve of the cartoon face")
c.check(np.abs(e1 - e0).max() > 0, "the cartoon head's eyes did not follow")
c.check(np.abs((jaw1 - th1) - (jaw0 - th0)).max() < 1e-5,
        "jawOpen did not follow the cartoon head as basis + the same delta")
s.live_update = False
s.cartoon_follows = False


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
# Output: Head + As slider: the cartoon head is the human head with the slider's keys (Cartoon
# and correctives, after the 57 expressions) on it and its parts, all driven by the slider
# cartoon's Cartoon key; the head follows that one slider within 0.3 mm of the head of the
# true blend; no warning; Export writes it with its Cartoon morph target
s.output = 'HEAD'
s.cartoon_as_shape_key = True
r, text = reported(bpy.ops.facesketch.make_cartoon)
c.equal(r, {'FINISHED'}, "make_cartoon (Output: Head, As slider)")
c.check("Warning" not in text and "not built" not in text, f"slider-mode warning: {text!r}")
toon = bpy.data.objects["FaceSketch Cartoon"]
th = bpy.data.objects.get("FaceSketch Cartoon Head")
if not c.check(th is not None and th.type == 'MESH' and th.data.shape_keys is not None,
               "no FaceSketch Cartoon Head in slider mode"):
    c.finish()
c.check(toon.hide_render and not toon.visible_get(),
        "the slider cartoon is not hidden under its head")
c.check(th.visible_get() and not th.hide_render, "the slider cartoon head is hidden")
fkeys = toon.data.shape_keys
c.check(fkeys is not None and "Cartoon" in fkeys.key_blocks,
        "the slider cartoon has no Cartoon key")
tab = core.head.expression_table(rec)
hnames = [k.name for k in th.data.shape_keys.key_blocks]
slider_names = hnames[1 + len(tab.names):]
c.equal(hnames[1:1 + len(tab.names)], list(tab.names), "the slider head's expression keys")
c.check(slider_names[:1] == ["Cartoon"] and len(slider_names) >= 1 + len(
    [k for k in fkeys.key_blocks if k.name.startswith("Cartoon ")]),
    f"the slider head's slider keys {slider_names}")


def driver_targets(key):
    """{key block name: the ID its value's driver reads} for a shape-key datablock."""
    out = {}
    for fc in (key.animation_data.drivers if key.animation_data else []):
        v = fc.driver.variables
        out[fc.data_path.split('"')[1]] = v[0].targets[0].id if len(v) else None
    return out


# the expressions start off (Blender 5 adds a shape key at value 1)
for o in (th, bpy.data.objects["FaceSketch Head"]):
    on = [k.name for k in o.data.shape_keys.key_blocks[1:] if k.name in tab.names and k.value]
    c.check(not on, f"{o.name}'s expression keys are on after the build: {on[:5]}")
drv = driver_targets(th.data.shape_keys)
c.check(all(drv.get(n) == fkeys for n in slider_names),
        f"the slider head's keys are not all driven by the cartoon's Cartoon key: {drv}")
parts = {n: bpy.data.objects.get(n) for n in CARTOON_PARTS}
for name, p in parts.items():
    if not c.check(p is not None and p.parent == th and p.data.shape_keys is not None,
                   f"{name} missing or not a child of the slider head"):
        c.finish()
    pn = [k.name for k in p.data.shape_keys.key_blocks]
    c.equal(pn, hnames, f"{name} key names")
    pd = driver_targets(p.data.shape_keys)
    c.check(all(pd.get(n) == fkeys for n in slider_names)
            and all(pd.get(n) == th.data.shape_keys for n in tab.names),
            f"{name}: slider keys not driven by the cartoon's key, or expressions not by "
            "the head's")
mat = th.data.materials[0]
mix = mat.node_tree.nodes.get("FaceSketch Cartoon Mix")
md = mat.node_tree.animation_data.drivers if mat.node_tree.animation_data else []
c.check(mix is not None and len(md) == 1 and md[0].driver.variables[0].targets[0].id == fkeys,
        "the slider head's material is not a Mix driven by the cartoon's Cartoon key")
# the slider's basis is the human solve; the head's basis is its head
face_basis = np.empty(len(toon.data.vertices) * 3, np.float32)
fkeys.key_blocks[0].data.foreach_get("co", face_basis)
face_basis_mm = fs.blender_data.mesh_vertices_mm(toon.data)  # the mesh = its Basis
basis_head = hm.solve(face_basis_mm)
c.check(np.abs(fs.blender_data.mesh_vertices_mm(th.data) - basis_head.vertices).max() < 0.01,
        "the slider head's basis is not HeadModel.solve of the slider's basis")
# the true blend at weight s, as Make Cartoon solves it
ctx = bpy.context
blend = fs.faces.cartoon_blend(ctx, rec)
request = fs.faces.scene_request(ctx, fs.scene.scene_landmarks(scene),
                                 fs.faces.scene_cartoon(ctx, blend))
geom = sess.solve(rec, request)
solver = core.cartoon_keys.blend_solver(rec, blend, geom.landmarks3d, request.settings)
c.check(np.abs(solver(0.0) - face_basis_mm).max() < 0.01,
        "the test's blend solver is not Make Cartoon's (weight 0 differs from the basis)")
proxies = {p.name: p["fs_proxy"] for p in parts.values()}


def evaluated_mm(obj):
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    me = ev.to_mesh()
    try:
        return fs.blender_data.mesh_vertices_mm(me)
    finally:
        ev.to_mesh_clear()


fcart = fkeys.key_blocks["Cartoon"]
worst, worst_parts, moved = {}, {}, 0.0
for w in (0.25, 0.5, 0.75):
    fcart.value = w
    bpy.context.view_layer.update()
    true_head = hm.solve(solver(w))
    got = evaluated_mm(th)
    worst[w] = float(np.linalg.norm(got - true_head.vertices, axis=1).max())
    moved = max(moved, float(np.abs(got - basis_head.vertices).max()))
    pv = hm.parts_vertices(true_head, proxies)
    worst_parts[w] = max(float(np.linalg.norm(evaluated_mm(p) - pv[n], axis=1).max())
                         for n, p in parts.items())
    c.check(abs(th.data.shape_keys.key_blocks["Cartoon"].value - w) < 1e-6,
            f"the head's Cartoon key is {th.data.shape_keys.key_blocks['Cartoon'].value} at {w}")
print("slider head vs the head of the true blend (mm): "
      + ", ".join(f"{w}: head {worst[w]:.3f} parts {worst_parts[w]:.3f}" for w in worst)
      + f"; the head moved up to {moved:.2f} mm")
c.check(moved > 1.0, f"the face's Cartoon slider does not move the head ({moved:.3f} mm)")
c.check(max(worst.values()) <= 0.3, f"the slider head misses the true head solve: {worst}")
c.check(max(worst_parts.values()) <= 0.3, f"the slider head's parts miss the true ones: "
        f"{worst_parts}")
# the expressions still work alongside: jawOpen at 0.5 adds its delta on top of the slider
jaw = th.data.shape_keys.key_blocks["jawOpen"]
before_jaw = evaluated_mm(th)
teeth = parts["FaceSketch Cartoon Teeth"]
teeth0 = evaluated_mm(teeth)
jaw.value = 1.0
bpy.context.view_layer.update()
kd = np.empty(len(th.data.vertices) * 3, np.float32)
jaw.data.foreach_get("co", kd)
bd0 = np.empty_like(kd)
th.data.shape_keys.key_blocks[0].data.foreach_get("co", bd0)
delta_mm = core.blender_logic.blender_to_model(kd.reshape(-1, 3).astype(np.float64)) \
    - core.blender_logic.blender_to_model(bd0.reshape(-1, 3).astype(np.float64))
got = evaluated_mm(th)
c.check(np.abs(got - before_jaw - delta_mm).max() < 1e-3,
        "jawOpen does not add its delta on top of the slider")
c.check(np.abs(got - before_jaw).max() > 5.0, "jawOpen does not move the slider head")
c.check(np.abs(evaluated_mm(teeth) - teeth0).max() > 1.0,
        "the slider head's teeth do not follow jawOpen")
jaw.value = 0.0
fcart.value = 1.0
# Export: both heads with their parts; the cartoon head's mesh has the Cartoon morph target
glb = tmp / "slider.glb"
c.equal(bpy.ops.facesketch.export_face(filepath=str(glb), format='GLTF'), {'FINISHED'},
        "export_face glTF (Output: Head, As slider)")
raw = glb.read_bytes()
import json  # noqa: E402
import struct  # noqa: E402

doc = json.loads(raw[20:20 + struct.unpack_from("<I", raw, 12)[0]])
by_name = {nd.get("name"): nd for nd in doc.get("nodes", [])}
c.check("FaceSketch Cartoon Head" in by_name and "FaceSketch Head" in by_name
        and "FaceSketch Cartoon" not in by_name, f"slider export nodes {sorted(by_name)}")
nd = by_name.get("FaceSketch Cartoon Head", {})
mesh = doc["meshes"][nd["mesh"]] if "mesh" in nd else {}
targets = (mesh.get("extras") or {}).get("targetNames", [])
print(f"slider head morph targets: {len(targets)}, {targets[-3:]}")
c.check("Cartoon" in targets and "jawOpen" in targets and set(slider_names) <= set(targets),
        f"the slider head's morph targets {targets[-8:]}")
c.check(all(len(pr.get("targets", [])) == len(targets) for pr in mesh.get("primitives", [])),
        "the slider head's primitives do not carry every morph target")
# again: rebuilt in place, nothing leaks; then Output: Head without As slider: a plain
# cartoon head again (no slider keys, no Mix)
before = counts() + (len(bpy.data.shape_keys),)
c.equal(bpy.ops.facesketch.make_cartoon(), {'FINISHED'}, "make_cartoon again (As slider)")
c.equal(counts() + (len(bpy.data.shape_keys),), before,
        "datablocks after make_cartoon again (As slider)")
s.cartoon_as_shape_key = False
c.equal(bpy.ops.facesketch.make_cartoon(), {'FINISHED'}, "make_cartoon (As slider off)")
th = bpy.data.objects["FaceSketch Cartoon Head"]
c.equal(len(th.data.shape_keys.key_blocks), 58, "cartoon head keys after As slider off")
c.check(th.data.materials[0].node_tree.nodes.get("FaceSketch Cartoon Mix") is None,
        "the cartoon head kept the slider's Mix node")
c.finish()
