"""Blender scenario: a corrupted .blend reopened (issue 18, item 7).

A .blend saved mid-workflow (landmarks, the face, Live update on) is damaged in the ways a disk,
a sync tool or a crashed save damages files: cut in half, bytes flipped in its middle, cut to its
header, emptied, and replaced by random bytes. Opening each must end as Blender's own report or
a partial file, never a crash, and FaceSketch's load_post handler and its live-update timer must
not fail on whatever Blender kept. Afterwards Blender and FaceSketch keep working: the intact file
reopens with its face, and a moved landmark still re-solves the face.
"""

import contextlib
import io
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import Checks, install_addon, reconstruct_example  # noqa: E402

c = Checks("addon corrupt blend")
tmp, facesketch = install_addon()
core, handlers, ops = facesketch.core, facesketch.handlers, facesketch.operators
FACE = core.blender_logic.FACE_OBJECT

reconstruct_example(c)
bpy.context.scene.facesketch.live_update = True
good = tmp / "good.blend"
bpy.ops.wm.save_as_mainfile(filepath=str(good))
data = good.read_bytes()
c.check(len(data) > 100_000, f"the saved .blend is {len(data)} bytes")

flipped = bytearray(data)
mid = len(flipped) // 2
for k in range(mid, mid + 4096):
    flipped[k] ^= 0x5A
damaged = {
    "cut in half": data[: len(data) // 2],
    "bytes flipped in the middle": bytes(flipped),
    "only the header": data[:12],
    "empty": b"",
    "random bytes": np.random.default_rng(7).integers(0, 256, 65536, dtype=np.uint8).tobytes(),
}


def world(obj):
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", co)
    mw = np.array(obj.matrix_world)
    return co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]


def live_move():
    """Move one landmark and run the live-update step by hand (timers do not fire in
    background mode); returns how far the face moved, in mm (None without a face)."""
    scene = bpy.context.scene
    obj = bpy.data.objects.get(FACE)
    empties = facesketch.scene.landmark_empties(scene, required=False)
    if obj is None or empties is None:
        return None
    co0 = world(obj)
    i = [o["fs_name"] for o in empties].index("mouth_0")
    empties[i].location.x -= 0.01
    bpy.context.view_layer.update()
    sess = core.session.get()
    if not sess.throttle.pending:
        handlers.landmarks_changed(scene)
    sess.throttle.last_run = -1e9
    handlers.live_step()
    return float(np.linalg.norm(world(obj) - co0, axis=1).max() * 1000.0)


for what, blob in damaged.items():
    path = tmp / f"damaged_{len(blob)}.blend"
    path.write_bytes(blob)
    core.session.reset()  # as in a new session: the handler must cope with what it finds
    try:
        r = bpy.ops.wm.open_mainfile(filepath=str(path))
        outcome = f"opened ({r}), partial"
    except RuntimeError as exc:
        outcome = f"refused: {str(exc).strip().splitlines()[-1][:120]}"
    print(f"{what} ({len(blob)} bytes): {outcome}")
    # whatever Blender kept, FaceSketch's handlers, its re-arm timer and live update must not
    # fail (the handlers print and swallow their errors: look for those lines)
    log = io.StringIO()
    try:
        with contextlib.redirect_stdout(log):
            handlers.on_load_post(None)
            handlers.rearm_step()
            live_move()
    except Exception as exc:  # noqa: BLE001 - any escape is the failure this test looks for
        c.check(False, f"{what}: live update failed on what Blender kept: {exc!r}")
    print(log.getvalue(), end="")
    bad = [ln for ln in log.getvalue().splitlines() if any(
        k in ln for k in ("load_post:", "after loading:", "landmark handler:", "live update:", "Traceback"))]
    c.check(not bad, f"{what}: FaceSketch's handlers failed: {bad}")
    s = bpy.context.scene.facesketch
    c.check(s.skin_tone in range(10), f"{what}: scene settings unreadable")
    c.equal(bpy.ops.mesh.primitive_cube_add(), {'FINISHED'}, f"{what}: Blender still adds a cube")
    try:
        bpy.ops.facesketch.place_landmarks()
    except RuntimeError as exc:  # a report is fine (e.g. no sketch in a partial file)
        print(f"{what}: place_landmarks reported: {str(exc).strip()[:120]}")

# the intact file still opens, with its face, and live update works after it
core.session.reset()
c.equal(bpy.ops.wm.open_mainfile(filepath=str(good)), {'FINISHED'}, "reopening the intact .blend")
c.check(bpy.data.objects.get(FACE) is not None, "the face is missing from the intact .blend")
c.check(bpy.context.scene.facesketch.live_update, "live_update lost in the intact .blend")
moved = live_move()
print(f"after the damaged files, a landmark move moved the face by up to {moved} mm")
c.check(moved is not None and moved > 1.0, f"live update dead after the damaged files: {moved}")
c.check(os.path.getsize(good) == len(data), "the intact .blend was changed")
c.finish()
