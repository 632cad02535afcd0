"""Handlers: the mirror toggle and live update.

``depsgraph_update_post`` notices moved landmark empties (``landmarks_changed``): with *mirror* on
it moves each one's partner (landmarks83.mirror_permutation) by the mirror image of its move
(x negated), keeping the sketch's own asymmetry; with *live update* on it asks for a re-solve. A ``bpy.app.timers`` callback
(``live_step``) throttles the re-solves (Throttle.interval) and re-synthesises the texture once
the landmarks have been still for Throttle.settle seconds (the drag ended). In background mode
timers do not fire: call ``live_step`` or ``live_resolve`` directly.
"""

import time

import bpy
import numpy as np
from bpy.app.handlers import persistent

from . import operators as ops
from facesketch.core import blender_logic as bl
from facesketch.core import session as _session

_TIMER_SCENE = {"name": None}


def landmarks_changed(scene):
    """Look for moved landmarks; mirror them and request a live re-solve. Returns the moved
    indices (also those moved by the mirror)."""
    empties = ops.landmark_empties(scene, required=False)
    if empties is None:
        return []
    sess = _session.get()
    local = ops.empties_local(empties)
    prev = None if sess.tracker.last is None else sess.tracker.last.copy()
    moved = sess.tracker.changed(local)
    if len(moved) == 0:
        return []
    s = scene.facesketch
    for i in moved:
        empties[i]["fs_placed"] = True
    moved = list(moved)
    if s.mirror and prev is not None and len(moved) < 83:
        perm = sess.mirror_permutation()
        new = bl.mirror_deltas(prev, local, moved, perm)
        partners = [int(perm[i]) for i in moved if perm[i] != i and perm[i] not in moved]
        for j in partners:
            empties[j].location = tuple(new[j])
            empties[j]["fs_placed"] = True
        sess.tracker.remember(new)
        moved += partners
    if s.live_update:
        live_request(scene)
    return moved


@persistent
def on_depsgraph_update(scene, depsgraph=None):
    try:
        if depsgraph is not None:
            coll = bpy.data.collections.get(bl.LANDMARK_COLLECTION)
            if coll is None:
                return
            hit = False
            for u in depsgraph.updates:
                idb = u.id
                if isinstance(idb, bpy.types.Object) and u.is_updated_transform and \
                        "fs_index" in idb.original:
                    hit = True
                    break
            if not hit:
                return
        landmarks_changed(scene)
    except Exception as exc:  # noqa: BLE001 - a handler must never raise
        print(f"FaceSketch: landmark handler: {exc}")


def live_request(scene):
    sess = _session.get()
    sess.throttle.request()
    _TIMER_SCENE["name"] = scene.name
    if not bpy.app.timers.is_registered(_live_timer):
        bpy.app.timers.register(_live_timer, first_interval=sess.throttle.interval)


def live_resolve(context=None, scene=None):
    """Re-solve the surface from the current landmarks with the cached model and write the
    vertices into FaceSketch Face (no texture). Returns the wall time in ms."""
    t0 = time.perf_counter()
    context = context or bpy.context
    scene = scene or context.scene
    if bpy.data.objects.get(bl.FACE_OBJECT) is None:
        return None
    sess = _session.get()
    if not sess.is_loaded(ops.model_dir(context)):
        # a reopened .blend (or a new session) with Live update on: the face was reconstructed
        # before, so load the model now rather than ignore the drag
        with ops._Progress(_Ctx(context, scene)) as progress:
            _status(context, "FaceSketch: loading the model for live update")
            try:
                ops.reconstructor(_Ctx(context, scene), progress)
            finally:
                _status(context, None)
    rec = ops.reconstructor(_Ctx(context, scene))
    ops.solve_face(_Ctx(context, scene), rec, with_texture=False)
    sess.throttle.ran()
    ms = (time.perf_counter() - t0) * 1000.0
    sess.timings.append(ms)
    return ms


