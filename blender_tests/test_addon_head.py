"""Blender scenario: Output: Head (issue 13's Blender side).

reconstruct() with output HEAD builds FaceSketch Head (INTERFACE.md) with Basis + one shape key
per expression (the bundle's expressions.npz order, ARKit names) and its five parts as children;
eyeBlink_L at 1.0 closes the left lid (the distance between the upper and lower lid landmarks,
evaluated through the depsgraph, shrinks >= 80%), jawOpen lowers the chin >= 8 mm; re-running
leaks no datablock; a live drag moves the head, its parts and its keys; the glTF export keeps
the keys as named morph targets (re-imported with the same names); a bundle without its head
file is an ERROR naming it, and Output: Face still works with it.
"""

import json
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import (REPO, Checks, Recorder, captured, counts,  # noqa: E402
                           drag_and_release, install_addon, reconstruct_example)

c = Checks("addon head")
tmp, fs = install_addon()
ops, handlers = fs.operators, fs.handlers
core = fs.core
sess = core.session.get()
scene = bpy.context.scene
PARTS = ("FaceSketch Eyes", "FaceSketch Eyebrows", "FaceSketch Eyelashes", "FaceSketch Teeth",
         "FaceSketch Tongue")

# ---- the settings
s = scene.facesketch
c.equal(s.output, "FACE", "default output")
c.equal(len(s.bl_rna.properties["iris"].enum_items), 9, "iris choices")
c.equal([e.identifier for e in s.bl_rna.properties["eyebrows"].enum_items], ["001", "006", "010"],
        "eyebrow styles")
for p in ("output", "iris", "eyebrows"):
    c.check(s.bl_rna.properties[p].description, f"{p} has no description")


import importlib  # noqa: E402

panels = importlib.import_module(f"{fs.package.__name__}.panels")


def reconstruct_panel():
    log = []
    panels.FACESKETCH_PT_reconstruct.draw(type("P", (), {"layout": Recorder(log)})(),
                                          bpy.context)
    return log


log = reconstruct_panel()
c.check(("prop", "output") in log and ("label", "Output:") in log, f"the panel: {log}")
c.check(("prop", "iris") not in log, "iris shown for Output: Face")
s.output = 'HEAD'
log = reconstruct_panel()
c.check(("prop", "iris") in log and ("prop", "eyebrows") in log, f"iris/eyebrows not shown: {log}")
c.check(all(len(t) <= 24 for k, t in log if k == "label" and not t.startswith("last")),
        f"a label too long for the default sidebar: {log}")
s.iris = 'BLUE'
reconstruct_example(c)
head = bpy.data.objects.get("FaceSketch Head")
face = bpy.data.objects.get("FaceSketch Face")
c.check(face is not None, "the face is built with the head")
if not c.check(head is not None and head.type == 'MESH', "no FaceSketch Head mesh"):
    c.finish()
for name in PARTS:
    p = bpy.data.objects.get(name)
    if c.check(p is not None and p.type == 'MESH', f"no {name}"):
        c.check(p.parent == head, f"{name} is not a child of the head")
        im = fs.blender_data.material_image(p)
        c.check(im is not None and im.packed_file is not None, f"{name} has no packed texture")
c.check(fs.blender_data.material_image(head) is not None, "the head has no image texture")
bsdf = next(n for n in fs.blender_data.node_tree(head.data.materials[0]).nodes if n.type == 'BSDF_PRINCIPLED')
c.check(abs(fs.blender_data.bsdf_input(bsdf, "Subsurface").default_value - fs.blender_data.SKIN["Subsurface"]) < 1e-6,
        "the head has not the face's skin material")
for name in ("FaceSketch Eyebrows", "FaceSketch Eyelashes"):
    mat = bpy.data.objects[name].data.materials[0]
    b = next(n for n in fs.blender_data.node_tree(mat).nodes if n.type == 'BSDF_PRINCIPLED')
    c.check(b.inputs["Alpha"].is_linked, f"{name}: the texture's alpha is not the BSDF's alpha")
    if hasattr(mat, "surface_render_method"):
        c.equal(mat.surface_render_method, 'DITHERED', f"{name} render method")
