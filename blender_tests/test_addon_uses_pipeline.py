"""Blender scenario: the add-on runs the one pipeline (issue 11, item 1): its Reconstruct, Make
Cartoon, live re-solve and background texture job go through the pipeline's stage functions
(``facesketch.core.pipeline.geometry`` and ``pipeline.texture``), not through an assembly of
their own.

The two stages are wrapped: each wrapper records its call and changes the stage's result in a
way the real stages never give (the surfaces moved by a fixed offset, the textures inverted).
The add-on's objects must then hold exactly the wrapped results: FaceSketch Face's mesh the
wrapped human surface, FaceSketch Cartoon's the wrapped cartoon surface, their images the
wrapped textures. An add-on that solved or textured by calling the Reconstructor, the cartoon
solve or the texture synthesizer itself would show the real stages' results and fail here.
"""

import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import REPO, Checks, install_addon, reconstruct_example  # noqa: E402

c = Checks("addon uses the pipeline")
tmp, fs = install_addon(texture_size=256)
import importlib  # noqa: E402

from facesketch.core import pipeline  # noqa: E402  (the runtime the extension installed)

texture_job = importlib.import_module(f"{fs.package.__name__}.texture_job")
core, handlers, bd = fs.core, fs.handlers, fs.blender_data
bl = core.blender_logic
scene = bpy.context.scene
s = scene.facesketch
sess = core.session.get()

#: The marks the wrappers put on the stages' results (mm; the real surfaces never move so).
HUMAN_SHIFT = np.array([0.0, 0.0, 7.0])
TOON_SHIFT = np.array([0.0, 5.0, 0.0])
CALLS = []
real_geometry, real_texture = pipeline.geometry, pipeline.texture


def geometry(rec, request, human=None):
    g = real_geometry(rec, request, human)
    CALLS.append(("geometry", request.cartoon is not None, threading.get_ident()))
    marked = g.vertices if human is not None else g.vertices + HUMAN_SHIFT  # taken: marked
    toon = None if g.cartoon is None else g.cartoon + TOON_SHIFT
    return replace(g, vertices=marked, cartoon=toon)


def texture(rec, request, geom, human=None, progress=None):
    t = real_texture(rec, request, geom, human, progress)
    CALLS.append(("texture", request.cartoon is not None, threading.get_ident()))
    if t is None:
        return t
    # a reused human texture was marked when it was made: only a new one is inverted
    h = t.human if human is not None else (1.0 - t.human).astype(np.float32)
    toon = None if t.cartoon is None else (1.0 - t.cartoon).astype(np.float32)
    return replace(t, human=h, cartoon=toon)


pipeline.geometry, pipeline.texture = geometry, texture


def mesh_mm(name):
    return bd.mesh_vertices_mm(bpy.data.objects[name].data).astype(np.float64)


def image(name):
    return bd.image_to_array(bpy.data.images[name])[..., :3]


def stages(kind=None):
    return [k for k, cart, _t in CALLS if kind is None or cart == kind]


# ---- Reconstruct: the geometry stage's surface and the texture stage's texture
reconstruct_example(c)
rec = fs.scene.reconstructor(bpy.context)
c.equal(stages(), ["geometry", "texture"], "the stages Reconstruct ran")
solve = sess.last_solve
c.check(isinstance(solve, pipeline.Geometry), f"the session's last solve is {type(solve)}")
lf = fs.scene.scene_landmark_file(scene)
ref = real_geometry(rec, pipeline.Request(lf, fs.scene.settings_of(scene)))
d = float(np.abs(mesh_mm(bl.FACE_OBJECT) - (ref.vertices + HUMAN_SHIFT)).max())
c.check(d < 1e-3, f"FaceSketch Face is not the geometry stage's surface (max {d:.4f} mm)")
synth = rec.texture_synthesizer(256)
st = fs.scene.settings_of(scene)
human, _rep = synth.synthesize(ref.landmarks3d, st.gender, st.ethnicity, st.skin_tone)
d = float(np.abs(image(bl.FACE_IMAGE) - (1.0 - human)).max())
c.check(d <= 1.0 / 255 + 1e-6, f"the face's texture is not the texture stage's ({d:.4f})")

# ---- Make Cartoon: both stages with the scene's cartoon
c.equal(bpy.ops.facesketch.import_cs_face(
    filepath=str(REPO / "data" / "cartoon" / "toon" / "face.obj")), {'FINISHED'}, "import_cs_face")
