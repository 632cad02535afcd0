"""Blender scenario: live update after reopening a .blend, and the cartoon following it
(issue 12, trips 7 and 9).

A .blend saved with Live update on is reopened in a new session (the session cache dropped):
a moved landmark must still re-solve the face (the model is loaded again on load_post or on
the first move), and the panel's status must not claim all is well before. Then the cartoon
made from the face follows it once the drag ends.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import REPO, Checks, install_addon, reconstruct_example  # noqa: E402

c = Checks("addon live reopen")
tmp, facesketch = install_addon()
core, handlers, ops = facesketch.core, facesketch.handlers, facesketch.operators
reconstruct_example(c)
c.equal(bpy.ops.facesketch.import_cs_face(filepath=str(REPO / "data" / "cartoon" / "toon" / "face.obj")),
        {'FINISHED'}, "import_cs_face")
c.equal(bpy.ops.facesketch.make_cartoon(), {'FINISHED'}, "make_cartoon")
bpy.context.scene.facesketch.live_update = True
bpy.context.scene.facesketch.cartoon_follows = True  # off by default: ~2 s per drag end
blend = tmp / "live.blend"
bpy.ops.wm.save_as_mainfile(filepath=str(blend))
core.session.reset()  # a new Blender session: nothing cached
bpy.ops.wm.open_mainfile(filepath=str(blend))
scene = bpy.context.scene
c.check(scene.facesketch.live_update, "live_update lost")
sess = core.session.get()


def world(name):
    o = bpy.data.objects[name]
    co = np.empty(len(o.data.vertices) * 3, np.float32)
    o.data.vertices.foreach_get("co", co)
    mw = np.array(o.matrix_world)
    return co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]


face0, toon0 = world("FaceSketch Face"), world("FaceSketch Cartoon")
empties = facesketch.scene.landmark_empties(scene)
i = [o["fs_name"] for o in empties].index("mouth_0")
empties[i].location.x -= 0.012
bpy.context.view_layer.update()
if not sess.throttle.pending:
    handlers.landmarks_changed(scene)
c.check(sess.throttle.pending, "the move did not request a re-solve after reopening")
sess.throttle.last_run = -1e9
handlers.live_step()
face1 = world("FaceSketch Face")
d = np.linalg.norm(face1 - face0, axis=1)
print(f"after reopening: the face moved by up to {d.max() * 1000:.2f} mm")
c.check(d.max() > 0.003, "live update is dead after reopening the .blend")
# the drag ends: the texture is redone and the cartoon follows
sess.throttle.last_change = -1e9
handlers.live_step()
c.check(not sess.throttle.stale_texture, "texture not redone after the drag")
toon1 = world("FaceSketch Cartoon")
dt = np.linalg.norm(toon1 - toon0, axis=1)
print(f"the cartoon moved by up to {dt.max() * 1000:.2f} mm")
c.check(dt.max() > 0.002, "the cartoon did not follow the face")
st = core.blender_logic.live_status(True, True, True, True)
c.check("cartoon" in st[0], f"panel status {st}")
c.finish()