c.check("blue_eye" in (fs.blender_data.material_image(bpy.data.objects["FaceSketch Eyes"]).filepath or ""),
        "the eyes do not have the blue iris")
# only the cards blend: head skin, eyes, teeth and tongue are opaque, one image each
for name in ("FaceSketch Head", "FaceSketch Eyes", "FaceSketch Teeth", "FaceSketch Tongue"):
    mat = bpy.data.objects[name].data.materials[0]
    nodes = fs.blender_data.node_tree(mat).nodes
    b = next(n for n in nodes if n.type == 'BSDF_PRINCIPLED')
    c.check(not b.inputs["Alpha"].is_linked and b.inputs["Alpha"].default_value == 1.0,
            f"{name}: its material is not opaque")
    if not hasattr(mat, "surface_render_method") and name != "FaceSketch Head":  # < 4.2
        c.equal(mat.blend_method, 'OPAQUE', f"{name} blend method")
for name in PARTS + ("FaceSketch Head",):
    nodes = fs.blender_data.node_tree(bpy.data.objects[name].data.materials[0]).nodes
    c.equal(len([n for n in nodes if n.type == 'TEX_IMAGE']), 1, f"{name}: image nodes")
eyes_obj = bpy.data.objects["FaceSketch Eyes"]
eye_part = core.head.head_model(sess.reconstructor(fs.preferences.model_dir())).part_assets(
    "HighPolyEyes")
c.check(0 < len(eyes_obj.data.polygons) < len(eye_part["face_sizes"]) and
        len(eyes_obj.data.vertices) == len(eye_part["ref"]),
        f"the eyes' cornea shell is not left out ({len(eyes_obj.data.polygons)} faces)")
c.check(np.allclose(np.array(head.matrix_world), np.array(face.matrix_world)),
        "the head is not placed like the face")

# ---- shape keys: the bundle's expressions.npz order
model = fs.preferences.model_dir()
npz = np.load(model / "head" / "expressions.npz")
names = [str(n) for n in npz["names"]]
keys = head.data.shape_keys
got = [k.name for k in keys.key_blocks] if keys else []
c.equal(len(got), 58, "shape keys (Basis + 57)")
c.equal(got, ["Basis"] + names, "shape key names and order")
for n in ("eyeBlink_L", "jawOpen", "mouthSmile_L"):
    c.check(n in got, f"no shape key {n}")

# head vertex of each template vertex (the face region equals the face)
rec = sess.reconstructor(model)
hm = core.head.head_model(rec)
lm = {e["name"]: int(e["template_vertex"]) for e in
      json.loads((REPO / "data" / "landmarks83.json").read_text())["landmarks"]}
hv = lambda name: int(hm.face_index[lm[name]])  # noqa: E731


def evaluated_mm(obj, key=None, value=1.0):
    """The evaluated mesh (depsgraph) in millimetres, the model frame, with one key at value."""
    for kb in obj.data.shape_keys.key_blocks:
        kb.value = 0.0
    if key:
        obj.data.shape_keys.key_blocks[key].value = value
    dg = bpy.context.evaluated_depsgraph_get()
    dg.update()
    ev = obj.evaluated_get(dg)
    me = ev.to_mesh()
    co = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    return core.blender_logic.blender_to_model(co.reshape(-1, 3))


def lid_gaps(v):
    return np.array([np.linalg.norm(v[hv(f"eye_left_{a}")] - v[hv(f"eye_left_{b}")])
                     for a, b in ((1, 7), (2, 6), (3, 5))])


rest = evaluated_mm(head)
c.check(np.abs(rest[hm.face_index] - sess.last_solve.vertices).max() < 0.01,
        "the head's face region is not the face")
blink = evaluated_mm(head, "eyeBlink_L")
g0, g1 = lid_gaps(rest), lid_gaps(blink)
print(f"left lid gaps {np.round(g0, 2)} mm -> eyeBlink_L {np.round(g1, 2)} mm")
c.check(np.all(g1 <= 0.2 * g0), f"eyeBlink_L does not close the left lid by 80%: {g0} -> {g1}")
jaw = evaluated_mm(head, "jawOpen")
drop = rest[hv("outline_7"), 1] - jaw[hv("outline_7"), 1]
print(f"jawOpen lowers the chin by {drop:.1f} mm")
c.check(drop >= 8.0, f"jawOpen lowers the chin by {drop:.1f} mm only")
evaluated_mm(head)