s.cartoon_weight = 0.6
CALLS.clear()
c.equal(bpy.ops.facesketch.make_cartoon(), {'FINISHED'}, "make_cartoon")
c.equal(stages(True), ["geometry", "texture"], "the cartoon stages Make Cartoon ran")
cs = fs.faces.cs_face_from_object(rec, s.cartoon_object)
toon_req = pipeline.Request(lf, st, 256, pipeline.Cartoon([(cs, 0.6)], bl.cli_word(s.cartoon_mode),
                                                          color=bl.cli_word(s.cartoon_color)))
ref_toon = real_geometry(rec, toon_req)
d = float(np.abs(mesh_mm(bl.CARTOON_OBJECT) - (ref_toon.cartoon + TOON_SHIFT)).max())
c.check(d < 1e-3, f"FaceSketch Cartoon is not the geometry stage's cartoon surface ({d:.4f} mm)")
# the cartoon texture: the texture stage's of the face's own (reused, already inverted) texture
want = synth.cartoon_texture_multi(1.0 - human, [(cs.texture, 0.6)], bl.cli_word(s.cartoon_color))
d = float(np.abs(image(bl.CARTOON_IMAGE) - (1.0 - want)).max())
c.check(d <= 1.0 / 255 + 1e-6, f"the cartoon's texture is not the texture stage's ({d:.4f})")

# ---- live update: the drag re-solves through the geometry stage; the texture job (in its
# thread) through the texture stage, the cartoon following through the geometry stage
s.live_update = True
s.cartoon_follows = True
empties = fs.scene.landmark_empties(scene)
i = [o["fs_name"] for o in empties].index("mouth_0")
empties[i].location.x += 0.01
bpy.context.view_layer.update()
CALLS.clear()
ms = handlers.live_resolve(bpy.context, scene)
c.equal(stages(), ["geometry"], f"the stages a live re-solve ran ({ms:.1f} ms)")
lf2 = fs.scene.scene_landmark_file(scene)
ref2 = real_geometry(rec, pipeline.Request(lf2, st))
d = float(np.abs(mesh_mm(bl.FACE_OBJECT) - (ref2.vertices + HUMAN_SHIFT)).max())
c.check(d < 1e-3, f"the live re-solve is not the geometry stage's surface ({d:.4f} mm)")
c.check(np.abs(ref2.vertices - ref.vertices).max() > 1e-3, "the drag did not change the surface")

texture_job.ASYNC = True
CALLS.clear()
job = texture_job.start(bpy.context, scene, force=True)
c.check(job is not None, "no texture job after the drag")
if job is not None:
    job.wait(120)
    deadline = time.monotonic() + 30.0  # bounded: a job that never finishes fails, not hangs
    while not texture_job.poll(bpy.context):
        if time.monotonic() > deadline:
            c.check(False, "the texture job did not finish within 150 s")
            c.finish()
        time.sleep(0.01)
    c.check(job.error is None, f"the texture job failed: {job.error!r}")
    kinds = [(k, cart) for k, cart, _t in CALLS]
    c.equal(kinds, [("geometry", True), ("texture", True)], "the stages the texture job ran")
    tex_thread = [t for k, _cart, t in CALLS if k == "texture"]
    c.check(tex_thread and tex_thread[0] == job.worker_ident != threading.get_ident(),
            "the texture stage did not run in the job's thread")
    human2, _ = synth.synthesize(ref2.landmarks3d, st.gender, st.ethnicity, st.skin_tone)
    d = float(np.abs(image(bl.FACE_IMAGE) - (1.0 - human2)).max())
    c.check(d <= 1.0 / 255 + 1e-6, f"the job's face texture is not the texture stage's ({d:.4f})")
    ref2_toon = real_geometry(rec, replace(toon_req, landmarks=lf2))
    d = float(np.abs(mesh_mm(bl.CARTOON_OBJECT) - (ref2_toon.cartoon + TOON_SHIFT)).max())
    c.check(d < 1e-3, f"the following cartoon is not the geometry stage's ({d:.4f} mm)")
    # made in the stage from the new (real) human texture, then inverted by the wrapper
    want2 = synth.cartoon_texture_multi(human2, [(cs.texture, 0.6)], bl.cli_word(s.cartoon_color))
    d = float(np.abs(image(bl.CARTOON_IMAGE) - (1.0 - want2)).max())
    c.check(d <= 1.0 / 255 + 1e-6,
            f"the job's cartoon texture is not the texture stage's ({d:.4f})")

pipeline.geometry, pipeline.texture = real_geometry, real_texture
c.finish()
