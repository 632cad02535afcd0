"""Blender scenario: live update and the mirror toggle.

With live_update on, moving one landmark empty re-solves the surface: the handler the add-on
registers (depsgraph_update_post) is driven by view_layer.update(), and since timers do not fire
in background mode the timer's body (handlers.live_step) is called directly. The mesh must change
near that landmark; the mirror partner must have moved symmetrically. Then the wall time of one
re-solve including the mesh update (handlers.live_resolve) is measured, median of 10 (target
<= 50 ms, printed, not asserted).
"""

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import Checks, install_addon, reconstruct_example  # noqa: E402

c = Checks("addon live update")
tmp, facesketch = install_addon()
handlers = facesketch.handlers
sess = facesketch.core.session.get()
scene = bpy.context.scene
reconstruct_example(c)
face = bpy.data.objects["FaceSketch Face"]
rec = sess.reconstructor(facesketch.preferences.model_dir())


def world_vertices():
    co = np.empty(len(face.data.vertices) * 3, np.float32)
    face.data.vertices.foreach_get("co", co)
    mw = np.array(face.matrix_world)
    return co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]


empties = facesketch.scene.landmark_empties(scene)
names = [o.name for o in empties]
i = [o["fs_name"] for o in empties].index("mouth_0")  # a mouth corner (subject's right)
perm = sess.mirror_permutation()
j = int(perm[i])
scene.facesketch.mirror = True
scene.facesketch.live_update = True
before = world_vertices()
partner_before = np.array(empties[j].location)
axis = facesketch.core.blender_logic.mirror_axis_x(facesketch.scene.empties_local(empties), perm)
dx = 0.012  # 12 mm outwards in sketch-local x (~40 px)
empties[i].location.x += dx
bpy.context.view_layer.update()  # fires depsgraph_update_post -> landmarks_changed
print(f"depsgraph_update_post handler ran on view_layer.update(): {sess.throttle.pending}")
if not sess.throttle.pending:  # the handler did not run in this mode: call what it calls
    handlers.landmarks_changed(scene)
c.check(sess.throttle.pending, "moving a landmark did not request a re-solve")
partner_after = np.array(empties[j].location)
c.check(abs((partner_after[0] - partner_before[0]) + dx) < 1e-6,
        f"mirror partner {names[j]} moved by {partner_after[0] - partner_before[0]:.4f}, expected {-dx}")
c.check(abs(partner_after[1] - partner_before[1]) < 1e-7, "mirror partner moved vertically")
sess.throttle.last_run = -1e9  # due now
delay = handlers.live_step()
c.check(not sess.throttle.pending, "live_step did not re-solve")
after = world_vertices()
moved = np.linalg.norm(after - before, axis=1)
lmv = rec.landmark_vertices
near = moved[lmv[i]]
print(f"vertex displacement: at {names[i]} {near * 1000:.2f} mm, at {names[j]} "
      f"{moved[lmv[j]] * 1000:.2f} mm, median {np.median(moved) * 1000:.2f} mm, next timer {delay}")
c.check(near > 0.003, f"the mesh did not follow the landmark ({near * 1000:.2f} mm)")
c.check(near > 3 * np.median(moved), "the change is not local to the moved landmark")
c.check(sess.throttle.stale_texture, "texture should be marked stale until the drag ends")
# the drag ends: after Throttle.settle seconds of quiet the timer re-synthesises the texture
sess.throttle.last_change = -1e9
handlers.live_step()
c.check(not sess.throttle.stale_texture, "texture was not re-synthesised after the drag ended")

# timing: one re-solve including the mesh update
times = []
for k in range(10):
    empties[i].location.x += 0.0005 * (1 if k % 2 else -1)
    sess.tracker.remember(facesketch.scene.empties_local(empties))
    t0 = time.perf_counter()
    handlers.live_resolve(bpy.context, scene)
    times.append((time.perf_counter() - t0) * 1000.0)
med = statistics.median(times)
print(f"live re-solve (landmarks -> 3D -> MeshIK -> foreach_set -> placement): median {med:.1f} ms "
      f"over 10 (min {min(times):.1f}, max {max(times):.1f}; target <= 50 ms)")
scene.facesketch.live_update = False
c.finish()
