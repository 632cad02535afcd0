"""Blender scenario: any mesh as a CS-face (issue 17): Place CS-Face Landmarks and Make CS-Face
from Selected.

A stylised character built in Blender, in its own topology: the goblin CS-face subdivided
(every triangle into 4: 8,024 vertices), its nose pushed out (up to 10 mm) and the whole head
scaled 1.3x, moved and turned a little (the object transform must be applied), with its
texture. Place CS-Face Landmarks puts empties on it; the artist first moves the 5 worst onto
the true points (only those become given points; the others stay detected, soft), then all of
them and adds the ones the detector left out; Make CS-Face from Selected writes the CS-face into a
chosen folder and imports it as the cartoon face (2,041 vertices, textured, the scene's cartoon
object): the fit report has no folds, residual <= 2 mm, and the nose is the character's (longer
than the goblin's). Bad meshes (an egg: the fit folds; a mesh without faces; two separate
heads) are refused with a message naming them and add nothing.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import bmesh  # noqa: E402  (after bpy: the bpy wheel provides it)
import numpy as np  # noqa: E402
from fs_addon_util import REPO, Checks, install_addon  # noqa: E402

c = Checks("addon make cs-face")
tmp, fs = install_addon()
scene = bpy.context.scene
bl = fs.core.blender_logic


def refused(op, **kw):
    """The operator's result and its ERROR report (bpy.ops raises it in background mode)."""
    try:
        return op(**kw), ""
    except RuntimeError as exc:
        return {'CANCELLED'}, str(exc)


def select(obj):
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj


# ---- the character: the goblin, subdivided, a longer nose, scaled, placed
goblin = REPO / "data" / "cartoon" / "goblin" / "face.obj"
c.equal(bpy.ops.facesketch.import_cs_face(filepath=str(goblin)),
        {'FINISHED'}, "import the goblin")
src = scene.facesketch.cartoon_object
src_v = fs.blender_data.mesh_vertices_mm(src.data)
char = src.copy()
char.data = src.data.copy()
char.name = "Character"
scene.collection.objects.link(char)
bm = bmesh.new()
bm.from_mesh(char.data)
bmesh.ops.subdivide_edges(bm, edges=bm.edges[:], cuts=1, use_grid_fill=True)
bmesh.ops.triangulate(bm, faces=bm.faces[:])
tip = np.asarray(bl.model_to_blender(src_v[np.argmax(src_v[:, 2])]))[0]
for v in bm.verts:  # the nose pushed out (model +Z is Blender -Y)
    d = np.asarray(v.co) - tip
    w = max(0.0, 1.0 - (d[0] ** 2 + d[2] ** 2) / 0.02 ** 2)
    if w > 0 and v.co.y < tip[1] + 0.03:
        v.co.y -= 0.35 * w * (tip[1] + 0.03 - v.co.y)
bm.to_mesh(char.data)
bm.free()
char.scale = (1.3, 1.3, 1.3)
char.location = (0.4, 0.1, 0.05)
char.rotation_euler = (0.0, 0.0, 0.05)
c.check(len(char.data.vertices) != 2041, "the character should not be on the template topology")
print(f"character: {len(char.data.vertices)} vertices, {len(char.data.polygons)} faces")
scene.facesketch.cartoon_object = None
bpy.data.objects.remove(src, do_unlink=True)

# ---- landmarks as empties, one moved
select(char)
import time  # noqa: E402

t_place = time.perf_counter()
c.equal(bpy.ops.facesketch.place_cs_face_landmarks(), {'FINISHED'}, "place_cs_face_landmarks")
print(f"place_cs_face_landmarks: {time.perf_counter() - t_place:.2f} s")
coll = bpy.data.collections.get("FaceSketch CS-Face Landmarks")
empties = [o for o in coll.objects if o.type == 'EMPTY'] if coll else []
c.equal(len(empties), 83, "landmark empties (all 83 placed, the unsure ones marked)")
names = {bl.landmark_name(i) for i in range(83)}
c.check(all(e.name.startswith("CS ") and e.name[3:] in names for e in empties),
        f"empty names: {sorted(e.name for e in empties)[:5]}")
