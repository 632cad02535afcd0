"""Blender scenario: automatic landmark detection from the installed add-on.

import_sketch(example) -> detect_landmarks() with no empties: 83 empties created on the detected
points (saved with save_landmarks and compared with the example's true landmarks: mean error
< 5 % of the inter-ocular distance), the confidence shown in the scene settings -> the empties
dragged off by 15 px and detect_landmarks(from_landmarks=True) pulls them back -> reconstruct
from the detected points. First of all a blank sketch is refused with an ERROR report; the
example is imported from a copy that is then overwritten on disk (detection uses the pixels
Blender shows).
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import EXAMPLE, Checks, install_addon  # noqa: E402

c = Checks("addon detect")
tmp, facesketch = install_addon()
scene = bpy.context.scene
ops = bpy.ops.facesketch
truth = np.array(json.loads((EXAMPLE / "sketch_landmarks.json").read_text())["points"], float)
iod = float(np.linalg.norm(truth[0:8].mean(0) - truth[8:16].mean(0)))


def scene_points(name):
    f = tmp / f"{name}.json"
    c.equal(ops.save_landmarks(filepath=str(f)), {'FINISHED'}, f"save_landmarks ({name})")
    return np.array(json.loads(f.read_text())["points"], float)


def error(points):
    return float(np.linalg.norm(points - truth, axis=1).mean() / iod)


# a blank sketch first: ERROR, CANCELLED, no empties made
blank = tmp / "blank.png"
img = bpy.data.images.new("blank", 256, 256)
img.pixels.foreach_set(np.ones(256 * 256 * 4, np.float32))
img.filepath_raw = str(blank)
img.file_format = 'PNG'
img.save()
bpy.data.images.remove(img)
c.equal(ops.import_sketch(filepath=str(blank)), {'FINISHED'}, "import_sketch(blank)")
try:
    r = ops.detect_landmarks()
    msg = ""
except RuntimeError as exc:
    r, msg = {'CANCELLED'}, str(exc)
c.equal(r, {'CANCELLED'}, "detect_landmarks(blank)")
c.check("blank" in msg, f"no 'blank' in the error: {msg!r}")
c.check(bpy.data.collections.get("FaceSketch Landmarks") is None, "a failed detection made empties")
# a copy of the example, overwritten on disk after the import: detection reads the pixels
# Blender shows, not whatever the file holds now
copy = tmp / "sketch_copy.png"
copy.write_bytes((EXAMPLE / "sketch.png").read_bytes())
c.equal(ops.import_sketch(filepath=str(copy)), {'FINISHED'}, "import_sketch")
copy.write_bytes(blank.read_bytes())
c.equal(scene.facesketch.detection_confidence, -1.0, "no detection yet")
c.equal(ops.detect_landmarks(), {'FINISHED'}, "detect_landmarks")
coll = bpy.data.collections.get("FaceSketch Landmarks")
c.check(coll is not None and len(coll.objects) == 83, "detect_landmarks made the 83 empties")
found = scene_points("detected")
e1 = error(found)
print(f"detected: mean error {100 * e1:.2f}% of the inter-ocular distance, confidence "
      f"{scene.facesketch.detection_confidence:.2f}")
c.check(e1 < 0.05, f"detection error {100 * e1:.2f}% >= 5% of the inter-ocular distance")
c.check(scene.facesketch.detection_confidence >= 0.75,
        f"confidence {scene.facesketch.detection_confidence:.2f} < 0.75")

# drag every empty 15 px right and 10 px down, then refine from there
empties = sorted(coll.objects, key=lambda o: o["fs_index"])
sketch = scene.facesketch.sketch_object
px_to_local = float(sketch.empty_display_size) / max(sketch.data.size)
for o in empties:
    o.location.x += 15 * px_to_local
    o.location.y -= 10 * px_to_local
moved = scene_points("moved")
c.check(error(moved) > e1 + 0.03, f"the drag did not move the points ({100 * error(moved):.2f}%)")
c.equal(ops.detect_landmarks(from_landmarks=True), {'FINISHED'}, "detect_landmarks(from_landmarks)")
e2 = error(scene_points("refined"))
print(f"refined from the dragged empties: {100 * e2:.2f}%")
c.check(e2 < 0.05, f"refined error {100 * e2:.2f}% >= 5%")

c.equal(ops.reconstruct(), {'FINISHED'}, "reconstruct from the detected landmarks")
face = bpy.data.objects.get("FaceSketch Face")
c.check(face is not None and len(face.data.vertices) == 2041, "FaceSketch Face")

c.finish()
