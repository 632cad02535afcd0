"""Blender scenario: the texture rebuild after a live drag does not block Blender (issue 12),
and slow steps show progress.

* First Reconstruct and Make Cartoon show progress and status text (feedback.HISTORY records
  progress_begin/end and the status line; without a window the calls themselves are no-ops).
* With the threaded path on (texture_job.ASYNC, what a window session uses; timers do not fire
  in background mode, so the test calls the timer's body, handlers.live_step, itself): when the
  drag ends, live_step returns at once with the rebuild still running in a thread; the
  cartoon's surface has followed already; later ticks apply the result: the face's and the
  cartoon's textures equal a synchronous synthesis of the same landmarks, packed.
* Landmarks that pick the same training faces do not rebuild the face texture at all.
* Undo (on_reset) and Reconstruct drop a running rebuild (its result would be stale).
* Without the threaded path (background mode's default) one live_step rebuilds at once.
"""

import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import EXAMPLE, MODULE, REPO, Checks, install_addon  # noqa: E402

c = Checks("addon texture job")
tmp, fs = install_addon(texture_size=512)
import importlib  # noqa: E402

feedback = importlib.import_module(f"{MODULE}.feedback")
texture_job = importlib.import_module(f"{MODULE}.texture_job")
core, ops, handlers = fs.core, fs.operators, fs.handlers
bl = core.blender_logic
op = bpy.ops.facesketch
scene = bpy.context.scene
s = scene.facesketch
sess = core.session.get()


def events(kind):
    return [t for k, t in feedback.HISTORY if k == kind]


# ---- progress for the slow operators
c.equal(op.import_sketch(filepath=str(EXAMPLE / "sketch.png")), {'FINISHED'}, "import_sketch")
c.equal(op.load_landmarks(filepath=str(EXAMPLE / "sketch_landmarks.json")), {'FINISHED'}, "load")
feedback.HISTORY.clear()
c.equal(op.reconstruct(), {'FINISHED'}, "first reconstruct")
c.check(any("reconstructing" in (t or "") for t in events("begin")) and events("end"),
        f"first Reconstruct shows no progress: {list(feedback.HISTORY)}")
c.check(any(t and "FaceSketch" in t for t in events("status")) and events("status")[-1] is None,
        f"first Reconstruct sets no status text (or leaves it): {events('status')}")
c.equal(op.import_cs_face(filepath=str(REPO / "data" / "cartoon" / "toon" / "face.obj")),
        {'FINISHED'}, "import_cs_face")
feedback.HISTORY.clear()
c.equal(op.make_cartoon(), {'FINISHED'}, "make_cartoon")
c.check(any("cartoon" in (t or "") for t in events("begin")) and events("end"),
        f"Make Cartoon shows no progress: {list(feedback.HISTORY)}")
c.check(events("status") and events("status")[-1] is None, "Make Cartoon leaves its status text")

rec = fs.scene.reconstructor(bpy.context)
synth = rec.texture_synthesizer(512)
st = fs.scene.settings_of(scene)
empties = fs.scene.landmark_empties(scene)
i = [o["fs_name"] for o in empties].index("mouth_0")
toon = bpy.data.objects[bl.CARTOON_OBJECT]


def cartoon_vertices():
    a = np.empty(len(toon.data.vertices) * 3, np.float32)
    toon.data.vertices.foreach_get("co", a)
    return a.reshape(-1, 3)


def image(name):
    return fs.blender_data.image_to_array(bpy.data.images[name])


def drag(dx):
    """Move the mouth corner and run the re-solve the drag would run."""
    empties[i].location.x += dx
    bpy.context.view_layer.update()
    if not sess.throttle.pending:
        handlers.landmarks_changed(scene)
    sess.throttle.last_run = -1e9
    handlers.live_step()
    c.check(not sess.throttle.pending, "the drag was not re-solved")
    sess.throttle.last_change = -1e9  # the drag ended


s.live_update = True
s.cartoon_follows = True
texture_job.ASYNC = True

# ---- the drag ends: the rebuild runs in a thread
drag(0.010)
sess.face_texture_key = None  # as if the search picked other faces: the face texture is rebuilt
toon_before = cartoon_vertices()
t0 = time.perf_counter()
delay = handlers.live_step()
first_tick = (time.perf_counter() - t0) * 1e3
job = sess.job
c.check(job is not None and not job.applied, "the drag end rebuilt the texture in the timer tick")
c.check(delay is not None and delay <= texture_job.POLL_INTERVAL,
        f"the timer does not come back for the running job: {delay}")