# ---- the parts: the same keys, driven by the head's (one slider moves all)
def part_mm(name):
    """A part's evaluated vertices (mm, model frame) under the head's current key values."""
    dg = bpy.context.evaluated_depsgraph_get()
    dg.update()
    ev = bpy.data.objects[name].evaluated_get(dg)
    me = ev.to_mesh()
    co = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    return core.blender_logic.blender_to_model(co.reshape(-1, 3))


for name in PARTS:
    pk = bpy.data.objects[name].data.shape_keys
    c.equal([k.name for k in pk.key_blocks] if pk else [], ["Basis"] + names,
            f"{name} shape keys")
    drv = pk.animation_data.drivers if pk and pk.animation_data else []
    c.equal(len(drv), 57, f"{name}: drivers on its keys")
    ok = all(d.driver.is_valid and d.driver.variables[0].targets[0].id == head.data.shape_keys
             and d.driver.variables[0].targets[0].data_path == d.data_path for d in drv)
    c.check(ok, f"{name}: its keys are not driven by the head's keys of the same name")
teeth0, eyes0, lash0 = part_mm("FaceSketch Teeth"), part_mm("FaceSketch Eyes"), \
    part_mm("FaceSketch Eyelashes")
evaluated_mm(head, "jawOpen")
teeth1, eyes1 = part_mm("FaceSketch Teeth"), part_mm("FaceSketch Eyes")
dy = teeth1[:, 1] - teeth0[:, 1]
print(f"jawOpen on the head's slider: teeth dy from {dy.min():.1f} to {dy.max():.1f} mm")
c.check(dy.min() <= -5.0 and np.percentile(np.abs(dy), 30) < 1.0,
        f"jawOpen does not lower the lower teeth (and keep the upper): {dy.min():.1f} mm")
c.check(np.abs(eyes1 - eyes0).max() < 1e-3, "the eyes move with jawOpen")
evaluated_mm(head, "eyeBlink_L")
lash1 = part_mm("FaceSketch Eyelashes")
ld = lash1 - lash0
c.check(ld[lash0[:, 0] > 0, 1].min() <= -3.0 and np.abs(ld[lash0[:, 0] < 0]).max() < 0.5,
        f"eyeBlink_L does not close the left lashes: {ld[:, 1].min():.1f} mm")
evaluated_mm(head)

# ---- re-run: replaced in place, nothing leaks
before = counts() + (len(bpy.data.shape_keys),)
c.equal(bpy.ops.facesketch.reconstruct(), {'FINISHED'}, "reconstruct again")
s.eyebrows = '006'
s.iris = 'GREEN'
c.equal(bpy.ops.facesketch.reconstruct(), {'FINISHED'}, "reconstruct with other brows and iris")
after = counts() + (len(bpy.data.shape_keys),)
c.equal(after, before, "datablocks (objects, collections, images, meshes, materials, keys) "
                       "after two more reconstructs")
# meshes edited out of their topology (vertices deleted) are rebuilt, the old ones removed
import bmesh  # noqa: E402

for name in ("FaceSketch Head", "FaceSketch Eyebrows"):
    me = bpy.data.objects[name].data
    bm = bmesh.new()
    bm.from_mesh(me)
    bmesh.ops.delete(bm, geom=list(bm.verts)[:10], context='VERTS')
    bm.to_mesh(me)
    bm.free()
c.equal(bpy.ops.facesketch.reconstruct(), {'FINISHED'}, "reconstruct over edited meshes")
c.equal(counts() + (len(bpy.data.shape_keys),), before, "datablocks after rebuilding edited meshes")
c.equal(len(bpy.data.objects["FaceSketch Head"].data.vertices), hm.n_head, "head vertices after "
        "the rebuild")
c.check(all(bpy.data.objects[n].parent == bpy.data.objects["FaceSketch Head"] for n in PARTS),
        "the parts are not the rebuilt head's children")
