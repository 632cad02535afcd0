"""Blender scenario: the cartoon style library and several styles at once (issue 17).

A designer's folder (Preferences > Cartoon face folders) with two CS-faces of their own: both
appear with the six bundled styles in the Cartoon panel's list (the style list and the
bundled-face menu). Blend styles with elf 0.3 + a designer's style 0.4: FaceSketch Cartoon is
the core's several-CS-face Eq. 5 solve (cartoon.blend_surface) of the same landmarks. Weights
summing over 1 are refused with a message and leave the cartoon as it was; 0.6 + 0.4 (over 1 in
float32) is accepted. An edited style texture is read again; an unreadable designer folder is
named, not raised; a '//' folder is relative to the .blend file. The one-object
settings (cartoon_object, cartoon_weight) work as before when Blend styles is off.
"""

import os
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import REPO, Checks, Recorder, install_addon, reconstruct_example  # noqa: E402

c = Checks("addon cartoon styles")
tmp, fs = install_addon()
scene = bpy.context.scene
s = scene.facesketch
lib = tmp / "my styles"
for name, src in (("robot", "toon"), ("ogre", "goblin")):
    shutil.copytree(REPO / "data" / "cartoon" / src, lib / name)
# a designer's face: the toon pushed forward at the top (a shape of its own)
v = (lib / "robot" / "face.obj").read_text().splitlines()
out = []
for line in v:
    if line.startswith("v "):
        x, y, z = (float(t) for t in line.split()[1:4])
        z += 0.08 * max(y, 0.0)
        line = f"v {x:.6f} {y:.6f} {z:.6f}"
    out.append(line)
(lib / "robot" / "face.obj").write_text("\n".join(out) + "\n")
prefs = fs.preferences.get(bpy.context)
prefs.cs_face_folders = f"{tmp / 'missing'};{lib}"

reconstruct_example(c)
s.cartoon_use_styles = True  # its update lists the library
names = [st.name for st in s.cartoon_styles]
print(f"styles: {names}")
bundled = [n for n, _p in fs.core.session.Session.bundled_cs_faces()]  # the extension's own
c.check(len(bundled) >= 6, f"bundled styles {bundled}")
for n in bundled:
    c.check(n.capitalize() in names, f"bundled style {n} not listed")
c.check(any(n.startswith("robot") for n in names) and any(n.startswith("ogre") for n in names),
        f"the designer's styles are not listed: {names}")
import importlib  # noqa: E402

props = importlib.import_module(fs.package.__name__ + ".properties")
items = [i[0] for i in props._bundled_items(s, bpy.context)]
# A redraw lists the menu again without reading any OBJ/MTL (cached by folders and mtimes).
from facesketch.core import cartoon  # noqa: E402

read = []
real_texture_beside = cartoon.texture_beside
cartoon.texture_beside = lambda p: read.append(p) or real_texture_beside(p)
try:
    again = [i[0] for i in props._bundled_items(s, bpy.context)]
    again = [i[0] for i in props._bundled_items(s, bpy.context)]
finally:
    cartoon.texture_beside = real_texture_beside
c.equal(again, items, "the CS-face menu on a redraw")
c.equal(read, [], "a redraw of the CS-face menu read CS-face files")
c.check(any(str(lib / "robot") in i for i in items), f"robot not in the CS-face menu {items}")
robot_id = next((i for i in items if str(lib / "robot") in i), None)
if robot_id is not None:
    s.bundled_cs_face = robot_id
    c.equal(bpy.ops.facesketch.import_bundled_cs_face(), {'FINISHED'}, "import the designer's robot")
    c.check(bpy.data.objects.get("CS-Face robot") is not None, "no CS-Face robot object")

idx = {st.name: st for st in s.cartoon_styles}
robot = next(st for st in s.cartoon_styles if st.name.startswith("robot"))
idx["Elf"].weight = 0.3
robot.weight = 0.4
s.cartoon_mode, s.cartoon_color = "BLEND", "HSV"
c.equal(bpy.ops.facesketch.make_cartoon(), {'FINISHED'}, "make_cartoon (elf 0.3 + robot 0.4)")
toon = bpy.data.objects.get("FaceSketch Cartoon")
if c.check(toon is not None, "no FaceSketch Cartoon"):
    got = fs.blender_data.mesh_vertices_mm(toon.data)
    rec = fs.scene.reconstructor(bpy.context)
    from facesketch.core import cartoon

    sess = fs.core.session.get()
    lf = fs.scene.scene_landmark_file(scene)
    st = fs.scene.settings_of(scene)
    lm3 = np.asarray(rec.sized_landmarks3d(lf, st)[1])  # the size prior applied, as Reconstruct
    faces = [(cartoon.load_cs_face(idx["Elf"].path, rec.triangles, rec.fs), 0.3),
             (cartoon.load_cs_face(lib / "robot" / "face.obj", rec.triangles, rec.fs), 0.4)]
    ref, _ = cartoon.blend_surface(rec, faces, lm3, "blend", st)
    err = np.linalg.norm(got - ref, axis=1).max()
    print(f"multi-style cartoon vs core blend_surface: max {err:.5f} mm")
    c.check(err < 1e-3, f"the cartoon is {err:.4f} mm from the core's blend")
    elf_only, _ = cartoon.blend_surface(rec, faces[:1], lm3, "blend", st)
    c.check(np.linalg.norm(got - elf_only, axis=1).max() > 1.0, "the robot style had no effect")
    before = got.copy()