def live_retexture(context=None, scene=None):
    """Re-synthesise the face texture for the current landmarks (the drag ended)."""
    context = context or bpy.context
    scene = scene or context.scene
    sess = _session.get()
    obj = bpy.data.objects.get(bl.FACE_OBJECT)
    if obj is None or sess.last_solve is None or not sess.is_loaded(ops.model_dir(context)):
        sess.throttle.textured()
        return
    ctx = _Ctx(context, scene)
    rec = ops.reconstructor(ctx)
    img, _r, synth = ops.synthesize_texture(ctx, rec, sess.last_solve.landmarks3d)
    ops.image_from_array(bl.FACE_OBJECT + " Texture", img)
    follow_cartoon(ctx, rec, img, synth)
    sess.throttle.textured()


def follow_cartoon(ctx, rec, human_texture, synth):
    """The cartoon made from the face follows it once the drag ends (surface and texture)."""
    toon = bpy.data.objects.get(bl.CARTOON_OBJECT)
    s = ctx.scene.facesketch
    if toon is None or s.cartoon_object is None or not s.cartoon_follows:
        return False
    ops.build_cartoon(ctx, rec, None, human_texture, synth)
    return True


def _status(context, text):
    wm = getattr(context, "workspace", None)
    try:
        if wm is not None:
            wm.status_text_set(text)
    except Exception:  # noqa: BLE001 - status text is cosmetic
        pass


class _Ctx:
    """The bits of a context the helpers use, for timers (whose context has no scene)."""

    def __init__(self, context, scene):
        self.scene = scene
        self.preferences = context.preferences
        self.window_manager = getattr(context, "window_manager", None)
        self.view_layer = getattr(context, "view_layer", None)


def live_step():
    """One timer tick: re-solve if due, re-texture if settled. Returns the next delay."""
    sess = _session.get()
    scene = bpy.data.scenes.get(_TIMER_SCENE["name"] or "") or bpy.context.scene
    try:
        if not scene.facesketch.live_update:
            sess.throttle.pending = False
            return None
        if sess.throttle.due():
            live_resolve(bpy.context, scene)
        elif sess.throttle.settled():
            live_retexture(bpy.context, scene)
    except Exception as exc:  # noqa: BLE001 - a timer must never raise
        print(f"FaceSketch: live update: {exc}")
        sess.throttle.pending = False
        sess.throttle.textured()
        return None
    return sess.throttle.next_delay()


def _live_timer():
    return live_step()


@persistent
def on_reset(*_args):
    """After undo/redo/file load the remembered positions are stale."""
    sess = _session.get()
    sess.tracker.reset()
    sess.throttle.pending = False
    try:
        scene = bpy.context.scene
        empties = ops.landmark_empties(scene, required=False)
        if empties is not None:
            sess.tracker.remember(ops.empties_local(empties))
    except Exception:  # noqa: BLE001
        pass


def rearm_step():
    """After a .blend with Live update on is opened: load the model so the first drag re-solves
    at once (the drag would load it too). Returns None (a one-shot timer)."""
    try:
        scene = bpy.context.scene
        if scene is None or not scene.facesketch.live_update or \
                bpy.data.objects.get(bl.FACE_OBJECT) is None:
            return None
        ctx = _Ctx(bpy.context, scene)
        if not _session.get().is_loaded(ops.model_dir(ctx)):
            with ops._Progress(ctx) as progress:
                ops.reconstructor(ctx, progress)
    except Exception as exc:  # noqa: BLE001 - a timer must never raise
        print(f"FaceSketch: live update after loading: {exc}")
    return None


def _rearm_timer():
    return rearm_step()


@persistent
def on_load_post(*args):
    on_reset(*args)
    try:
        if bpy.context.scene.facesketch.live_update and \
                not bpy.app.timers.is_registered(_rearm_timer):
            bpy.app.timers.register(_rearm_timer, first_interval=0.2)
    except Exception as exc:  # noqa: BLE001
        print(f"FaceSketch: load_post: {exc}")


_HANDLERS = (("depsgraph_update_post", on_depsgraph_update), ("undo_post", on_reset),
             ("redo_post", on_reset), ("load_post", on_load_post))


def register():
    for name, fn in _HANDLERS:
        lst = getattr(bpy.app.handlers, name)
        if fn not in lst:
            lst.append(fn)


def unregister():
    for name, fn in _HANDLERS:
        lst = getattr(bpy.app.handlers, name)
        while fn in lst:
            lst.remove(fn)
    for t in (_live_timer, _rearm_timer):
        if bpy.app.timers.is_registered(t):
            bpy.app.timers.unregister(t)
