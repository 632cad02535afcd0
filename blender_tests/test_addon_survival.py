"""Blender scenario: the session survives what happens to files and data behind its back
(issue 18, item 7), each with a clear report, and Blender keeps working:

* a sketch over the CLI's size limits (> 8192 px per side) is refused before Blender decodes it;
* the sketch image deleted from disk after the import: detection uses the packed pixels, and
  save_landmarks warns instead of writing a path to nothing;
* the landmark collection deleted mid-workflow: reconstruct is greyed out with the reason, the
  handlers do not fail, Place Landmarks makes them again;
* the model file replaced by a crafted one (same size, bytes changed past the header), then
  deleted, while Blender runs: Load Model reports it (or loads it) and Blender survives;
* disable, re-enable and reload of the add-on in one session.
"""

import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import EXAMPLE, MODULE, Checks, counts, install_addon  # noqa: E402

c = Checks("addon survival")
tmp, facesketch = install_addon()
core, ops = facesketch.core, facesketch.operators
op = bpy.ops.facesketch


def run(call):
    try:
        return call(), ""
    except RuntimeError as exc:
        return {'CANCELLED'}, str(exc)


# a sketch too large (as the CLI: detect.MAX_SIDE per side)
big = tmp / "wide.png"
core.images.write_image(np.ones((4, core.detect.MAX_SIDE + 1, 3), np.float32), big)
n0 = counts()
r, msg = run(lambda: op.import_sketch(filepath=str(big)))
c.equal(r, {'CANCELLED'}, "import of an oversized sketch")
c.check("at most" in msg and "8193x4" in msg, f"oversized sketch message: {msg!r}")
c.equal(counts(), n0, "the oversized sketch changed the scene")

# the sketch deleted from disk after the import
sketch = tmp / "sketch_copy.png"
shutil.copyfile(EXAMPLE / "sketch.png", sketch)
c.equal(op.import_sketch(filepath=str(sketch)), {'FINISHED'}, "import_sketch")
sketch.unlink()
r, msg = run(lambda: op.detect_landmarks())
c.equal(r, {'FINISHED'}, f"detect after the sketch file was deleted ({msg})")
out = tmp / "lm.json"
c.equal(op.save_landmarks(filepath=str(out)), {'FINISHED'}, "save_landmarks")
doc = core.landmark_file.read(out)
c.check(doc.image_path is None, f"save_landmarks wrote a path to a deleted sketch: {doc.image_path}")

# the landmark collection deleted mid-workflow
scene = bpy.context.scene
bpy.data.collections.remove(bpy.data.collections["FaceSketch Landmarks"])
bpy.context.view_layer.update()  # the depsgraph handler runs: must not fail
facesketch.handlers.landmarks_changed(scene)
c.check(not op.reconstruct.poll(), "reconstruct not greyed out without landmarks")
r, msg = run(lambda: op.reconstruct())
c.check(r == {'CANCELLED'} and "landmarks" in msg.lower(), f"reconstruct without landmarks: {msg!r}")
c.equal(op.place_landmarks(), {'FINISHED'}, "place_landmarks after the collection was deleted")
c.equal(len(facesketch.scene.landmark_empties(scene)), 83, "landmarks again")
c.equal(op.reconstruct(), {'FINISHED'}, "reconstruct")

# the model replaced (crafted) and deleted while Blender runs
bundle = tmp / "bundle"
shutil.copytree(Path(facesketch.preferences.model_dir()), bundle)
prefs = bpy.context.preferences.addons[MODULE].preferences
prefs.model_path = str(bundle)
c.equal(op.load_model(), {'FINISHED'}, "load_model of the copied bundle")
fsm = bundle / "model.fsm"
data = bytearray(fsm.read_bytes())
rng = np.random.default_rng(7)
for k in rng.integers(4096, len(data), 2000):
    data[int(k)] ^= 0xA5
fsm.write_bytes(bytes(data))
r, msg = run(lambda: op.load_model())
print(f"crafted model: {r} {msg.strip()[:200]}")
c.check(r in ({'FINISHED'}, {'CANCELLED'}), "load_model of a crafted model")
fsm.unlink()
r, msg = run(lambda: op.load_model())
c.check(r == {'CANCELLED'} and "model.fsm" in msg, f"load_model of a deleted model: {msg!r}")
r, msg = run(lambda: op.reconstruct())
c.check(r == {'CANCELLED'} and "model" in msg, f"reconstruct with a deleted model: {msg!r}")
prefs.model_path = ""
c.equal(op.reconstruct(), {'FINISHED'}, "reconstruct with the bundled model again")

# disable, re-enable and reload in one session
bpy.ops.preferences.addon_disable(module=MODULE)
c.check(not hasattr(bpy.types.Scene, "facesketch"), "scene settings left after disable")
bpy.ops.preferences.addon_enable(module=MODULE)
c.check(MODULE in bpy.context.preferences.addons, "re-enable failed")
c.check(bpy.context.scene.facesketch.sketch_object is not None, "scene settings lost on re-enable")
c.equal(op.reconstruct(), {'FINISHED'}, "reconstruct after re-enable")
bpy.ops.preferences.addon_disable(module=MODULE)
bpy.ops.preferences.addon_enable(module=MODULE)
import importlib  # noqa: E402
pkg = importlib.import_module(MODULE)
pkg.unregister()
for m in [k for k in sys.modules if k.startswith(MODULE)]:
    importlib.reload(sys.modules[m])
pkg.register()
c.equal(op.place_landmarks(), {'FINISHED'}, "place_landmarks after a reload")
c.equal(op.reconstruct(), {'FINISHED'}, "reconstruct after a reload")
c.equal(len(bpy.app.handlers.load_post) - sum(1 for h in bpy.app.handlers.load_post
                                               if h.__name__ != "on_load_post"),
        1, "load_post handlers after a reload")
c.finish()