head = bpy.data.objects["FaceSketch Head"]
c.equal(len(head.data.shape_keys.key_blocks), 58, "shape keys after re-run")
c.check("green_eye" in fs.blender_data.material_image(bpy.data.objects["FaceSketch Eyes"]).filepath,
        "the iris did not change")

# ---- live update: the head, its parts and its keys follow a drag
s.live_update = True
s.mirror = True
empties = fs.scene.landmark_empties(scene)
i = [o["fs_name"] for o in empties].index("mouth_0")


def data_co(obj):
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def key_co(obj, key):
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.shape_keys.key_blocks[key].data.foreach_get("co", co)
    return co


teeth_obj = bpy.data.objects["FaceSketch Teeth"]
h0, e0 = data_co(head), data_co(bpy.data.objects["FaceSketch Eyes"])
t0, tj0 = key_co(teeth_obj, "Basis"), key_co(teeth_obj, "jawOpen")
jaw_key0 = np.empty(h0.size, np.float32)
head.data.shape_keys.key_blocks["jawOpen"].data.foreach_get("co", jaw_key0)
head.data.shape_keys.key_blocks["jawOpen"].value = 0.5  # a key in use follows during the drag
empties[i].location.x += 0.012
bpy.context.view_layer.update()
if not sess.throttle.pending:
    handlers.landmarks_changed(scene)
sess.throttle.last_run = -1e9
handlers.live_step()
h1, e1 = data_co(head), data_co(bpy.data.objects["FaceSketch Eyes"])
jaw_key1 = np.empty(h0.size, np.float32)
head.data.shape_keys.key_blocks["jawOpen"].data.foreach_get("co", jaw_key1)
mv = np.linalg.norm(h1 - h0, axis=1)
head_ms = getattr(getattr(fs.package, "head_objects", None), "TIMINGS", None) or [float("nan")]
print(f"live drag: head moves up to {mv.max() * 1000:.2f} mm, at the mouth corner vertex "
      f"{mv[hv('mouth_0')] * 1000:.2f} mm; the head's step {head_ms[-1]:.1f} ms")
c.check(mv[hv("mouth_0")] > 0.003, f"the head did not follow the drag ({mv.max() * 1000:.2f} mm)")
c.check(np.abs(e1 - e0).max() > 0, "the eyes did not follow the drag")
basis = np.empty(h0.size, np.float32)
head.data.shape_keys.key_blocks["Basis"].data.foreach_get("co", basis)
c.check(np.abs(basis - h1.ravel()).max() < 1e-7, "the Basis key is not the new mesh")
c.check(np.abs((jaw_key1 - h1.ravel()) - (jaw_key0 - h0.ravel())).max() < 1e-6,
        "jawOpen (in use) did not follow the drag as basis + the same delta")
t1, tj1 = key_co(teeth_obj, "Basis"), key_co(teeth_obj, "jawOpen")
c.check(np.abs(t1 - data_co(teeth_obj).ravel()).max() < 1e-7 and np.abs(t1 - t0).max() > 0,
        "the teeth's Basis key did not follow the drag")
c.check(np.abs((tj1 - t1) - (tj0 - t0)).max() < 1e-6,
        "the teeth's jawOpen (in use) did not follow the drag as basis + the same delta")
head.data.shape_keys.key_blocks["jawOpen"].value = 0.0
final = evaluated_mm(head)
c.check(np.abs(final[hm.face_index] - sess.last_solve.vertices).max() < 0.01,
        "after the drag the head's face region is not the face")
# the drag ends: the keys are recomputed for the new head (lids re-closed)
sess.throttle.last_change = -1e9
handlers.live_step()
g0, g1 = lid_gaps(evaluated_mm(head)), lid_gaps(evaluated_mm(head, "eyeBlink_L"))
c.check(np.all(g1 <= 0.2 * g0), f"after the drag eyeBlink_L does not close the lid: {g0} -> {g1}")
jaw_key2 = np.empty(h0.size, np.float32)
head.data.shape_keys.key_blocks["jawOpen"].data.foreach_get("co", jaw_key2)
drop = (h1.ravel() - jaw_key2).reshape(-1, 3)[hv("outline_7"), 2] * 1000.0  # Blender z is up
c.check(drop >= 8.0, f"after the drag jawOpen lowers the chin by {drop:.1f} mm only")
evaluated_mm(head)

