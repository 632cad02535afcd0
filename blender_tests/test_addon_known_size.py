"""Blender scenario: the Known size field (known_ipd_mm, issue 14) and the AUTO default method.

The method defaults to AUTO (the registry's add-on default). Reconstruct of the example, then
with a known IPD of 66 mm: the face's eye centres (the eye landmark vertices) must be 66 mm
apart (within the surface fit) and the report must carry it; a live re-solve keeps it. An IPD
outside 40..90 mm cancels Reconstruct with an ERROR report and leaves the face as it was.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import Checks, install_extension, reconstruct_example  # noqa: E402

c = Checks("known size")
tmp, fs = install_extension()
scene = bpy.context.scene
s = scene.facesketch
c.equal(s.method, 'AUTO', "default method")
c.equal(s.known_ipd_mm, 0.0, "default known size")
reconstruct_example(c)
face = bpy.data.objects.get("FaceSketch Face")
c.check(face is not None, "no FaceSketch Face")
rec = fs.scene.reconstructor(bpy.context)
names = list(rec.model.landmark_names)
ks = fs.core.known_size


def face_ipd():
    v = fs.blender_data.mesh_vertices_mm(face.data)
    return ks.ipd(v[rec.landmark_vertices], names)


before = face_ipd()
c.check(abs(before - 66.0) > 3.0, f"the example's IPD is already about 66 mm ({before:.2f})")
s.known_ipd_mm = 66.0
c.equal(bpy.ops.facesketch.reconstruct(), {'FINISHED'}, "reconstruct with a known IPD")
after = face_ipd()
c.check(abs(after - 66.0) < 1.5, f"IPD with the known size: {after:.2f} mm (want 66)")
# the live re-solve uses the same known size
empties = fs.scene.landmark_empties(scene)
empties[50].location.x += 0.0005
sess = fs.core.session.get()
sess.tracker.remember(fs.scene.empties_local(empties))
fs.handlers.live_resolve(bpy.context, scene)
c.check(abs(face_ipd() - 66.0) < 1.5, f"IPD after a live re-solve: {face_ipd():.2f} mm")
# out of range: an ERROR report, the face untouched
s.known_ipd_mm = 20.0
kept = fs.blender_data.mesh_vertices_mm(face.data).copy()
try:
    r = bpy.ops.facesketch.reconstruct()
    msg = ""
except RuntimeError as exc:  # bpy.ops raises RuntimeError for ERROR reports
    r, msg = {'CANCELLED'}, str(exc)
c.equal(r, {'CANCELLED'}, "reconstruct with an IPD of 20 mm")
c.check("20" in msg and "interpupillary" in msg, f"error report: {msg!r}")
c.check(np.array_equal(fs.blender_data.mesh_vertices_mm(face.data), kept), "the face changed")
c.finish()