panels = importlib.import_module(fs.package.__name__ + ".panels")
log = []
panels.FACESKETCH_PT_cartoon.draw(type("P", (), {"layout": Recorder(log)})(), bpy.context)
print(f"Cartoon panel: {log}")
c.check(("template_list", "cartoon_styles") in log, "the panel shows no style list")
c.check(("label", "weights sum to 0.70") in log, "the panel does not show the weights' sum")
c.check(("prop", "cartoon_weight") not in log and ("prop", "cartoon_as_shape_key") in log,
        "the one-object weight shown with Blend styles, or no slider option")
row = []
panels.FACESKETCH_UL_cartoon_styles.draw_item(None, bpy.context, Recorder(row), s, robot, 0, s,
                                              "cartoon_styles_index")
c.check(("prop", "weight") in row, f"a style row has no weight: {row}")

idx["Elf"].weight = 0.7
try:
    r = bpy.ops.facesketch.make_cartoon()
except RuntimeError as exc:  # the operator's ERROR report
    r = str(exc)
print(f"weights 0.7 + 0.4: {r}")
c.check(r != {'FINISHED'} and "sum to 1.10" in str(r), f"weights summing to 1.1: {r}")
if toon is not None:
    c.check(np.abs(fs.blender_data.mesh_vertices_mm(toon.data) - before).max() < 1e-6,
            "a refused blend changed the cartoon")

# Weights summing to 1 in float32 (Blender's FloatProperty): 0.6 + 0.4 is 1.0000000298.
idx["Elf"].weight, robot.weight = 0.6, 0.4
print(f"0.6 + 0.4 as stored: {idx['Elf'].weight + robot.weight!r}")
c.check(idx["Elf"].weight + robot.weight > 1.0, "the float32 sum is not above 1 (test is moot)")
try:
    r = bpy.ops.facesketch.make_cartoon()
except RuntimeError as exc:
    r = str(exc)
c.equal(r, {'FINISHED'}, "make_cartoon with weights 0.6 + 0.4")
log = []
panels.FACESKETCH_PT_cartoon.draw(type("P", (), {"layout": Recorder(log)})(), bpy.context)
c.check(("label", "weights sum to 1.00") in log, f"the panel flags 0.6 + 0.4: {log}")

# An edited texture.png is read again (the cache is keyed on face.obj and its texture).
styles = importlib.import_module(fs.package.__name__ + ".cartoon_styles")
rob = lib / "robot" / "face.obj"
rec = fs.scene.reconstructor(bpy.context)
first = styles.load(rob, rec).texture.copy()
tex = cartoon.texture_beside(rob)
fs.core.images.write_image(1.0 - np.asarray(fs.core.images.read_image(tex))[..., :3], tex)
st = tex.stat()
os.utime(tex, ns=(st.st_atime_ns, st.st_mtime_ns + 2_000_000_000))
again = styles.load(rob, rec).texture
c.check(np.abs(again - (1.0 - first)).max() < 2.0 / 255, "an edited style texture is not reloaded")

# A designer folder that cannot be read (tests run as root: listing it is made to fail) is
# named in Refresh's warning; turning Blend styles on does not raise.
import pathlib  # noqa: E402

locked = tmp / "locked styles"
shutil.copytree(REPO / "data" / "cartoon" / "toon", locked / "fox")
real_iterdir = pathlib.Path.iterdir


def _iterdir(self):
    if self == locked:
        raise PermissionError(13, "Permission denied", str(self))
    return real_iterdir(self)


pathlib.Path.iterdir = _iterdir
try:
    prefs.cs_face_folders = f"{locked};{lib}"
    s.cartoon_use_styles = False
    s.cartoon_use_styles = True  # the update callback lists the library: no exception
    c.check(any(st.name.startswith("robot") for st in s.cartoon_styles)
            and not any(st.name.startswith("fox") for st in s.cartoon_styles),
            f"styles with a locked folder: {[st.name for st in s.cartoon_styles]}")
    problems = styles.refresh(scene, bpy.context)
    c.check(len(problems) == 1 and str(locked) in problems[0], f"problems: {problems}")
    c.equal(bpy.ops.facesketch.refresh_cartoon_styles(), {'FINISHED'}, "Refresh (a folder locked)")
finally:
    pathlib.Path.iterdir = real_iterdir

# A '//' folder is relative to the saved .blend file.
bpy.ops.wm.save_as_mainfile(filepath=str(tmp / "styles.blend"))
prefs.cs_face_folders = "//my styles"
c.equal(styles.designer_folders(bpy.context), [str(lib)], "the '//' folder")
c.check(any(str(lib / "robot") in i[0] for i in props._bundled_items(s, bpy.context)),
        "a '//' folder's styles are not in the CS-face menu")
prefs.cs_face_folders = f"{tmp / 'missing'};{lib}"

# One object, as before (INTERFACE.md's settings).
s.cartoon_use_styles = False
c.equal(bpy.ops.facesketch.import_cs_face(filepath=str(REPO / "data" / "cartoon" / "toon" / "face.obj")),
        {'FINISHED'}, "import_cs_face")
s.cartoon_weight = 0.6
c.equal(bpy.ops.facesketch.make_cartoon(), {'FINISHED'}, "make_cartoon (one cartoon_object)")
toon = bpy.data.objects.get("FaceSketch Cartoon")
c.check(toon is not None and fs.core.session.get() is not None, "no cartoon from cartoon_object")
c.finish()
