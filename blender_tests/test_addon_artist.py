"""Blender scenario: what a first-time artist trips over (issue 12), in the default scene.

1 the default cube is hidden (with a WARNING) when a sketch is imported inside it; 3 Marker size
resizes the landmark empties; 8 Place Landmarks clears the "detected, confidence" label;
5 skin-tone swatches are read-only (a number selects the tone); 4 words: positional landmark
names with fs_index as the key, item descriptions, Refine's own tooltip, steps that cannot run
yet greyed out by poll() with the reason, no jargon in tooltips; 2 overlay: face as wire, the
sketch in front and its opacity; 10 the skin material (subsurface, roughness, weak specular).

The installed extension's first-time artist report (/tmp/fs-signals/artist.md): imported CS-faces
go into "FaceSketch CS-Faces" (excluded from render) at their own slots, re-importing a style
or file replaces its object (no ".001"), and the chosen one still makes the cartoon (2);
"loading the model" only when the model loads (9); an out-of-range Known size (IPD) names the
setting and the registry's range (7); Mirror on a live edit after the add-on was enabled on an
opened .blend moves the partner (3).
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
from fs_addon_util import EXAMPLE, MODULE, REPO, Checks, captured, install_addon  # noqa: E402

c = Checks("addon artist")
tmp, facesketch = install_addon()
ops_mod = facesketch.operators
bl = facesketch.core.blender_logic
scene = bpy.context.scene
s = scene.facesketch
op = bpy.ops.facesketch

# 4: greyed out until possible, with the reason (poll_message_set; bpy.ops raises with it)
for name, word in (("place_landmarks", "sketch"), ("reconstruct", "sketch"),
                   ("save_landmarks", "sketch"), ("make_cartoon", "sketch")):
    c.check(not getattr(op, name).poll(), f"{name} is not greyed out without a sketch")
    try:
        getattr(op, name)()
        msg = ""
    except RuntimeError as exc:
        msg = str(exc)
    c.check(word in msg.lower(), f"{name} without a sketch: the reason is missing ({msg!r})")

# 1: the default cube encloses the sketch
cube = bpy.data.objects.get("Cube")
c.check(cube is not None and cube.visible_get(), "the default scene has no visible Cube")
c.equal(op.import_sketch(filepath=str(EXAMPLE / "sketch.png")), {'FINISHED'}, "import_sketch")
c.check(cube is None or not cube.visible_get(), "the default cube still hides the sketch")
c.check(cube is None or cube.hide_render, "the default cube still shows in renders")
c.check(cube is None or cube.name in bpy.data.objects, "the cube was deleted, not hidden")
c.check(op.place_landmarks.poll(), "place_landmarks still greyed out with a sketch")
c.check(not op.reconstruct.poll(), "reconstruct not greyed out without landmarks")

# 8: a detection's confidence label goes away with Place Landmarks
s.detection_confidence = 0.98
c.equal(op.place_landmarks(), {'FINISHED'}, "place_landmarks")
c.check(s.detection_confidence < 0, f"stale detection confidence {s.detection_confidence}")
c.check(op.reconstruct.poll(), "reconstruct greyed out with 83 landmarks")

# 4: names by position, fs_index the key
empties = facesketch.scene.landmark_empties(scene)
names = [o.name for o in empties]
c.equal(names, list(bl.LANDMARK_NAMES), "landmark empty names")
c.check("mouth.outer.upper.L.2" in names, "no mouth.outer.upper.L.2")
c.equal([o["fs_index"] for o in empties], list(range(83)), "fs_index")

# 3: marker size
sizes = {round(o.empty_display_size, 6) for o in empties}
s.landmark_size = 0.5
small = {round(o.empty_display_size, 6) for o in empties}
c.check(len(small) == 1 and abs(max(small) / max(sizes) - 0.5 / 0.6) < 1e-3,
        f"Marker size did not shrink the empties: {sizes} -> {small}")
s.landmark_size = 1.0

# 4: words
props = facesketch.core  # noqa: F841
rna = type(s).bl_rna.properties
for key in ("gender", "ethnicity", "method", "projection", "cartoon_mode", "cartoon_color"):
    for item in rna[key].enum_items:
        c.check(item.description and item.description != item.name,
                f"{key} item {item.identifier} has no description")
jargon = ("GMM", "Eq. 5", "CS-face", "landmark file's camera", "INTERFACE")
texts = [p.description for p in rna] + [i.description for p in rna if p.type == 'ENUM'
                                        for i in p.enum_items]
for cls in ops_mod.CLASSES:
    texts.append(cls.__doc__ or "")
for t in texts:
    for j in jargon:
        c.check(j not in t, f"tooltip jargon {j!r}: {t!r}")
det = ops_mod.FACESKETCH_OT_detect_landmarks


class _P:
    from_landmarks = True


refine = det.description(bpy.context, _P())
_P.from_landmarks = False
detect = det.description(bpy.context, _P())
c.check(refine and refine != detect, f"Refine shows Detect's tooltip: {refine!r}")

# 5: swatches select, they are not edited
c.equal(op.load_model(), {'FINISHED'}, "load_model")
c.equal(len(s.skin_swatches), 10, "swatches")
sw_rna = s.skin_swatches[0].bl_rna.properties["color"]
c.check(sw_rna.is_readonly, "the skin-tone swatch is an editable colour picker")
c.check(sw_rna.name != "Colour" and "click" in sw_rna.description.lower(),
        f"swatch tooltip {sw_rna.name!r}: {sw_rna.description!r}")
before = tuple(s.skin_swatches[3].color)
try:
    s.skin_swatches[3].color = (1.0, 0.0, 0.0)
except (AttributeError, TypeError):
    pass
c.equal(tuple(s.skin_swatches[3].color), before, "a swatch was edited")
c.equal(op.set_skin_tone(index=3), {'FINISHED'}, "set_skin_tone")
c.equal(s.skin_tone, 3, "skin tone selected by the swatch")

# 10 + 2: reconstruct, skin material, overlay
c.equal(op.load_landmarks(filepath=str(EXAMPLE / "sketch_landmarks.json")), {'FINISHED'}, "load")
c.equal(op.reconstruct(), {'FINISHED'}, "reconstruct")
face = bpy.data.objects["FaceSketch Face"]
nt = facesketch.blender_data.node_tree(face.data.materials[0])
bsdf = next(n for n in nt.nodes if n.type == 'BSDF_PRINCIPLED')


def val(name):
    return facesketch.blender_data.bsdf_input(bsdf, name).default_value


c.check(val("Subsurface") >= 0.05, f"no subsurface scattering ({val('Subsurface')})")
c.check(0.4 <= val("Roughness") <= 0.8, f"roughness {val('Roughness')}")
c.check(val("Specular") <= 0.35, f"specular spike ({val('Specular')})")
c.check(val("Metallic") == 0.0 and val("Coat") == 0.0, "metallic or coat on skin")
radius = tuple(bsdf.inputs["Subsurface Radius"].default_value)
c.check(radius[0] > radius[1] > 0 and radius[0] > radius[2] > 0,
        f"subsurface radius should scatter red furthest: {radius}")

sketch = s.sketch_object
s.face_display = 'WIRE'
c.equal(face.display_type, 'WIRE', "face as wire")
s.face_display = 'SOLID'
c.equal(face.display_type, 'TEXTURED', "face back to solid")
s.sketch_in_front = True
c.check(sketch.show_in_front, "sketch in front")
s.sketch_opacity = 0.4
c.check(abs(sketch.color[3] - 0.4) < 1e-6 and sketch.use_empty_image_alpha, "sketch opacity")
s.face_display = 'XRAY'  # no 3D view in background mode: must not fail

# tooltips: every setting the panels show says what it does
props = s.bl_rna.properties
for name in ("cartoon_mode", "cartoon_color", "method", "projection", "face_display",
             "cartoon_object", "gender", "ethnicity", "cartoon_weight"):
    c.check(len(props[name].description) > 20, f"{name}: tooltip {props[name].description!r}")
c.check("colour" in props["cartoon_weight"].description,
        "the Weight tooltip does not say 0 keeps the CS-face's colour")
# Import CS-Face of an image: named as not an OBJ
try:
    r = op.import_cs_face(filepath=str(EXAMPLE / "sketch.png"))
except RuntimeError as exc:
    r = str(exc)
c.check("not an OBJ file" in str(r), f"import_cs_face of a PNG: {r}")
# no style with a weight: the panel's name for the switch (Blend styles)
s.cartoon_use_styles = True
for st in s.cartoon_styles:
    st.weight = 0.0
try:
    r = op.make_cartoon()
except RuntimeError as exc:
    r = str(exc)
c.check("Cartoon > Blend styles" in str(r), f"make_cartoon without style weights: {r}")

# ---- the artist report (installed extension)
import numpy as np  # noqa: E402

faces_mod = __import__(f"{MODULE}.faces", fromlist=["x"])
fb = __import__(f"{MODULE}.feedback", fromlist=["x"])
core_opts = __import__("facesketch.core.options", fromlist=["x"])

# 9: the model is loaded (reconstruct above): importing a bundled face does not say it loads it
s.bundled_cs_face = "goblin"
fb.HISTORY.clear()
r, out = captured(lambda: op.import_bundled_cs_face())
c.equal(r, {'FINISHED'}, "import_bundled_cs_face goblin")
c.check(not any("loading the model" in ln for ln in out),
        f"'loading the model' printed though the model is loaded: {out}")
c.check(not any(e == ("begin", "loading the model") for e in fb.HISTORY),
        "a 'loading the model' progress began though the model is loaded")

# 2: CS-faces in their own collection, not rendered, side by side; the same style again replaces
coll = bpy.data.collections.get(faces_mod.CS_FACE_COLLECTION)
gob = bpy.data.objects.get("CS-Face goblin")
c.check(coll is not None and coll.hide_render and coll.name in scene.collection.children,
        "no render-excluded 'FaceSketch CS-Faces' collection in the scene")
c.check(gob is not None and gob.name in coll.objects and gob.name not in scene.collection.objects,
        "the imported CS-face is not (only) in the CS-Faces collection")
c.check(gob.visible_get(), "the imported CS-face is hidden in the viewport")
gob_mesh = gob.data.name
n_obj, n_img, n_mesh = len(bpy.data.objects), len(bpy.data.images), len(bpy.data.meshes)
c.equal(op.import_bundled_cs_face(), {'FINISHED'}, "import_bundled_cs_face goblin again")
c.check(bpy.data.objects.get("CS-Face goblin.001") is None and
        (len(bpy.data.objects), len(bpy.data.images), len(bpy.data.meshes)) == (n_obj, n_img, n_mesh),
        f"re-importing goblin added data: {[o.name for o in bpy.data.objects if 'CS-Face' in o.name]}")
c.check(s.cartoon_object == gob, "the re-imported style is not the cartoon face")
for style in ("toon", "elf"):
    s.bundled_cs_face = style
    c.equal(op.import_bundled_cs_face(), {'FINISHED'}, f"import_bundled_cs_face {style}")
xs = sorted(o.location.x for o in coll.objects)
c.check(len(xs) == 3 and min(np.diff(xs)) >= 0.19 and max(xs) <= -0.29,
        f"the CS-faces overlap or sit over the face: x = {xs}")
# a render would show only the face: every CS-face is out of it
for o in coll.objects:
    c.check(o.visible_get() and o.users_collection == (coll,), f"{o.name}: not in the collection")
# the chosen one (elf) still makes the cartoon; goblin chosen again works too
elf = bpy.data.objects["CS-Face elf"]
c.check(s.cartoon_object == elf, "the last import is not the cartoon face")
s.cartoon_use_styles = False
c.equal(op.make_cartoon(), {'FINISHED'}, "make_cartoon with the imported elf")
cart = bpy.data.objects["FaceSketch Cartoon"]
v_elf = np.array([v.co[:] for v in cart.data.vertices])
s.cartoon_object = gob
c.equal(op.make_cartoon(), {'FINISHED'}, "make_cartoon with the re-imported goblin")
v_gob = np.array([v.co[:] for v in cart.data.vertices])
c.check(np.abs(v_gob - v_elf).max() > 1e-3, "the cartoon did not follow the chosen CS-face")
# a re-import of a changed file (a re-wrap of the same character writes the same face.obj)
import shutil  # noqa: E402
mine = tmp / "mychar"
shutil.copytree(REPO / "data" / "cartoon" / "toon", mine)
c.equal(op.import_cs_face(filepath=str(mine / "face.obj")), {'FINISHED'}, "import mychar")
first = bpy.data.objects["CS-Face mychar"]
x0 = first.location.x
lines = (mine / "face.obj").read_text().splitlines()
out_l = []
for ln in lines:
    if ln.startswith("v "):
        x, y, z = map(float, ln.split()[1:4])
        ln = f"v {x:.6f} {y:.6f} {z + 5.0:.6f}"  # the new fit: 5 mm forward
    out_l.append(ln)
(mine / "face.obj").write_text("\n".join(out_l) + "\n")
c.equal(op.import_cs_face(filepath=str(mine / "face.obj")), {'FINISHED'}, "re-import mychar")
c.check(bpy.data.objects.get("CS-Face mychar.001") is None, "a re-wrap left the old CS-face")
c.check(bpy.data.objects["CS-Face mychar"] == first and first.location.x == x0,
        "the re-imported CS-face is a new object or moved")
c.check(len(first.data.vertices) > 0 and s.cartoon_object == first, "the replaced face is not chosen")

# 7: Known size (IPD) out of range names the setting and the registry's range
lo, hi = core_opts.IPD_MM.limits
s.known_ipd_mm = 30.0
try:
    r = op.reconstruct()
except RuntimeError as exc:
    r = str(exc)
c.check("Known size (IPD)" in str(r) and "30 mm" in str(r) and f"{lo:g}..{hi:g} mm" in str(r)
        and "landmarks do not fit" not in str(r), f"reconstruct with IPD 30: {r}")
s.known_ipd_mm = 63.0
c.equal(op.reconstruct(), {'FINISHED'}, "reconstruct with IPD 63")
s.known_ipd_mm = 0.0

# 3: the add-on enabled after a .blend was opened, then Reconstruct, then a live edit with Mirror
blend = str(tmp / "artist_mirror.blend")
c.equal(op.reconstruct(), {'FINISHED'}, "reconstruct before saving")
bpy.ops.wm.save_as_mainfile(filepath=blend)
bpy.ops.preferences.addon_disable(module=MODULE)
bpy.ops.wm.open_mainfile(filepath=blend)
bpy.ops.preferences.addon_enable(module=MODULE)
handlers = __import__(f"{MODULE}.handlers", fromlist=["x"])
sess = __import__("facesketch.core.session", fromlist=["x"]).get()
sess.tracker.reset()  # a new session's tracker: nothing remembered yet
s = bpy.context.scene.facesketch
s.mirror, s.live_update = True, True
c.equal(bpy.ops.facesketch.reconstruct(), {'FINISHED'}, "reconstruct after enabling")
e, p = bpy.data.objects["mouth.corner.L"], bpy.data.objects["mouth.corner.R"]
p0 = np.array(p.location)
face = bpy.data.objects["FaceSketch Face"]
f0 = np.array([v.co[:] for v in face.data.vertices])
e.location.x += 0.008
bpy.context.view_layer.update()  # depsgraph_update_post: the handler (no direct call)
for _ in range(50):
    d = handlers.live_step()
    bpy.context.view_layer.update()
    if d is None:
        break
    sess.throttle.last_run = sess.throttle.last_change = -1e9
dp = np.array(p.location) - p0
c.check(abs(dp[0] + 0.008) < 1e-6 and abs(dp[1]) < 1e-7,
        f"Mirror on: the partner moved by {dp} after a live edit, expected x -0.008")
f1 = np.array([v.co[:] for v in face.data.vertices])
c.check(np.abs(f1 - f0).max() > 1e-4, "the live edit did not re-solve the face")
c.finish()