c.check("CS nose.tip" in bpy.data.objects, "no 'CS nose.tip' empty")
unsure = [e for e in empties if e.get("fs_unsure")]
c.check(15 <= len(unsure) < 60 and all(e.empty_display_type == 'CUBE' for e in unsure),
        f"{len(unsure)} unsure empties")
print(f"{83 - len(unsure)} sure, {len(unsure)} unsure empties")
# the empties sit on the character's surface (world space, transform applied)
me = char.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh()
co = np.empty(len(me.vertices) * 3, np.float32)
me.vertices.foreach_get("co", co)
mw = np.asarray(char.matrix_world)
world = co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]
char.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh_clear()
gap = (max(np.linalg.norm(world - np.asarray(e.location), axis=1).min() for e in empties)
       if empties else 1)
c.check(gap < 0.004, f"an empty is {gap * 1000:.1f} mm from the character's vertices")
lm = np.asarray(fs.core.wrap.load_model(fs.preferences.model_dir(bpy.context), detector=False)
                .landmark_vertices)
moved = [np.linalg.norm(world[lm[e["fs_index"]]] - np.asarray(e.location)) for e in empties]
print(f"detected empties from the true landmarks: mean {np.mean(moved) * 1000:.1f} mm")
# ---- editing a few empties: only the moved ones are given (full weight), the others stay
# detected (soft). The artist fixes the 5 worst points (onto the character's true landmark: its
# goblin vertex, subdivision keeps the original vertices first) and leaves the rest.
worst = [empties[k] for k in np.argsort(moved)[::-1][:5]]
for e in worst:
    e.location = world[lm[e["fs_index"]]]
print("edited: " + ", ".join(f"{e.name} ({np.sort(moved)[::-1][k] * 1000:.1f} mm)"
                             for k, e in enumerate(worst)))
out_a = tmp / "cs partial"
select(char)
c.equal(bpy.ops.facesketch.make_cs_face_from_selected(directory=str(out_a)), {'FINISHED'},
        "make_cs_face_from_selected with 5 empties edited")
fit_a = out_a / "Character" / "fit.json"
if fit_a.is_file():
    import json

    rep = json.loads(fit_a.read_text())
    c.equal(rep["landmarks"]["source"], "given (5 edited) + detected",
            "landmark source with 5 empties edited")
    # the points used: the sure empties and the moved ones (an unsure one left alone is not)
    used = sorted(int(e["fs_index"]) for e in empties if not e["fs_unsure"] or e in worst)
    res = dict(zip(used, rep["landmark_residual_per_point_mm"]))
    edited = [res[int(e["fs_index"])] for e in worst]
    kept = [r for i, r in res.items() if i not in {int(e["fs_index"]) for e in worst}]
    print(f"5 edited empties: residual mean {np.mean(edited):.2f} max {np.max(edited):.2f} mm; "
          f"{len(kept)} unedited: mean {np.mean(kept):.2f} mm")
    # the edited points are met (given, full weight at every level) ...
    c.check(max(edited) <= 2.0, f"edited empties' residuals {edited}")
    # ... the unedited ones are soft: the surface fit may leave them (with all 83 given at
    # full weight, as before, every residual is well under 1 mm)
    c.check(np.mean(kept) > 2.0 * np.mean(edited) and np.mean(kept) > 0.5,
            f"the unedited empties are held like given ones: mean {np.mean(kept):.2f} mm")
else:
    c.check(False, f"no {fit_a}")
# the artist's touch: every empty moved onto the character's true landmark, so the fit takes
# them all as given points
for e in empties:
    e.location = world[lm[e["fs_index"]]]
# ... and adds the points the detector left out (nose tip, outline...): an empty of the
# collection with the landmark's index as "fs_index"
have = {int(e["fs_index"]) for e in empties}
for i in sorted(set(range(83)) - have):
    e = bpy.data.objects.new(f"CS added {i}", None)
    e.location = world[lm[i]]
    e["fs_index"] = i
    coll.objects.link(e)
print(f"{len(empties)} detected empties, {83 - len(have)} added")
truth_mm = bl.blender_to_model(world[lm])

