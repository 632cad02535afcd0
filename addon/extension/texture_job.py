"""The texture rebuild after a live drag, without blocking Blender.

When the landmarks have been still for a moment (handlers.live_step), ``start`` runs the region
search on the main thread (~1 ms) and, when it picks other training faces than the face's
current texture has, synthesises the new texture in a background thread (``session.TextureJob``
running the pipeline's texture stage, ``pipeline.texture``: numpy and the native Poisson solver,
which releases the GIL; no bpy in the thread). Until it is done the face keeps its current
texture: it is in the same UV layout, so it is the preview. With *Cartoon follows* the cartoon's
surface is re-solved on the main thread at once (the pipeline's geometry stage given the face's
last solve: ~30 ms) and its texture joins the job. With a head (Output: Head) its texture
follows the new face texture in the same job (``head.head_texturer(rec, size).make``, as
``head.make_head`` does; the eyebrows' tint follows its skin colour). ``poll`` (each timer tick)
shows progress once the job runs longer than FEEDBACK_AFTER, then puts the result into the
images, one step per tick: the pixels (~5 ms per image at 1024²), then each image's packed copy
in the .blend, a PNG the thread encoded (Image.pack(data=...): a copy; Image.pack() would encode
it on the main thread, ~65 ms at 1024²).

Without timers (background mode, bpy as a module) the job is waited for and applied at once
(``ASYNC`` False); tests set ``ASYNC`` to drive the threaded path by calling ``poll``.
"""

import bpy

from . import faces, feedback, preferences
from . import blender_data as bd
from . import scene as sc
from facesketch.core import blender_head as bh
from facesketch.core import blender_logic as bl
from facesketch.core import native as _native
from facesketch.core import png as _png
from facesketch.core import session as _session

#: Run the rebuild in a thread and apply it from later timer ticks (timers fire only with a
#: window: in background mode the rebuild runs to the end at once).
ASYNC = not bpy.app.background
#: Seconds between the timer's looks at a running job.
POLL_INTERVAL = 0.03
#: Progress and status text once a job has run this long (a cartoon job shows them at once).
FEEDBACK_AFTER = 0.25

FACE_IMAGE = bl.FACE_IMAGE
CARTOON_IMAGE = bl.CARTOON_IMAGE
HEAD_IMAGE = bl.texture_image_name(bh.HEAD_OBJECT)
#: the object each rebuilt image belongs to
IMAGE_OBJECT = {FACE_IMAGE: bl.FACE_OBJECT, CARTOON_IMAGE: bl.CARTOON_OBJECT,
                HEAD_IMAGE: bh.HEAD_OBJECT}


def head_texturer(rec, size):
    """The head's texturer at ``size`` when the scene has a head (Output: Head), else None.
    Made (or taken from its per-size cache) here, on the main thread."""
    obj = bpy.data.objects.get(bh.HEAD_OBJECT)
    if obj is None or obj.type != 'MESH':
        return None
    try:
        from facesketch.core import head as _head

        return _head, _head.head_texturer(rec, size)
    except Exception as exc:  # noqa: BLE001 - the face's own texture is still rebuilt
        print(f"FaceSketch: the head texture cannot follow the face: {exc}")
        return None


def cartoon_follows(scene) -> bool:
    s = scene.facesketch
    from . import cartoon_slider

    cartoon = bpy.data.objects.get(bl.CARTOON_OBJECT)
    # A slider cartoon (shape keys, driven texture mix) is rebuilt by Make Cartoon only.
    return (bool(s.cartoon_follows) and s.cartoon_object is not None and cartoon is not None
            and not s.cartoon_use_styles and not cartoon_slider.has_keys(cartoon))


def start(ctx, scene, force=False):
    """Begin the texture rebuild for the face's last solve. Returns the job, or None when there
    is nothing to rebuild (the search picks the same faces and no cartoon follows). ``force``
    rebuilds the human texture even then. With ASYNC off the job is finished and applied.
    The thread runs the pipeline's texture stage (pipeline.texture) on the last solve's
    geometry with the scene's settings now."""
    from dataclasses import replace

    from facesketch.core import pipeline

    sess = _session.get()
    faces.discard_texture_job()
    rec = sess.loaded(preferences.model_dir(ctx))
    last = sess.last_solve
    if rec is None or last is None or bpy.data.objects.get(bl.FACE_OBJECT) is None:
        return None
    size = preferences.texture_size(ctx)
    request = replace(last.request, settings=sc.settings_of(scene), texture_size=size,
                      cartoon=None)
    geom = replace(last, landmarks3d=last.landmarks3d.copy())  # the thread's own copy
    human, key = faces.texture_reuse(rec, request, geom)
    image = bpy.data.images.get(FACE_IMAGE)
    need_human = force or human is None or image is None or tuple(image.size) != (size, size)
    cartoon = None
    if cartoon_follows(scene):
        # the surface follows now, from the face's solve of the same landmarks
        try:
            _obj, _cs, toon = faces.cartoon_surface(ctx, rec, last)
            cartoon = toon.request.cartoon
        except Exception as exc:  # noqa: BLE001 - the face's own texture is still rebuilt
            print(f"FaceSketch: the cartoon cannot follow the face: {exc}")
    if not need_human and cartoon is None:
        return None
    request = replace(request, cartoon=cartoon)
    if need_human:
        human = None  # synthesised in the thread (else: the face's current texture)
    head = head_texturer(rec, size) if need_human else None
    native = _native.load()
    steps = {"skin texture": 0.0, "cartoon texture": 0.25 if need_human else 0.0}

    def work(job):  # the background thread: numpy and the native core only
        def stage(name):
            job.stage, job.fraction = name, steps[name]

        tex = pipeline.texture(rec, request, geom, human=human, progress=stage)
        job.fraction = 0.6 if cartoon is None else 0.7
        out = {}
        if need_human:
            job.stage = "encoding the skin texture"
            out[FACE_IMAGE] = (tex.human, bl.image_to_blender_pixels(tex.human),
                               _png.encode_png(tex.human, level=1, native=native),
                               _session.texture_key(size, tex.report["regions"],
                                                    tex.report["skin_tone"]))
            job.fraction = 0.75 if cartoon is not None else (0.7 if head else 0.95)
            if head is not None:
                job.stage = "head texture"
                head_mod, tx = head
                subject = bh.texture_subject(out[FACE_IMAGE][3])
                htex, tinfo = tx.make(tex.human, int(subject or 0), None)
                out[HEAD_IMAGE] = (htex, bl.image_to_blender_pixels(htex),
                                   _png.encode_png(htex, level=1, native=native),
                                   head_mod.brow_tint(tinfo["skin_rgb"]))
                job.fraction = 0.85 if cartoon is not None else 0.95
        if cartoon is not None:
            job.stage = "encoding the cartoon texture"
            out[CARTOON_IMAGE] = (tex.cartoon, bl.image_to_blender_pixels(tex.cartoon),
                                  _png.encode_png(tex.cartoon, level=1, native=native), None)
            job.fraction = 0.95
        job.stage = "applying"
        return out

    job = _session.TextureJob(work, "texture", cartoon=cartoon is not None, steps=None)
    sess.job = job
    job.start()
    if not ASYNC:
        job.wait()
        while not poll(ctx):
            pass
    return job


