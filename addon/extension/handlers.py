"""Handlers: the mirror toggle and live update.

``depsgraph_update_post`` notices moved landmark empties (``landmarks_changed``): with *mirror* on
it moves each one's partner (landmarks83.mirror_permutation) by the mirror image of its move
(x negated), keeping the sketch's own asymmetry; with *live update* on it asks for a re-solve. A ``bpy.app.timers`` callback
(``live_step``) throttles the re-solves (Throttle.interval) and re-synthesises the texture once
the landmarks have been still for Throttle.settle seconds (the drag ended), in a background
thread (``texture_job``: the UI is not blocked; the timer applies the result). In background
mode timers do not fire: call ``live_step`` or ``live_resolve`` directly (the texture is then
rebuilt at once).
"""

import time

import bpy
import numpy as np
from bpy.app.handlers import persistent

from . import faces, head_objects, preferences, texture_job
from . import scene as sc
from .feedback import Progress
from facesketch.core import blender_head as bh
from facesketch.core import blender_logic as bl
from facesketch.core import session as _session
from facesketch.core.landmark_file import NUM_LANDMARKS

_TIMER_SCENE = {"name": None}


def landmarks_changed(scene):
    """Look for moved landmarks; mirror them and request a live re-solve. Returns the moved
    indices (also those moved by the mirror)."""
    empties = sc.landmark_empties(scene, required=False)
    if empties is None:
        return []
    sess = _session.get()
    local = sc.empties_local(empties)
    prev = None if sess.tracker.last is None else sess.tracker.last.copy()
    moved = sess.tracker.changed(local)
    if len(moved) == 0:
        return []
    s = scene.facesketch
    for i in moved:
        empties[i]["fs_placed"] = True
    moved = list(moved)
    if s.mirror and prev is not None and len(moved) < NUM_LANDMARKS:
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
    ctx = _Ctx(context, scene)
    rec = sess.loaded(preferences.model_dir(ctx))  # one stat: this runs many times a second
    if rec is None:
        # a reopened .blend (or a new session) with Live update on: the face was reconstructed
        # before, so load the model now rather than ignore the drag
        with Progress(ctx, "loading the model for live update", lazy=True) as progress:
            rec = sc.reconstructor(ctx, progress)
    face, solve = faces.solve_face(ctx, rec, with_texture=False)
    head_ms = head_objects.live_update(rec, face, solve.vertices)  # None: no head
    if head_ms is not None:
        head_objects.TIMINGS.append(head_ms)
    sess.throttle.ran()
    ms = (time.perf_counter() - t0) * 1000.0
    sess.timings.append(ms)
    return ms


def refresh_head_keys(ctx) -> bool:
    """The drag ended: the head's expression keys recomputed for its new shape (during the
    drag they kept the last deltas, basis + delta). ~10 ms, once per drag."""
    if bpy.data.objects.get(bh.HEAD_OBJECT) is None:
        return False
    rec = _session.get().loaded(preferences.model_dir(ctx))
    if rec is None:
        return False
    try:
        return head_objects.refresh_keys(rec)
    except (OSError, ValueError) as exc:
        print(f"FaceSketch: head shape keys: {exc}")
        return False


def live_retexture(context=None, scene=None, force=False):
    """Rebuild the face texture (and the cartoon's, when it follows) for the current landmarks
    now, waiting for it: what the timer does in the background once a drag ends. ``force``
    rebuilds the human texture even when the search picks the same faces."""
    context = context or bpy.context
    scene = scene or context.scene
    sess = _session.get()
    sess.throttle.textured()
    ctx = _Ctx(context, scene)
    refresh_head_keys(ctx)
    job = texture_job.start(ctx, scene, force=force)
    texture_job.finish_now(ctx)
    return job


class _Ctx:
    """The bits of a context the helpers use, for timers (whose context has no scene)."""

    def __init__(self, context, scene):
        self.scene = scene
        self.preferences = context.preferences
        self.window_manager = getattr(context, "window_manager", None)
        self.view_layer = getattr(context, "view_layer", None)


def live_step():
    """One timer tick: advance a running texture rebuild, re-solve if due, start the texture
    rebuild once the drag has ended. Returns the next delay (None: stop)."""
    sess = _session.get()
    scene = bpy.data.scenes.get(_TIMER_SCENE["name"] or "") or bpy.context.scene
    ctx = _Ctx(bpy.context, scene)
    try:
        idle = texture_job.poll(ctx)
        if not scene.facesketch.live_update:
            sess.throttle.pending = False
            return None if idle else texture_job.POLL_INTERVAL
        if sess.throttle.due():
            live_resolve(bpy.context, scene)
        elif idle and sess.throttle.settled():
            sess.throttle.textured()
            refresh_head_keys(ctx)
            texture_job.start(ctx, scene)  # in a thread; without timers: done at once
    except Exception as exc:  # noqa: BLE001 - a timer must never raise
        print(f"FaceSketch: live update: {exc}")
        sess.throttle.pending = False
        sess.throttle.textured()
        return None if sess.job is None else texture_job.POLL_INTERVAL
    delay = sess.throttle.next_delay()
    if sess.job is not None:
        delay = texture_job.POLL_INTERVAL if delay is None else min(delay, texture_job.POLL_INTERVAL)
    return delay


def _live_timer():
    return live_step()


@persistent
def on_reset(*_args):
    """After undo/redo/file load the remembered positions are stale."""
    sess = _session.get()
    sess.tracker.reset()
    sess.throttle.pending = False
    try:
        faces.discard_texture_job()  # it was for landmarks that undo or the load replaced
    except Exception:  # noqa: BLE001
        pass
    # the images are the undone (or loaded) ones now: the cached texture no longer says what
    # they hold
    sess.face_texture = sess.face_texture_key = None
    head_objects.forget()  # the head's cached deltas and part sources may be the undone ones
    try:  # an undo step taken mid-drag holds keys not rewritten yet: recompute them
        refresh_head_keys(_Ctx(bpy.context, bpy.context.scene))
    except Exception:  # noqa: BLE001
        pass
    try:
        scene = bpy.context.scene
        empties = sc.landmark_empties(scene, required=False)
        if empties is not None:
            sess.tracker.remember(sc.empties_local(empties))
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
        if _session.get().loaded(preferences.model_dir(ctx)) is None:
            with Progress(ctx, "loading the model for live update", lazy=True) as progress:
                sc.reconstructor(ctx, progress)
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


@persistent
def on_save_pre(*_args):
    """A texture rebuild still running (or not yet packed) goes into the saved .blend."""
    try:
        texture_job.finish_now()
    except Exception as exc:  # noqa: BLE001
        print(f"FaceSketch: save: {exc}")
    try:  # a drag not settled yet: the head's unused keys are written before the save
        if head_objects._KEYS.get("stale"):
            refresh_head_keys(_Ctx(bpy.context, bpy.context.scene))
    except Exception as exc:  # noqa: BLE001
        print(f"FaceSketch: save: {exc}")


_HANDLERS = (("depsgraph_update_post", on_depsgraph_update), ("undo_post", on_reset),
             ("redo_post", on_reset), ("load_post", on_load_post), ("save_pre", on_save_pre))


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
    try:
        faces.discard_texture_job()
    except Exception:  # noqa: BLE001
        pass
