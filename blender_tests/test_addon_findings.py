"""Blender scenario: the artist's findings after issue 12's trips, one section each.

a importing a second sketch says what happens to the landmarks of the first: reset to the
  average face on the new sketch (WARNING), or kept with Keep landmarks (WARNING);
b the OBJ export writes the face's and the cartoon's textures beside the OBJ and the MTL points
  at them: the exported OBJ opens with its textures;
c Place Landmarks then Refine ends on the drawn face (not ~80 px off): far landmarks are moved
  onto the face in the ink first; landmarks already close are refined as they are;
d set_skin_tone(index=12) is an ERROR naming 12 and the range 0..9, not a silent clamp;
e the cartoon face's picker accepts only meshes on the face's topology, and Make Cartoon with an
  empty says what is wrong and what to do;
f the truncated-bundle error gives its remedy ("reinstall") once;
g a blend-relative model path (//model) in the preferences is the .blend's folder.

Every section runs even when an earlier one failed (each failure is its own FAIL line).
"""

import ctypes
import os
import shutil
import sys
import tempfile
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import EXAMPLE, MODULE, REPO, Checks, install_addon, reconstruct_example  # noqa: E402

c = Checks("addon findings")
tmp, fs = install_addon()
core, ops = fs.core, fs.operators
bl = core.blender_logic
op = bpy.ops.facesketch
scene = bpy.context.scene
s = scene.facesketch
_libc = ctypes.CDLL(None)


def run(call):
    """(result, what it printed and raised): Blender prints INFO/WARNING reports on stdout from
    C, so stdout is captured at the file-descriptor level."""
    sys.stdout.flush()
    _libc.fflush(None)
    saved = os.dup(1)
    with tempfile.TemporaryFile() as f:
        os.dup2(f.fileno(), 1)
        try:
            try:
                r, err = call(), ""
            except (RuntimeError, TypeError) as exc:
                r, err = {'CANCELLED'}, str(exc)
        finally:
            sys.stdout.flush()
            _libc.fflush(None)
            os.dup2(saved, 1)
            os.close(saved)
        f.seek(0)
        out = f.read().decode("utf-8", "replace")
    print(out, end="", flush=True)
    return r, out + err


def section(name, fn):
    print(f"--- {name}", flush=True)
    try:
        fn()
    except Exception as exc:  # noqa: BLE001 - one section's crash is that section's failure
        traceback.print_exc()
        c.check(False, f"{name}: {type(exc).__name__}: {exc}")


def pixels():
    """The landmark empties' pixels on the current sketch (83 x 2)."""
    return fs.scene.scene_landmark_file(scene).points


def mean_placement():
    rec = fs.scene.reconstructor(bpy.context)
    plane = fs.scene.sketch_plane(fs.scene.sketch_object(scene))
    mean = rec.landmark_prior_mean(fs.scene.settings_of(scene)).reshape(83, 3)
    return bl.initial_landmarks_px(mean, plane.width, plane.height)


truth = core.landmark_file.read(EXAMPLE / "sketch_landmarks.json").points
reconstruct_example(c)


# ---- a: a second sketch
def second_sketch():
    before = pixels()
    other = EXAMPLE / "heldout_sketches" / "mh2_001_v0.png"
    r, msg = run(lambda: op.import_sketch(filepath=str(other)))
    c.equal(r, {'FINISHED'}, "a: import of a second sketch")
    c.check("previous sketch" in msg and "reset" in msg,
            f"a: nothing says what happened to the first sketch's landmarks: {msg!r}")
    now = pixels()
    c.check(np.abs(now - mean_placement()).max() < 0.05,
            f"a: the landmarks were not reset to the average face on the new sketch (max "
            f"{np.abs(now - mean_placement()).max():.1f} px off)")
    c.check(np.abs(now - before).max() > 1.0, "a: the first sketch's landmarks were kept silently")
    # Keep landmarks: back to the first sketch, keeping these
    r, msg = run(lambda: op.import_sketch(filepath=str(EXAMPLE / "sketch.png"), keep_landmarks=True))
    c.equal(r, {'FINISHED'}, "a: import with keep_landmarks")
    c.check("kept" in msg, f"a: Keep landmarks does not say the landmarks were kept: {msg!r}")
    kept = fs.scene.empties_local(fs.scene.landmark_empties(scene))
    r, msg = run(lambda: op.import_sketch(filepath=str(EXAMPLE / "sketch.png")))
    c.check("previous sketch" not in msg, f"a: re-importing the same sketch reset: {msg!r}")
    c.check(np.abs(fs.scene.empties_local(fs.scene.landmark_empties(scene)) - kept).max() < 1e-9,
            "a: re-importing the same sketch moved the landmarks")


