"""Benchmark of the add-on inside Blender (not a test: prints medians, asserts nothing).

    python blender_tests/run_scenario.py --blender bpy-4.5 --exe VENV/bin/python \\
        --zip build/facesketch-extension.zip blender_tests/bench_addon.py

Prints the median wall and CPU time of: the first Reconstruct (model load included), a later
Reconstruct, one live re-solve (landmarks -> 3D -> the default method, and MeshIK ->
foreach_set -> placement), the texture rebuild after a drag (at the preference's texture size,
1024 here) run to the end,
Make Cartoon, and Detect Landmarks; and for the texture rebuild as a window session runs it
(texture_job in a thread, the timer's ticks polling it) how long the main thread is blocked:
the longest tick (the drag end's own tick included) and how late a 4 ms event-loop sleep
wakes up while the thread works. Figures go into docs/addon.md.
"""

import importlib
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
from fs_addon_util import EXAMPLE, MODULE, REPO, install_addon  # noqa: E402

N = int(os.environ.get("FACESKETCH_BENCH_N", "7"))
tmp, fs = install_addon(texture_size=int(os.environ.get("FACESKETCH_BENCH_TEXTURE", "1024")))
op = bpy.ops.facesketch
handlers, ops = fs.handlers, fs.operators
texture_job = importlib.import_module(f"{MODULE}.texture_job")
sess = fs.core.session.get()


def timed(call):
    w, c = time.perf_counter(), time.process_time()
    call()
    return (time.perf_counter() - w) * 1e3, (time.process_time() - c) * 1e3


def report(name, samples):
    wall = statistics.median(s[0] for s in samples)
    cpu = statistics.median(s[1] for s in samples)
    print(f"BENCH {name:<28} median wall {wall:8.1f} ms  cpu {cpu:8.1f} ms  "
          f"(n={len(samples)}, max wall {max(s[0] for s in samples):.1f} ms)", flush=True)


op.import_sketch(filepath=str(EXAMPLE / "sketch.png"))
op.load_landmarks(filepath=str(EXAMPLE / "sketch_landmarks.json"))
report("first reconstruct (+load)", [timed(op.reconstruct)])
report("reconstruct", [timed(op.reconstruct) for _ in range(3)])
scene = bpy.context.scene
empties = fs.scene.landmark_empties(scene)
samples = []
for k in range(max(N, 10)):
    empties[50].location.x += 0.0005 * (1 if k % 2 else -1)
    sess.tracker.remember(fs.scene.empties_local(empties))
    samples.append(timed(lambda: handlers.live_resolve(bpy.context, scene)))
report(f"live re-solve ({scene.facesketch.method.lower()})", samples)
# the paper's MeshIK when the default method is another one (auto)
if scene.facesketch.method != 'MESHIK':
    default_method = scene.facesketch.method
    scene.facesketch.method = 'MESHIK'
    samples = []
    for k in range(max(N, 10)):
        empties[50].location.x += 0.0005 * (1 if k % 2 else -1)
        sess.tracker.remember(fs.scene.empties_local(empties))
        samples.append(timed(lambda: handlers.live_resolve(bpy.context, scene)))
    report("live re-solve (meshik)", samples)
    scene.facesketch.method = default_method
# the head (Output: Head): Reconstruct, and what the head adds to a live re-solve
head_objects = importlib.import_module(f"{MODULE}.head_objects")
scene.facesketch.output = 'HEAD'
report("reconstruct (head)", [timed(op.reconstruct) for _ in range(3)])
samples, steps, face_ms = [], [], []
head_objects.TIMINGS.clear()
_solve_face = fs.faces.solve_face


def _timed_solve_face(*a, **k):
    t = time.perf_counter()
    try:
        return _solve_face(*a, **k)
    finally:
        face_ms.append((time.perf_counter() - t) * 1e3)


fs.faces.solve_face = _timed_solve_face
for k in range(max(N, 15)):
    empties[50].location.x += 0.0005 * (1 if k % 2 else -1)
    sess.tracker.remember(fs.scene.empties_local(empties))
    samples.append(timed(lambda: handlers.live_resolve(bpy.context, scene)))
    steps.append(dict(head_objects.LAST))
report("live re-solve (head)", samples)
print(f"BENCH {'  of which the head':<28} median wall {statistics.median(head_objects.TIMINGS):8.2f} ms"
      " (" + ", ".join(f"{k} {statistics.median(s[k] for s in steps):.2f}" for k in steps[0])
      + f" ms; n={len(steps)}); the face's solve_face {statistics.median(face_ms):.2f} ms",
      flush=True)
fs.faces.solve_face = _solve_face
if os.environ.get("FACESKETCH_BENCH_HEAD_ONLY"):
    sys.stdout.flush()
    os._exit(0)
scene.facesketch.output = 'FACE'
op.reconstruct()
report("texture rebuild, run to the end",
       [timed(lambda: handlers.live_retexture(bpy.context, scene, force=True)) for _ in range(3)])


def ui_block(force, n=5):
    """The texture rebuild at a drag end the way the timer runs it: (longest main-thread tick,
    latest wake-up of a 4 ms sleep, whole rebuild), all ms."""
    texture_job.ASYNC = True
    ctx = handlers._Ctx(bpy.context, scene)
    out = []
    for k in range(n):
        empties[50].location.x += 0.0005 * (1 if k % 2 else -1)
        sess.tracker.remember(fs.scene.empties_local(empties))
        handlers.live_resolve(bpy.context, scene)
        if force:
            sess.face_texture_key = None  # as if the search picked other faces
        w0 = time.perf_counter()
        texture_job.start(ctx, scene)
        ticks, late = [(time.perf_counter() - w0) * 1e3], [0.0]
        while sess.job is not None:
            t = time.perf_counter()
            time.sleep(0.004)  # the event loop, drawing
            t1 = time.perf_counter()
            late.append((t1 - t) * 1e3 - 4.0)
            texture_job.poll(ctx)
            ticks.append((time.perf_counter() - t1) * 1e3)
        out.append((max(ticks), max(late), (time.perf_counter() - w0) * 1e3))
    texture_job.ASYNC = False
    return out


def report_block(name, samples):
    print(f"BENCH {name:<28} longest tick median {statistics.median(s[0] for s in samples):6.1f} "
          f"ms (max {max(s[0] for s in samples):.1f}), sleep late by at most "
          f"{max(s[1] for s in samples):.1f} ms, rebuild {statistics.median(s[2] for s in samples):.0f}"
          f" ms wall (n={len(samples)})", flush=True)


report_block("UI block, drag end", ui_block(True))
report_block("UI block, same faces", ui_block(False))
op.import_cs_face(filepath=str(REPO / "data" / "cartoon" / "toon" / "face.obj"))
feedback_first = [timed(op.make_cartoon)]
report("first make cartoon", feedback_first)
report("make cartoon", [timed(op.make_cartoon) for _ in range(3)])
scene.facesketch.cartoon_follows = True
report("drag end + cartoon, to the end",
       [timed(lambda: handlers.live_retexture(bpy.context, scene, force=True)) for _ in range(3)])
report_block("UI block, + cartoon", ui_block(True))
scene.facesketch.cartoon_follows = False
report("detect landmarks", [timed(op.detect_landmarks) for _ in range(3)])
print(f"Blender {bpy.app.version_string}, {os.cpu_count()} CPUs", flush=True)
sys.stdout.flush()
os._exit(0)  # bpy as a module may crash at interpreter exit (see Checks.finish)