# ---- a drag end that picks other training faces: the head's texture follows the face's (the
# same background job, texture_job; at once in background mode), as make_head makes it
HEAD_IMAGE = "FaceSketch Head Texture"
head_px0 = fs.blender_data.image_to_array(bpy.data.images[HEAD_IMAGE])
key0 = sess.face_texture_key
synth = rec.texture_synthesizer(bpy.data.images[HEAD_IMAGE].size[0])
st = fs.scene.settings_of(scene)
tone = next((t for t in range(10) if t != s.skin_tone and core.session.texture_key(
    synth.size, synth.search(sess.last_solve.landmarks3d, st.gender, st.ethnicity, t), t)
    != key0), None)
c.check(tone is not None, "no skin tone picks other texture faces (the check needs one)")
s.skin_tone = tone if tone is not None else s.skin_tone
drag_and_release(fs, empties[i], -0.001)
c.check(sess.job is None and sess.face_texture_key != key0,
        f"the drag end did not rebuild the face texture ({sess.face_texture_key} vs {key0})")
him = bpy.data.images.get(HEAD_IMAGE)
head_px1 = fs.blender_data.image_to_array(him)
moved = float(np.abs(head_px1 - head_px0).max())
print(f"drag end with other texture faces: the head texture changes by up to {moved:.3f}")
c.check(moved > 0.02, f"the head texture did not follow the face texture ({moved:.4f})")
c.check(fs.blender_data.material_image(head) == him, "the head's material does not show the head texture")
want, tinfo = core.head.head_texturer(rec, synth.size).make(
    sess.face_texture, int(core.blender_head.texture_subject(sess.face_texture_key) or 0), None)
d = float(np.abs(head_px1 - want).max())
c.check(d <= 1.0 / 255 + 1e-6, f"the head texture is not make_head's for the new face ({d:.4f})")
if c.check(him.packed_file is not None, "the head texture is not packed after the job"):
    f = tmp / "head_packed.png"
    f.write_bytes(bytes(him.packed_file.data))
    d = float(np.abs(core.images.read_image(f)[..., :3] - head_px1).max())
    c.check(d <= 1.0 / 255 + 1e-6, f"the head texture's packed copy is not the new one ({d:.4f})")
bmat = bpy.data.objects["FaceSketch Eyebrows"].data.materials[0]
bb = next(n for n in fs.blender_data.node_tree(bmat).nodes if n.type == 'BSDF_PRINCIPLED')
tint = core.blender_head.srgb_to_linear(core.head.brow_tint(tinfo["skin_rgb"]))
c.check(np.allclose(tuple(fs.blender_data.bsdf_input(bb, "Base Color").default_value)[:3], tint, atol=1e-4),
        "the eyebrows' colour did not follow the head texture's skin colour")
s.live_update = False

