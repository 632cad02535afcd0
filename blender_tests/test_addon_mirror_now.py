"""Blender scenario: Mirror Now (mirror_landmarks) about the face's own axis, not x = 0.

The example's landmarks are shifted sideways by 40 px-equivalents in the sketch's frame (a face
drawn off-centre), the right side is disturbed, then Mirror Now with the left-side empties
selected: every right-side empty must land on the mirror image of its partner about the
landmarks' symmetry axis (bl.mirror_axis_x of the shifted points), and the selected ones must
not move. A mirror about x = 0 (the bug this catches) would throw the right side 80 px away.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import Checks, install_extension, reconstruct_example  # noqa: E402

c = Checks("mirror now off-centre")
tmp, fs = install_extension()
reconstruct_example(c)
scene = bpy.context.scene
ops, bl = fs.operators, fs.core.blender_logic
empties = fs.scene.landmark_empties(scene)
perm = fs.core.session.get().mirror_permutation()
local = fs.scene.empties_local(empties)
shift = 0.012  # metres in the sketch's frame (~40 px of the 0.3 m sketch)
local[:, 0] += shift
rng = np.random.default_rng(0)
right = [i for i, o in enumerate(empties) if "right" in o.get("fs_region", "")]
local[right, :2] += rng.normal(0, 0.002, (len(right), 2))
fs.scene.set_empties_local(empties, local)
bpy.context.view_layer.update()
left = [i for i, o in enumerate(empties) if "left" in o.get("fs_region", "")]
for i, o in enumerate(empties):
    o.select_set(i in left)
before = fs.scene.empties_local(empties)
axis = bl.mirror_axis_x(before, perm)
c.check(abs(axis - (bl.mirror_axis_x(before - [shift, 0, 0][:before.shape[1]], perm) + shift)) < 1e-9,
        "mirror_axis_x does not follow a sideways shift")
c.equal(bpy.ops.facesketch.mirror_landmarks(), {'FINISHED'}, "mirror_landmarks")
after = fs.scene.empties_local(empties)
c.check(np.abs(after[left] - before[left]).max() < 1e-9, "the selected empties moved")
err = []
for i in left:
    j = int(perm[i])
    want = before[i].copy()
    want[0] = 2 * axis - before[i, 0]
    err.append(np.abs(after[j] - want).max())
c.check(max(err) < 1e-6, f"right side not mirrored about the face's axis (max error {max(err):.4f} m)")
c.finish()