c.check(np.abs(cartoon_vertices() - toon_before).max() > 1e-5,
        "the cartoon's surface did not follow at the drag end")
ticks = []
deadline = time.perf_counter() + 60.0
while sess.job is not None and time.perf_counter() < deadline:
    t = time.perf_counter()
    handlers.live_step()
    ticks.append((time.perf_counter() - t) * 1e3)
    time.sleep(0.005)
c.check(job is not None and getattr(job, "worker_ident", None) not in (None, threading.get_ident()),
        "the texture work did not run on a thread of its own")
print(f"drag end: first tick {first_tick:.1f} ms, then {len(ticks)} ticks, longest "
      f"{max(ticks) if ticks else 0:.1f} ms; the job ran {job.elapsed() * 1e3:.0f} ms in its thread")
c.check(sess.job is None and job.applied and job.error is None,
        f"the rebuild was not applied ({job.error!r})")
c.check(not sess.throttle.stale_texture, "the texture is still stale")
human, _rep = synth.synthesize(sess.last_solve.landmarks3d, st.gender, st.ethnicity, st.skin_tone)
d = float(np.abs(image(bl.FACE_OBJECT + " Texture") - human).max())
c.check(d <= 1.0 / 255 + 1e-6, f"the face texture is not the synthesis of the landmarks ({d:.4f})")
cs = fs.faces.cs_face_from_object(rec, s.cartoon_object)
want = synth.cartoon_texture(human, cs.texture, float(s.cartoon_weight), bl.cli_word(s.cartoon_color))
d = float(np.abs(image(bl.CARTOON_OBJECT + " Texture") - want).max())
c.check(d <= 1.0 / 255 + 1e-6, f"the cartoon texture is not rebuilt from the face's ({d:.4f})")
for k, name in enumerate((bl.FACE_OBJECT + " Texture", bl.CARTOON_OBJECT + " Texture")):
    im = bpy.data.images[name]
    c.check(im.packed_file is not None, f"{name} is not packed after the job")
    if im.packed_file is not None:  # what a saved .blend holds: the new pixels
        f = tmp / f"packed{k}.png"
        f.write_bytes(bytes(im.packed_file.data))
        d = float(np.abs(core.images.read_image(f)[..., :3] - image(name)).max())
        c.check(d <= 1.0 / 255 + 1e-6, f"{name}: the packed copy is not the new texture ({d:.4f})")
c.check(any("texture" in (t or "") for t in events("begin")) and feedback.HISTORY[-1][0] == "status"
        and feedback.HISTORY[-1][1] is None, "the rebuild showed no progress (or left its status)")

# ---- the same training faces: no rebuild of the face texture
s.cartoon_follows = False
drag(0.0002)
key = sess.face_texture_key
handlers.live_step()
c.check(sess.job is None and sess.face_texture_key == key and not sess.throttle.stale_texture,
        "a drag that picks the same faces rebuilt the texture")

# ---- undo and Reconstruct drop a running rebuild
for what, call in (("undo", handlers.on_reset), ("Reconstruct", op.reconstruct)):
    drag(-0.0002)
    sess.face_texture_key = None
    handlers.live_step()
    job = sess.job
    c.check(job is not None, f"{what}: no job started")
    call()
    c.check(sess.job is None and job is not None and not job.applied,
            f"{what} did not drop the running rebuild")
    handlers.live_step()  # nothing left to apply
c.check(sess.face_texture_key is not None, "Reconstruct did not record the face's texture")
d = float(np.abs(image(bl.FACE_OBJECT + " Texture") - sess.face_texture).max())
c.check(d <= 1.0 / 255 + 1e-6, f"Reconstruct's texture was overwritten ({d:.4f})")

# ---- background mode's default: at once
texture_job.ASYNC = False
drag(0.0003)
sess.face_texture_key = None
handlers.live_step()
c.check(sess.job is None and sess.face_texture_key is not None and not sess.throttle.stale_texture,
        "without the thread the drag end did not rebuild at once")
c.finish()
