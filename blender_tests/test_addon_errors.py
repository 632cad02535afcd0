"""Blender scenario: every bad input gives an ERROR report and {'CANCELLED'}, and the scene is
unchanged (object / collection / image / mesh / material counts before and after)."""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
from fs_addon_util import EXAMPLE, MODULE, Checks, counts, install_addon  # noqa: E402

c = Checks("addon errors")
tmp, facesketch = install_addon()


def expect_error(name, call, words=()):
    """Run ``call``; it must cancel, report an ERROR (captured from the operator's report via
    the info log) and leave the scene's datablock counts unchanged."""
    before = counts()
    try:
        r = call()
    except RuntimeError as exc:  # bpy.ops raises RuntimeError for ERROR reports
        msg = str(exc)
        r = {'CANCELLED'}
    else:
        msg = ""
    after = counts()
    c.equal(r, {'CANCELLED'}, f"{name}: result")
    # an ERROR report, or (for a step that cannot run yet) the poll() failure with its reason
    c.check(msg.startswith("Error:") or ".poll()" in msg, f"{name}: no ERROR report ({msg!r})")
    for w in words:
        c.check(w.lower() in msg.lower(), f"{name}: message lacks {w!r}: {msg!r}")
    c.equal(after, before, f"{name}: scene changed (objects, collections, images, meshes, materials)")
    print(f"{name}: {msg.strip()}")


ops = bpy.ops.facesketch
# sketches
text = tmp / "notes.txt"
text.write_text("not an image\n")
fake_png = tmp / "fake.png"
fake_png.write_text("this is text pretending to be a PNG\n")
expect_error("import_sketch(text file)", lambda: ops.import_sketch(filepath=str(text)), ["not an image"])
expect_error("import_sketch(fake png)", lambda: ops.import_sketch(filepath=str(fake_png)), ["fake.png"])
expect_error("import_sketch(missing)", lambda: ops.import_sketch(filepath=str(tmp / "nope.png")),
             ["no such"])
# no sketch yet
expect_error("place_landmarks(no sketch)", lambda: ops.place_landmarks(), ["sketch"])
expect_error("reconstruct(no sketch)", lambda: ops.reconstruct(), ["sketch"])
expect_error("detect_landmarks(no sketch)", lambda: ops.detect_landmarks(), ["sketch"])

c.equal(ops.import_sketch(filepath=str(EXAMPLE / "sketch.png")), {'FINISHED'}, "import_sketch")
# landmark files
doc = json.loads((EXAMPLE / "sketch_landmarks.json").read_text())
bad = dict(doc, points=doc["points"][:82])
f82 = tmp / "lm82.json"
f82.write_text(json.dumps(bad))
expect_error("load_landmarks(82 points)", lambda: ops.load_landmarks(filepath=str(f82)), ["83"])
wrong_size = dict(doc, image={"width": 512, "height": 512})
fws = tmp / "lm512.json"
fws.write_text(json.dumps(wrong_size))
expect_error("load_landmarks(other image size)", lambda: ops.load_landmarks(filepath=str(fws)),
             ["512x512"])
outside = dict(doc, points=[[p[0] + 3000, p[1]] for p in doc["points"]])
fout = tmp / "lm_out.json"
fout.write_text(json.dumps(outside))
expect_error("load_landmarks(outside the sketch)", lambda: ops.load_landmarks(filepath=str(fout)),
             ["outside"])
expect_error("save_landmarks(no landmarks)", lambda: ops.save_landmarks(filepath=str(tmp / "x.json")),
             ["landmarks"])
expect_error("detect_landmarks(from landmarks, none placed)",
             lambda: ops.detect_landmarks(from_landmarks=True), ["place them first"])

c.equal(ops.place_landmarks(), {'FINISHED'}, "place_landmarks")
c.equal(ops.load_landmarks(filepath=str(EXAMPLE / "sketch_landmarks.json")), {'FINISHED'}, "load")

# wrong-topology CS-faces: an OBJ and a Blender mesh
cube_obj = tmp / "cube" / "face.obj"
cube_obj.parent.mkdir()
cube_obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
(cube_obj.parent / "texture.png").write_bytes((EXAMPLE / "sketch.png").read_bytes())
expect_error("import_cs_face(wrong topology)", lambda: ops.import_cs_face(filepath=str(cube_obj)),
             ["topology"])
expect_error("import_cs_face(missing)", lambda: ops.import_cs_face(filepath=str(tmp / "none.obj")))
expect_error("make_cartoon(no cartoon face)", lambda: ops.make_cartoon(), ["cartoon face"])
bpy.ops.mesh.primitive_monkey_add()
monkey = bpy.context.active_object
bpy.context.scene.facesketch.cartoon_object = monkey
expect_error("make_cartoon(wrong topology mesh)", lambda: ops.make_cartoon(), ["topology"])
bpy.context.scene.facesketch.cartoon_object = None

# a model path pointing nowhere (the session cache must not hide it)
prefs = bpy.context.preferences.addons[MODULE].preferences
prefs.model_path = str(tmp / "no_model_here")
expect_error("reconstruct(missing model)", lambda: ops.reconstruct(), ["model bundle", "no_model_here"])
expect_error("new_cs_face(missing model)", lambda: ops.new_cs_face(), ["model bundle"])
prefs.model_path = ""
c.equal(ops.reconstruct(), {'FINISHED'}, "reconstruct with the model back")
c.check(bpy.data.objects.get("FaceSketch Face") is not None, "no face after the final reconstruct")
c.finish()