# ---- make the CS-face
before = set(bpy.data.objects.keys())
out = tmp / "cs faces"
select(char)
c.equal(bpy.ops.facesketch.make_cs_face_from_selected(directory=str(out)), {'FINISHED'},
        "make_cs_face_from_selected")
cs = scene.facesketch.cartoon_object
c.check(cs is not None and cs.name not in before, "no new cartoon object")
c.check((out / "Character" / "face.obj").is_file() and (out / "Character" / "fit.json").is_file(),
        f"no CS-face in {out / 'Character'}")
if (out / "Character" / "fit.json").is_file():  # the fit report: quality and timings
    import json

    rep = json.loads((out / "Character" / "fit.json").read_text())
    c.equal(rep["folded_triangles"], 0, "folded triangles")
    c.equal(rep["landmarks"]["source"], "given", "landmark source (the empties were moved)")
    c.check(rep["landmark_residual_mm"]["max"] <= 2.0,
            f"landmark residual {rep['landmark_residual_mm']}")
    sd = rep["surface_distance_template_to_character_mm"]["covered"]
    c.check(sd["mean"] < 1.0 and sd["p95"] < 3.0, f"surface distance {sd}")
    print(f"wrap in Blender: {rep['timings_ms']}")
if cs is not None:
    c.equal(len(cs.data.vertices), 2041, "CS-face vertices")
    c.check(fs.blender_data.material_image(cs) is not None, "CS-face has no texture image")
    v = fs.blender_data.mesh_vertices_mm(cs.data)

    def nose(p):  # nose tip ahead of the alar base over the eye distance
        iod = np.linalg.norm(p[lm[0:8]].mean(0) - p[lm[8:16]].mean(0))
        return (p[lm[47], 2] - 0.5 * (p[lm[39], 2] + p[lm[43], 2])) / iod

    full = np.zeros((len(src_v), 3))
    full[lm] = truth_mm
    print(f"nose/iod: goblin {nose(src_v):.3f}, character {nose(full):.3f}, wrapped {nose(v):.3f}")
    c.check(nose(full) > 1.15 * nose(src_v), "the character's nose is not longer")
    c.check(abs(nose(v) / nose(full) - 1) < 0.06, f"the wrapped nose {nose(v):.3f} is not the "
                                                  f"character's {nose(full):.3f}")

# ---- a character modelled in millimetres, imported as metres: refused with the size and fix
big = char.copy()
big.data = char.data.copy()
big.name = "Big"
scene.collection.objects.link(big)
big.scale = (1300.0, 1300.0, 1300.0)
bpy.context.view_layer.update()
for op in (bpy.ops.facesketch.place_cs_face_landmarks,
           bpy.ops.facesketch.make_cs_face_from_selected):
    before = set(bpy.data.objects.keys())
    select(big)
    r, msg = refused(op)
    print(f"1000x too big: {msg}")
    c.equal(r, {'CANCELLED'}, f"{op.idname_py()} on a mesh 1000x too big")
    c.check("m wide; a face is about 0.15 m" in msg and "scale it by 0.001" in msg
            and "millimetres" in msg, f"the size refusal: {msg!r}")
    c.equal(set(bpy.data.objects.keys()), before, "objects added by a size refusal")
bpy.data.objects.remove(big, do_unlink=True)

# ---- not a face: Place refuses too ("no frontal face found"), nothing added; a plain cube's
# refusal is in the artist's words
bpy.ops.mesh.primitive_cube_add(size=0.2)
cube = bpy.context.active_object
cube.name = "Plain cube"
bpy.ops.mesh.primitive_cube_add(size=0.2)
sub = bpy.context.active_object
sub.name = "Subdivided cube"
sub.modifiers.new("sub", 'SUBSURF').levels = 3
bpy.ops.mesh.primitive_uv_sphere_add(segments=32, ring_count=16, radius=0.1)
ball = bpy.context.active_object
ball.name = "Ball"
for obj in (cube, sub, ball):
    before = set(bpy.data.objects.keys())
    colls = set(bpy.data.collections.keys())
    select(obj)
    r, msg = refused(bpy.ops.facesketch.place_cs_face_landmarks)
    print(f"{obj.name}: {msg}")
    c.equal(r, {'CANCELLED'}, f"{obj.name}: place_cs_face_landmarks")
    want = "too few faces to be a face" if obj is cube else "no frontal face found"
    c.check(want in msg and "non-degenerate" not in msg, f"{obj.name}: {msg!r}")
    c.equal(set(bpy.data.objects.keys()), before, f"{obj.name}: objects added")
    c.equal(set(bpy.data.collections.keys()), colls, f"{obj.name}: collections added")
