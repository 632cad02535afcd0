"""Blender UI scenario: undo and redo of every add-on operator in the example workflow.

``bpy.ops.ed.undo()`` needs a window (its poll fails in --background), so this script runs in
a real Blender UI under Xvfb:

    xvfb-run -a -s "-screen 0 1280x1024x24" blender --factory-startup --python-exit-code 1 \
        --python blender_tests/ui_addon_undo.py

(CTest: blender.ui_addon_undo, registered only when xvfb-run is found.)

The UI exists only after startup, so everything runs from a ``bpy.app.timers`` callback, one
step per tick (so that the event loop - notifiers, depsgraph, the add-on's depsgraph handler -
runs between the steps). After installing the zip into a private script folder
(fs_addon_util.install_addon), for each operator of the workflow on the bundled example:

1. take a snapshot of the scene, run the operator in a window/3D-view context override with
   undo=True (as a click in the UI does; a plain Python call pushes no undo step);
2. next tick: snapshot "after" (it must differ from "before"), then ``ed.undo()``;
3. check the scene equals "before", right after the undo and again one tick later; ``ed.redo()``;
4. check it equals "after", right after the redo and again one tick later.

The snapshot: object names with type, data, parent, collections and world location; collection
names and members; image names, sizes, packed state and mean pixel value; mesh vertex
count and coordinate checksum; material names; the FaceSketch scene settings that the
operators write (sketch/cartoon object, camera, landmark source). Prints "ok: undo <op>",
"ok: redo <op>" or "FAIL: ..." lines and ends Blender with os._exit(0/1) (sys.exit inside a
timer would not end it). A watchdog fails the run after 150 s.
"""

import os
import sys
import threading
import time
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import EXAMPLE, REPO  # noqa: E402

WATCHDOG_S = 300.0
TICK_S = 0.1
T0 = time.perf_counter()
FAILS = []

WORKFLOW = [  # (operator, keyword arguments, whether it changes the scene)
    ("import_sketch", {"filepath": str(EXAMPLE / "sketch.png")}, True),
    ("place_landmarks", {}, True),
    ("load_model", {}, True),  # the first load fills the skin-tone swatches
    ("detect_landmarks", {}, True),
    ("load_landmarks", {"filepath": str(EXAMPLE / "sketch_landmarks.json")}, True),
    ("mirror_landmarks", {}, True),
    ("set_skin_tone", {"index": 4}, True),
    ("save_landmarks", {"filepath": str(Path(os.environ.get("FACESKETCH_TEST_TMP", "/tmp"))
                                        / "undo_saved.json")}, False),
    ("reconstruct", {}, True),
    ("import_cs_face", {"filepath": str(REPO / "data" / "cartoon" / "toon" / "face.obj")}, True),
    ("make_cartoon", {}, True),
    ("import_bundled_cs_face", {}, True),
    ("new_cs_face", {}, True),
]


def log(msg):
    print(f"[{time.perf_counter() - T0:6.1f} s] {msg}", flush=True)


def fail(msg):
    FAILS.append(msg)
    print(f"FAIL: undo scenario: {msg}", flush=True)


def finish(code=None):
    dt = time.perf_counter() - T0
    if code is None:
        code = 1 if FAILS else 0
    if FAILS:
        print(f"FAIL: undo scenario: {len(FAILS)} check(s) failed in {dt:.1f} s:", flush=True)
        for f in FAILS:
            print(f"  - {f}", flush=True)
    else:
        print(f"ok: undo scenario: {len(WORKFLOW)} operators undone and redone in {dt:.1f} s",
              flush=True)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # a timer cannot end Blender with sys.exit; also skips add-on teardown


# ---------------------------------------------------------------- watchdogs
def _watchdog_timer():
    fail(f"watchdog: not finished after {WATCHDOG_S:.0f} s")
    finish(1)


def _watchdog_thread():
    # Backup in case the main thread is stuck and timers no longer fire.
    time.sleep(WATCHDOG_S + 10.0)
    print(f"FAIL: undo scenario: watchdog thread: not finished after {WATCHDOG_S + 10:.0f} s",
          flush=True)
    os._exit(1)


# ---------------------------------------------------------------- context and snapshot
def ui_context():
    """window, a VIEW_3D area and its WINDOW region (re-fetched every tick)."""
    wm = bpy.context.window_manager
    for win in wm.windows:
        for area in win.screen.areas:
            if area.type == 'VIEW_3D':
                region = next((r for r in area.regions if r.type == 'WINDOW'), None)
                if region is not None:
                    return dict(window=win, area=area, region=region)
    raise RuntimeError("no window with a 3D view")


def _vec(v):
    return tuple(round(float(x), 6) for x in v)


def snapshot():
    """The scene state the operators change (call inside the context override)."""
    scene = bpy.context.scene
    objects = {}
    for o in bpy.data.objects:
        objects[o.name] = (o.type, o.data.name if o.data is not None else None,
                           o.parent.name if o.parent else None,
                           tuple(sorted(c.name for c in o.users_collection)),
                           _vec(o.matrix_world.translation), o.name in scene.objects,
                           o.get("fs_placed"))
    collections = {c.name: tuple(sorted(o.name for o in c.objects)) for c in bpy.data.collections}
    images = {}
    for im in bpy.data.images:
        w, h = im.size
        mean = None
        if w and h:
            px = np.empty(w * h * im.channels, np.float32)
            im.pixels.foreach_get(px)
            mean = round(float(px.mean()), 4)
        images[im.name] = ((w, h), im.packed_file is not None, mean)
    meshes = {}
    for me in bpy.data.meshes:
        co = np.empty(len(me.vertices) * 3, np.float32)
        me.vertices.foreach_get("co", co)
        meshes[me.name] = (len(me.vertices), len(me.polygons), round(float(np.abs(co).sum()), 4))
    s = scene.facesketch
    settings = {
        "sketch_object": s.sketch_object.name if s.sketch_object else None,
        "cartoon_object": s.cartoon_object.name if s.cartoon_object else None,
        "camera_json": s.camera_json,
        "landmark_source": s.landmark_source,
        "skin_tone": s.skin_tone,
        "swatches": len(s.skin_swatches),
    }
    return {"objects": objects, "collections": collections, "images": images,
            "image count": len(bpy.data.images), "meshes": meshes,
            "materials": tuple(sorted(m.name for m in bpy.data.materials)),
            "facesketch settings": settings}