section("a second sketch", second_sketch)


# ---- c: Place Landmarks, then Refine
def place_then_refine():
    c.equal(op.import_sketch(filepath=str(EXAMPLE / "sketch.png")), {'FINISHED'}, "c: import")
    c.equal(op.place_landmarks(), {'FINISHED'}, "c: place_landmarks")
    placed = np.median(np.linalg.norm(pixels() - truth, axis=1))
    r, msg = run(lambda: op.detect_landmarks(from_landmarks=True))
    c.equal(r, {'FINISHED'}, f"c: Refine after Place Landmarks ({msg.strip()[-200:]})")
    err = np.median(np.linalg.norm(pixels() - truth, axis=1))
    print(f"c: Place Landmarks {placed:.1f} px from the drawn landmarks (median), after Refine "
          f"{err:.1f} px; confidence {s.detection_confidence:.2f}")
    c.check(err < 10.0, f"c: Refine after Place Landmarks ends {err:.1f} px off (median)")
    c.check(s.detection_confidence >= bl.LOW_CONFIDENCE,
            f"c: Refine after Place Landmarks has a low confidence {s.detection_confidence:.2f}")
    # landmarks already close (the drawn ones moved by 15 px) are refined as they are
    empties = fs.scene.landmark_empties(scene)
    fs.scene.set_landmarks_px(scene, fs.scene.sketch_object(scene), empties, truth + [15.0, 0.0])
    r, msg = run(lambda: op.detect_landmarks(from_landmarks=True))
    c.equal(r, {'FINISHED'}, "c: Refine of close landmarks")
    c.check("moved onto it" not in msg, f"c: close landmarks were moved first: {msg!r}")
    err = np.median(np.linalg.norm(pixels() - truth, axis=1))
    c.check(err < 10.0, f"c: Refine of close landmarks ends {err:.1f} px off")


section("place then refine", place_then_refine)


# ---- d: a skin tone that does not exist
def skin_tone():
    s.skin_tone = 4
    for bad in (12, -1):
        r, msg = run(lambda: op.set_skin_tone(index=bad))
        c.equal(r, {'CANCELLED'}, f"d: set_skin_tone(index={bad})")
        c.check(str(bad) in msg and "0..9" in msg and "Error" in msg,
                f"d: set_skin_tone(index={bad}) does not name the value and 0..9: {msg!r}")
        c.equal(s.skin_tone, 4, f"d: set_skin_tone(index={bad}) changed the tone")
    c.equal(op.set_skin_tone(index=9), {'FINISHED'}, "d: set_skin_tone(index=9)")
    c.equal(s.skin_tone, 9, "d: skin tone 9")
    s.skin_tone = 0


section("skin tone", skin_tone)


# ---- e: the cartoon face's picker and Make Cartoon with an empty
def cartoon_object():
    c.equal(op.load_landmarks(filepath=str(EXAMPLE / "sketch_landmarks.json")), {'FINISHED'},
            "e: load_landmarks")
    c.equal(op.reconstruct(), {'FINISHED'}, "e: reconstruct")
    c.equal(op.import_cs_face(filepath=str(REPO / "data" / "cartoon" / "toon" / "face.obj")),
            {'FINISHED'}, "e: import_cs_face")
    cs = s.cartoon_object
    empty = bpy.data.objects.new("Empty", None)
    scene.collection.objects.link(empty)
    mesh = bpy.data.meshes.new("Plane")
    mesh.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
    plane = bpy.data.objects.new("Plane", mesh)
    scene.collection.objects.link(plane)
    poll = type(s).__annotations__["cartoon_object"].keywords.get("poll")
    c.check(poll is not None, "e: the cartoon face's PointerProperty has no poll")
    if poll is not None:
        c.check(not poll(s, empty), "e: an empty can be picked as the cartoon face")
        c.check(not poll(s, plane), "e: a mesh not on the face's topology can be picked")
        c.check(poll(s, cs), "e: the imported cartoon face cannot be picked")
    s.cartoon_object = empty  # Python assignment bypasses the picker's poll
    c.check(not op.make_cartoon.poll(), "e: Make Cartoon not greyed out with an empty")
    r, msg = run(lambda: op.make_cartoon())
    c.equal(r, {'CANCELLED'}, "e: make_cartoon with an empty")
    c.check("'Empty'" in msg and "not a mesh" in msg and "Import or New" in msg,
            f"e: Make Cartoon with an empty does not say what is wrong and what to do: {msg!r}")
    s.cartoon_object = cs
    c.check(op.make_cartoon.poll(), "e: Make Cartoon greyed out with a cartoon face")
    c.equal(op.make_cartoon(), {'FINISHED'}, "e: make_cartoon")