# ---- glTF: the head and its parts, the keys as named morph targets
glb = tmp / "head.glb"
r, gltf_log = captured(lambda: bpy.ops.facesketch.export_face(filepath=str(glb), format='GLTF'))
c.equal(r, {'FINISHED'}, "export_face glTF")
if c.check(glb.is_file(), "no glb written"):
    import struct

    raw = glb.read_bytes()
    n = struct.unpack_from("<I", raw, 12)[0]
    doc = json.loads(raw[20:20 + n])
    node_names = sorted(nd.get("name") for nd in doc.get("nodes", []))
    print(f"glTF nodes: {node_names}")
    warned = [ln for ln in gltf_log if "More than one shader node tex image" in ln]
    c.check(not warned, f"the glTF exporter warns: {warned}")
    modes = {m.get("name"): m.get("alphaMode", "OPAQUE") for m in doc.get("materials", [])}
    print(f"glTF alpha modes: {modes}")
    for name in PARTS + ("FaceSketch Head",):
        mname = bpy.data.objects[name].data.materials[0].name
        want = ("OPAQUE",) if name not in ("FaceSketch Eyebrows", "FaceSketch Eyelashes") \
            else ("BLEND", "MASK")
        c.check(modes.get(mname) in want, f"glTF alphaMode of {mname}: {modes.get(mname)}")
    c.check("FaceSketch Head" in node_names and all(p in node_names for p in PARTS),
            f"glTF nodes {node_names}")
    c.check("FaceSketch Face" not in node_names, "the hidden face was exported with the head")
    hmesh = [m for m in doc["meshes"] if m.get("name") == head.data.name]
    tn = (hmesh[0].get("extras") or {}).get("targetNames") if hmesh else None
    c.equal(tn, names, "glTF targetNames of the head mesh")
    c.equal(len(hmesh[0]["primitives"][0].get("targets", [])) if hmesh else 0, 57,
            "glTF morph targets")
    existing = set(bpy.data.objects)
    bpy.ops.import_scene.gltf(filepath=str(glb))
    new = [o for o in bpy.data.objects if o not in existing and o.type == 'MESH'
           and o.data.shape_keys is not None]
    for m in doc["meshes"]:
        c.equal((m.get("extras") or {}).get("targetNames"), names,
                f"glTF targetNames of {m.get('name')}")
    if c.check(len(new) == 1 + len(PARTS), f"re-import: {len(new)} meshes with shape keys"):
        for o in new:
            back = [k.name for k in o.data.shape_keys.key_blocks]
            c.equal(back[1:], names, f"{o.name}: shape key names after the glTF round trip")
    for o in [o for o in bpy.data.objects if o not in existing]:
        bpy.data.objects.remove(o)

# ---- Output: Face after a head: the head and its parts are hidden (with a report), live
# update leaves them alone; Output: Head shows them again
scene.facesketch.output = 'FACE'
r, log = captured(lambda: bpy.ops.facesketch.reconstruct())
c.equal(r, {'FINISHED'}, "Output: Face after the head")
for name in ("FaceSketch Head",) + PARTS:
    o = bpy.data.objects[name]
    c.check(o.hide_render and not o.visible_get(), f"{name} is still shown with Output: Face")
c.check(not bpy.data.objects["FaceSketch Face"].hide_get(), "the face is hidden with Output: Face")
c.check(any("hid FaceSketch Head" in ln for ln in log), f"no report of the hidden head: {log}")
c.check(fs.package.head_objects.live_update(rec, bpy.data.objects["FaceSketch Face"],
                                            sess.last_solve.vertices) is None,
        "live update moves the hidden head")
scene.facesketch.output = 'HEAD'
c.equal(bpy.ops.facesketch.reconstruct(), {'FINISHED'}, "Output: Head again")
for name in ("FaceSketch Head",) + PARTS:
    o = bpy.data.objects[name]
    c.check(not o.hide_render and o.visible_get(), f"{name} is not shown again with Output: Head")
c.check(bpy.data.objects["FaceSketch Face"].hide_get(), "the face is not hidden under the head")

# ---- a bundle without its head file: ERROR naming it, FACE still works
bad = tmp / "model_nohead"
shutil.copytree(model, bad)
(bad / "head" / "head.npz").unlink()
prefs = bpy.context.preferences.addons[fs.package.__name__].preferences
prefs.model_path = str(bad)
scene.facesketch.output = 'HEAD'
before = counts()
try:
    r = bpy.ops.facesketch.reconstruct()
except RuntimeError as exc:
    r = {'CANCELLED'}
    msg = str(exc)
    print(f"missing head file: {msg.strip()}")
    c.check("head.npz" in msg and "Face still works" in msg, f"the ERROR does not name the file: {msg}")
c.equal(r, {'CANCELLED'}, "reconstruct with a bundle without head.npz")
c.equal(counts(), before, "datablocks after the failed head reconstruct")
scene.facesketch.output = 'FACE'
c.equal(bpy.ops.facesketch.reconstruct(), {'FINISHED'}, "Output: Face with that bundle")
c.check(not bpy.data.objects["FaceSketch Face"].hide_get(), "the face is hidden with Output: Face")
prefs.model_path = ""
c.finish()
