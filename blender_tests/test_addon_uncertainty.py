"""Blender scenario: the face's uncertainty (issue 14 item 5) as mesh attributes.

Reconstruct of the example gives FaceSketch Face a per-vertex float attribute ``uncertainty_mm``
and a colour attribute "FaceSketch Uncertainty" (POINT domain, a heat map), equal to
core/uncertainty.py's per-vertex std for the same landmarks. A live re-solve (a drag) does not
recompute it (the re-solve's 8 ms budget): it removes the old map and flags it stale; the next
Reconstruct computes it again. A failing computation is a warning, never a failed Reconstruct.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import Checks, install_extension, reconstruct_example  # noqa: E402

c = Checks("uncertainty")
tmp, fs = install_extension()
scene = bpy.context.scene
reconstruct_example(c)
face = bpy.data.objects.get("FaceSketch Face")
c.check(face is not None, "no FaceSketch Face")
mesh = face.data
n = len(mesh.vertices)
fa = mesh.attributes.get("uncertainty_mm")
c.check(fa is not None and fa.domain == 'POINT' and fa.data_type == 'FLOAT',
        f"uncertainty_mm attribute: {fa}")
ca = mesh.color_attributes.get("FaceSketch Uncertainty")
c.check(ca is not None and ca.domain == 'POINT', f"colour attribute: {ca}")
std = np.zeros(n, np.float32)
fa.data.foreach_get("value", std)
col = np.zeros(4 * n, np.float32)
ca.data.foreach_get("color", col)
col = col.reshape(n, 4)
c.check(np.isfinite(std).all() and (std > 0).all() and std.max() < 20, f"std range {std.min()}..{std.max()}")
c.check(col[:, :3].std(axis=0).max() > 0.05, "the heat map is one colour")
c.check(abs(face["facesketch_uncertainty_mean_mm"] - float(std.mean())) < 1e-4, "mean property")
# the same as the runtime's for the scene's request and last solve
rec = fs.scene.reconstructor(bpy.context)
sess = fs.core.session.get()
request = fs.faces.scene_request(bpy.context)
solve = sess.solve(rec, request)
ref = fs.core.uncertainty.for_surface(rec, request.landmarks, request.settings,
                                     solve.landmarks3d, solve.vertices).vertex_std_mm
c.check(np.allclose(std, ref, atol=1e-4), f"attribute vs runtime: max diff {np.abs(std - ref).max()}")
# red where the std is largest, blue where smallest
c.check(col[std.argmax(), 0] > col[std.argmax(), 2] and col[std.argmin(), 2] > col[std.argmin(), 0],
        "heat map direction")
c.check(face["facesketch_uncertainty_stale"] is False, "stale flag after Reconstruct")
# a live re-solve does not recompute it (the 8 ms budget): it drops the old shape's map and
# flags it stale, so a map of the old shape is never shown as current
empties = fs.scene.landmark_empties(scene)
empties[30].location.x += 0.002
sess.tracker.remember(fs.scene.empties_local(empties))
fs.handlers.live_resolve(bpy.context, scene)
c.check(mesh.attributes.get("uncertainty_mm") is None, "uncertainty_mm kept after a live re-solve")
c.check(mesh.color_attributes.get("FaceSketch Uncertainty") is None,
        "the heat map kept after a live re-solve")
c.check(face.get("facesketch_uncertainty_stale") is True, "not flagged stale after a live drag")
c.check("facesketch_uncertainty_mean_mm" not in face, "the stale mean kept")
fs.handlers.live_resolve(bpy.context, scene)  # again: nothing left to drop, still stale
c.check(face.get("facesketch_uncertainty_stale") is True, "second live re-solve")
c.equal(bpy.ops.facesketch.reconstruct(), {'FINISHED'}, "reconstruct again")
again = np.zeros(n, np.float32)
face.data.attributes["uncertainty_mm"].data.foreach_get("value", again)
c.check(not np.array_equal(again, std), "Reconstruct did not update the uncertainty")
c.check(face["facesketch_uncertainty_stale"] is False, "Reconstruct did not clear the stale flag")
# a failure inside the uncertainty (here the native core's error) is a warning: Reconstruct
# still builds the face, and the old map is removed rather than shown as current
ua = sys.modules[fs.package.__name__ + ".uncertainty_attr"]
real = ua._uncertainty.for_geometry
for exc in (fs.core.native.load().Error("posterior precision is not positive definite"),
            np.linalg.LinAlgError("singular"), OverflowError("range")):
    def broken(*_a, _exc=exc, **_k):
        raise _exc
    ua._uncertainty.for_geometry = broken
    try:
        res = bpy.ops.facesketch.reconstruct()
    finally:
        ua._uncertainty.for_geometry = real
    c.equal(res, {'FINISHED'}, f"Reconstruct with a failing uncertainty ({type(exc).__name__})")
    c.check(face.data.attributes.get("uncertainty_mm") is None, "a failed uncertainty kept the map")
    c.check(face.get("facesketch_uncertainty_stale") is True, "a failed uncertainty is not stale")
c.equal(bpy.ops.facesketch.reconstruct(), {'FINISHED'}, "reconstruct after the failures")
c.check(face.data.attributes.get("uncertainty_mm") is not None, "the map is back")
c.finish()