for obj in (cube, sub, ball):
    bpy.data.objects.remove(obj, do_unlink=True)

# ---- bad meshes add nothing
bpy.ops.mesh.primitive_uv_sphere_add(segments=48, ring_count=24, radius=0.1)
egg = bpy.context.active_object
egg.name = "Egg"
loose = bpy.data.objects.new("Loose", bpy.data.meshes.new("Loose"))
loose.data.from_pydata([(0, 0, 0), (0.1, 0, 0), (0, 0.1, 0)], [], [])
scene.collection.objects.link(loose)
twins = char.copy()
twins.data = char.data.copy()
twins.name = "Twins"
scene.collection.objects.link(twins)
bm = bmesh.new()
bm.from_mesh(twins.data)
other = bmesh.ops.duplicate(bm, geom=bm.verts[:] + bm.edges[:] + bm.faces[:])
bmesh.ops.translate(bm, verts=[g for g in other["geom"] if isinstance(g, bmesh.types.BMVert)],
                    vec=(0.3, 0.0, 0.0))
bm.to_mesh(twins.data)
bm.free()
for obj, why in ((egg, "no face: the fit folds"), (loose, "no faces"),
                 (twins, "disconnected parts")):
    before = set(bpy.data.objects.keys())
    colls = set(bpy.data.collections.keys())
    select(obj)
    r, msg = refused(bpy.ops.facesketch.make_cs_face_from_selected, directory=str(tmp / "bad"))
    c.equal(r, {'CANCELLED'}, f"{obj.name}: make_cs_face_from_selected")
    c.check(obj.name in msg, f"{obj.name}: the error does not name the mesh: {msg!r}")
    print(f"{obj.name} ({why}): {msg}")
    c.equal(set(bpy.data.objects.keys()), before, f"{obj.name}: objects added")
    if obj is egg:  # the detector finds a (weak) face on the egg; the fit then refuses it
        # ... with Blender's hint (the empties), not the command line's option
        c.check("--landmarks" not in msg and "landmark empties" in msg,
                f"the fold refusal's hint is not Blender's: {msg!r}")
        continue
    r, msg = refused(bpy.ops.facesketch.place_cs_face_landmarks)
    c.equal(r, {'CANCELLED'}, f"{obj.name}: place_cs_face_landmarks")
    c.equal(set(bpy.data.objects.keys()), before, f"{obj.name}: objects added by the landmarks")
    c.equal(set(bpy.data.collections.keys()), colls, f"{obj.name}: collections added")
c.check(not (tmp / "bad").exists() or not any((tmp / "bad").rglob("face.obj")),
        "a refused mesh wrote a CS-face")
# a character facing up (+Z) has no face in the front view: the refusal's hint is Blender's
# (face it toward -Y), not the CLI's frame and --landmarks option
up = char.copy()
up.data = char.data.copy()
up.name = "Character facing up"
scene.collection.objects.link(up)
up.rotation_euler = (-1.5708, 0.0, 0.0)
bpy.context.view_layer.update()
select(up)
before = set(bpy.data.objects.keys())
r, msg = refused(bpy.ops.facesketch.place_cs_face_landmarks)
print(f"facing up: {msg}")
c.equal(r, {'CANCELLED'}, "place_cs_face_landmarks on a character facing up")
c.check("\u2212Y" in msg and "front view" in msg and "--landmarks" not in msg
        and "+Y up" not in msg, f"the refusal's hint is not Blender's: {msg!r}")
c.equal(set(bpy.data.objects.keys()), before, "objects added by a refused placement")
c.finish()