def poll(ctx=None) -> bool:
    """Advance the running job by one step. True when no job is left (none, or just applied)."""
    sess = _session.get()
    job = sess.job
    if job is None:
        if sess.dropped_feedback:  # a model reload dropped a job that showed progress
            sess.dropped_feedback = False
            feedback.end(ctx)
        return True
    if not job.done():
        if not job.feedback and (job.info["cartoon"] or job.elapsed() > FEEDBACK_AFTER):
            job.feedback = True
            feedback.begin("updating the texture", ctx)
        elif job.feedback:
            feedback.update(job.fraction, f"updating the {job.stage}", ctx)
        return False
    try:
        if job.error is not None:
            raise job.error
        if job.info["steps"] is None:
            job.info["steps"] = _steps(job.result)
        steps = job.info["steps"]
        if steps:
            steps.pop(0)()
            if job.feedback:
                feedback.update(0.96 + 0.04 * (1 - len(steps) / 4), "applying the texture", ctx)
            if steps:
                return False
    except Exception as exc:  # noqa: BLE001 - from a timer: never raise into Blender
        print(f"FaceSketch: the texture rebuild failed: {type(exc).__name__}: {exc}")
    sess.job = None
    job.applied = True
    if job.feedback:
        feedback.end(ctx)
    return True


def _steps(result) -> list:
    """The main-thread steps that put a job's result into Blender, each short: the pixels of
    every image, then each image's packed copy (so a saved .blend keeps it)."""
    sess = _session.get()
    steps, packs = [], []
    for name, (img, flat, data, key) in result.items():
        made = {}

        def put(name=name, img=img, flat=flat, key=key, made=made):
            target = IMAGE_OBJECT[name]
            if bpy.data.objects.get(target) is None:  # deleted meanwhile: no orphan image
                return
            h, w = img.shape[:2]
            old = bpy.data.images.get(name)
            reuse = old is not None and tuple(old.size) == (w, h) and (
                old.source == 'GENERATED' or (old.source == 'FILE' and old.packed_file is not None))
            im = bd.image_from_pixels(name, w, h, flat, pack=False, in_place=True)
            if not reuse:  # made anew (another size): give it to the material
                made["new"] = True
                if name in (FACE_IMAGE, HEAD_IMAGE):
                    obj = bpy.data.objects.get(target)
                    if obj is not None and obj.type == 'MESH':
                        bd.set_material(obj, bd.textured_material(target, im))
                else:
                    faces.set_cartoon_texture(bpy.context.scene, None, im)
            if name == FACE_IMAGE:
                sess.face_texture, sess.face_texture_key = img, key
            elif name == HEAD_IMAGE:
                set_brow_tint(key)  # for the head, ``key`` is the eyebrows' tint

        def pack(name=name, data=data, made=made):
            im = bpy.data.images.get(name)
            # a generated image is packed by Blender once (its source becomes FILE); a packed one
            # takes the thread's PNG
            bd.pack_image(name, None if made or im is None or im.source != 'FILE' else data)

        steps.append(put)
        packs.append(pack)
    return steps + packs


def set_brow_tint(tint) -> None:
    """The eyebrows' colour (sRGB 0..1) on FaceSketch Eyebrows' material (head_objects'
    part_material: the tint is the Principled BSDF's unlinked base colour)."""
    obj = bpy.data.objects.get(bh.PART_OBJECTS["eyebrows"])
    if tint is None or obj is None or obj.type != 'MESH' or not obj.data.materials:
        return
    mat = obj.data.materials[0]
    nt = bd.node_tree(mat) if mat is not None else None
    bsdf = next((n for n in nt.nodes if n.type == 'BSDF_PRINCIPLED'), None) if nt else None
    if bsdf is None:
        return
    base = bd.bsdf_input(bsdf, "Base Color")
    if not base.is_linked:
        base.default_value = bh.srgb_to_linear(tint) + (1.0,)


def finish_now(ctx=None) -> None:
    """Wait for the running job and apply it completely (before saving the .blend)."""
    sess = _session.get()
    job = sess.job
    if job is None:
        return
    job.wait()
    while not poll(ctx):
        pass
