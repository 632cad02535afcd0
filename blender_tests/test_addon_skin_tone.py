"""Blender scenario: the chosen skin-tone swatch sets the face's skin (issue 14, item 6).

* After Reconstruct with tone k (picked by the swatch operator, set_skin_tone), the face
  texture's forehead median is within CIEDE2000 6 of swatch k, for the lightest and the darkest
  tone, and the darker swatch gives the darker skin.
* Two tones whose region search picks the same training faces still give two textures: picking
  the second one rebuilds the texture (the texture key includes the tone), by Reconstruct and by
  a live drag's rebuild.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import Checks, drag_and_release, install_addon, reconstruct_example  # noqa: E402,E501

c = Checks("addon skin tone")
tmp, fs = install_addon(texture_size=256)
core = fs.core
op = bpy.ops.facesketch
scene = bpy.context.scene
s = scene.facesketch
sess = core.session.get()
import facesketch.core.skin_tone as st  # noqa: E402
FACE_IMAGE = core.blender_logic.FACE_IMAGE

reconstruct_example(c)
rec = fs.scene.reconstructor(bpy.context)
synth = rec.texture_synthesizer(256)
means = np.asarray(rec.model.skin_tones.means)
lightness = st.srgb_to_lab(means)[:, 0]


def forehead_median():
    img = fs.blender_data.image_to_array(bpy.data.images[FACE_IMAGE])[..., :3]
    return st.forehead_median(img, synth.forehead_mask)


medians = {}
for tone in (int(np.argmax(lightness)), int(np.argmin(lightness))):
    c.equal(op.set_skin_tone(index=tone), {'FINISHED'}, f"set_skin_tone({tone})")
    c.equal(op.reconstruct(), {'FINISHED'}, f"reconstruct with tone {tone}")
    med = forehead_median()
    de = float(st.delta_e2000(st.srgb_to_lab(med), st.srgb_to_lab(means[tone])))
    print(f"tone {tone}: forehead median {np.round(med, 3)}, swatch {np.round(means[tone], 3)}, "
          f"dE2000 {de:.2f}")
    c.check(de <= 6.0, f"tone {tone}: the forehead is dE2000 {de:.1f} from its swatch (> 6)")
    medians[tone] = st.srgb_to_lab(med)[0]
light, dark = int(np.argmax(lightness)), int(np.argmin(lightness))
c.check(medians[dark] < medians[light] - 20.0,
        f"the darkest swatch gives L* {medians[dark]:.1f}, the lightest {medians[light]:.1f}")

# ---- two tones with the same training faces: the texture still follows the tone
lm3 = sess.last_solve.landmarks3d


def subjects(tone):
    return tuple(sorted((r, v[0]["subject"]) for r, v in
                        synth.search(lm3, "female", "european", tone).items()))


pair = next(((a, b) for a in range(10) for b in range(10)
             if a != b and subjects(a) == subjects(b)
             and abs(lightness[a] - lightness[b]) > 1.0), None)
c.check(pair is not None, "no two tones pick the same training faces (the check needs them)")
if pair is not None:
    a, b = pair
    op.set_skin_tone(index=a)
    c.equal(op.reconstruct(), {'FINISHED'}, f"reconstruct with tone {a}")
    med_a = forehead_median()
    op.set_skin_tone(index=b)
    c.equal(op.reconstruct(), {'FINISHED'}, f"reconstruct with tone {b}")
    med_b = forehead_median()
    de = float(st.delta_e2000(st.srgb_to_lab(med_b), st.srgb_to_lab(means[b])))
    c.check(de <= 6.0, f"tones {a} -> {b} (same training faces): the texture kept tone {a}'s "
                       f"skin (dE2000 {de:.1f} to swatch {b})")
    c.check(np.abs(med_a - med_b).max() > 0.005,
            f"tones {a} and {b} give the same forehead {np.round(med_a, 3)}")
    # a live drag's rebuild after a tone change (texture_job's key) follows the tone too
    op.set_skin_tone(index=a)
    s.live_update = True
    drag_and_release(fs, fs.scene.landmark_empties(scene)[0], 0.0005)
    med = forehead_median()
    de = float(st.delta_e2000(st.srgb_to_lab(med), st.srgb_to_lab(means[a])))
    c.check(de <= 6.0, f"after a drag the texture did not follow tone {a} (dE2000 {de:.1f})")
c.finish()