section("cartoon object", cartoon_object)


# ---- b: OBJ export keeps the textures
def obj_export():
    out = tmp / "obj_out"
    out.mkdir()
    objs = [bpy.data.objects.get(n) for n in (bl.FACE_OBJECT, bl.CARTOON_OBJECT)]
    c.check(all(o is not None for o in objs), "b: no face and cartoon to export")
    r, msg = run(lambda: op.export_face(filepath=str(out / "face.obj"), format='OBJ'))
    c.equal(r, {'FINISHED'}, "b: export_face OBJ")
    mtl = (out / "face.mtl").read_text()
    maps = [ln.split(maxsplit=1)[1] for ln in mtl.splitlines() if ln.startswith("map_Kd")]
    print(f"b: {sorted(os.listdir(out))}, map_Kd {maps}")
    c.equal(len(maps), 2, "b: map_Kd lines in the MTL (face, cartoon)")
    for m in maps:
        c.check((out / m).is_file(), f"b: the MTL names {m}, which is not beside the OBJ")
    # the OBJ opens with its textures
    n0 = set(bpy.data.objects)
    c.equal(bpy.ops.wm.obj_import(filepath=str(out / "face.obj")), {'FINISHED'}, "b: obj_import")
    new = [o for o in bpy.data.objects if o not in n0 and o.type == 'MESH']
    c.equal(len(new), 2, "b: objects imported from the OBJ")
    size = tuple(bpy.data.images[bl.FACE_OBJECT + " Texture"].size)
    for o in new:
        im = fs.blender_data.material_image(o)
        c.check(im is not None and tuple(im.size) == size,
                f"b: {o.name} opened without its texture ({im and tuple(im.size)})")
    ours = [fs.blender_data.image_to_array(bpy.data.images[n + " Texture"])
            for n in (bl.FACE_OBJECT, bl.CARTOON_OBJECT)]
    for o in new:
        im = fs.blender_data.material_image(o)
        if im is not None and tuple(im.size) == size:
            d = min(float(np.abs(fs.blender_data.image_to_array(im) - t).mean()) for t in ours)
            c.check(d < 1.0 / 255, f"b: {o.name}'s texture is not the face's or the cartoon's "
                                   f"(mean difference {d:.4f})")
    for o in new:
        bpy.data.objects.remove(o)


section("obj export", obj_export)


# ---- g: a blend-relative model path
prefs = bpy.context.preferences.addons[MODULE].preferences
proj = tmp / "project"
proj.mkdir()
shutil.copytree(Path(fs.preferences.model_dir()), proj / "model")


def blend_relative():
    bpy.ops.wm.save_as_mainfile(filepath=str(proj / "scene.blend"))
    prefs.model_path = "//model"
    core.session.reset()
    r, msg = run(lambda: op.load_model())
    c.equal(r, {'FINISHED'}, f"g: load_model with //model ({msg.strip()[-200:]})")
    f = core.session.get()._rec_file
    c.check(f is not None and Path(f[0]).resolve().is_relative_to((proj / "model").resolve()),
            f"g: //model did not load the .blend folder's model: {f and f[0]}")


section("blend-relative model path", blend_relative)


# ---- f: the truncated-bundle message
def truncated():
    prefs.model_path = str(proj / "model")
    fsm = proj / "model" / "model.fsm"
    good = fsm.read_bytes()
    fsm.write_bytes(good[: len(good) // 3])
    core.session.reset()
    r, msg = run(lambda: op.reconstruct())
    err = [ln for ln in msg.splitlines() if "Error" in ln]
    print(f"f: {err[-1] if err else msg!r}")
    c.equal(r, {'CANCELLED'}, "f: reconstruct with a truncated bundle")
    text = err[-1] if err else msg
    c.check("model.fsm" in text and "truncated" in text, f"f: the message does not name it: {text!r}")
    c.equal(text.lower().count("reinstall"), 1, f"f: 'reinstall' in {text!r}")
    fsm.write_bytes(good)
    prefs.model_path = ""
    core.session.reset()


section("truncated bundle", truncated)
c.finish()