def summary(st):
    return (f"{len(st['objects'])} objects, {len(st['collections'])} collections, "
            f"{st['image count']} images, {len(st['meshes'])} meshes")


def diff(a, b):
    """Short description of how snapshot b differs from a ('' if equal)."""
    out = []
    for key in a:
        x, y = a[key], b[key]
        if x == y:
            continue
        if isinstance(x, dict):
            gone = sorted(set(x) - set(y))
            new = sorted(set(y) - set(x))
            changed = sorted(k for k in set(x) & set(y) if x[k] != y[k])
            parts = []
            if gone:
                parts.append(f"missing {gone[:5]}{'...' if len(gone) > 5 else ''}")
            if new:
                parts.append(f"extra {new[:5]}{'...' if len(new) > 5 else ''}")
            for k in changed[:3]:
                parts.append(f"{k!r}: {x[k]!r} -> {y[k]!r}")
            if len(changed) > 3:
                parts.append(f"... {len(changed)} changed")
            out.append(f"{key}: " + "; ".join(parts))
        else:
            out.append(f"{key}: {x!r} -> {y!r}")
    return " | ".join(out)


# ---------------------------------------------------------------- the steps
def install():
    from fs_addon_util import install_addon

    try:
        tmp, _fs = install_addon()
    except SystemExit:
        fail("installing the add-on failed")
        finish(1)
    log(f"add-on installed (private scripts in {tmp})")


def make_steps():
    steps = [install]
    for op, kw, changes in WORKFLOW:
        st = {"changes": changes}

        def run(op=op, kw=kw, st=st):
            st["before"] = snapshot()
            t = time.perf_counter()
            r = getattr(bpy.ops.facesketch, op)('EXEC_DEFAULT', True, **kw)
            st["ms"] = (time.perf_counter() - t) * 1000.0
            if r != {'FINISHED'}:
                fail(f"{op} returned {r}")
                finish(1)  # the rest of the workflow depends on it
            log(f"{op}: FINISHED in {st['ms']:.0f} ms")

        def undo(op=op, st=st):
            st["after"] = snapshot()
            if not st["changes"]:  # e.g. save_landmarks: the scene must stay as it was
                d = diff(st["before"], st["after"])
                if d:
                    fail(f"{op} changed the scene: {d}")
                else:
                    print(f"ok: {op} leaves the scene unchanged", flush=True)
                st["skip"] = True
                return
            if st["after"] == st["before"]:
                fail(f"{op} did not change the snapshot: the undo check would be void")
            log(f"{op}: before {summary(st['before'])}; after {summary(st['after'])}")
            if not bpy.ops.ed.undo.poll():
                fail(f"undo {op}: ed.undo.poll() is False: no undo step to go back to (did {op} "
                     "push one?)")
                finish(1)
            r = bpy.ops.ed.undo()
            if r != {'FINISHED'}:
                fail(f"ed.undo() after {op} returned {r}")
                return
            d = diff(st["before"], snapshot())
            st["undo_now"] = d
            if d:
                fail(f"undo {op}: right after ed.undo() the scene differs from before {op}: {d}")

        def check_undo(op=op, st=st):
            if st.get("skip"):
                return
            d = diff(st["before"], snapshot())
            if d:
                fail(f"undo {op}: one tick after ed.undo() the scene differs from before {op}: {d}")
            elif not st.get("undo_now"):
                print(f"ok: undo {op}", flush=True)
            if not bpy.ops.ed.redo.poll():
                fail(f"redo {op}: ed.redo.poll() is False after the undo")
                finish(1)
            r = bpy.ops.ed.redo()
            if r != {'FINISHED'}:
                fail(f"ed.redo() after undoing {op} returned {r}")
                return
            d = diff(st["after"], snapshot())
            st["redo_now"] = d
            if d:
                fail(f"redo {op}: right after ed.redo() the scene differs from after {op}: {d}")

        def check_redo(op=op, st=st):
            if st.get("skip"):
                return
            d = diff(st["after"], snapshot())
            if d:
                fail(f"redo {op}: one tick after ed.redo() the scene differs from after {op}: {d}")
            elif not st.get("redo_now"):
                print(f"ok: redo {op}", flush=True)

        for fn in (run, undo, check_undo, check_redo):
            fn.__name__ = f"{fn.__name__} {op}"
        steps += [run, undo, check_undo, check_redo]
    return steps


STEPS = make_steps()


def tick():
    if not STEPS:
        finish()
    step = STEPS.pop(0)
    try:
        ctx = ui_context()
        with bpy.context.temp_override(**ctx):
            step()
    except Exception as exc:  # noqa: BLE001 - a timer must end Blender, not just print
        traceback.print_exc()
        fail(f"{getattr(step, '__name__', step)}: {type(exc).__name__}: {exc}")
        finish(1)
    return TICK_S


threading.Thread(target=_watchdog_thread, daemon=True).start()
bpy.app.timers.register(_watchdog_timer, first_interval=WATCHDOG_S, persistent=True)
bpy.app.timers.register(tick, first_interval=1.0, persistent=True)
