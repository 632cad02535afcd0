"""Benchmark of the add-on inside Blender (not a test: prints medians, asserts nothing).

    python blender_tests/run_scenario.py --blender bpy-4.5 --exe VENV/bin/python \\
        --zip build/facesketch-extension.zip blender_tests/bench_addon.py

Prints the median wall and CPU time of: the first Reconstruct (model load included), a later
Reconstruct, one live re-solve (landmarks -> 3D -> MeshIK -> foreach_set -> placement), the
texture rebuild after a drag (at the preference's texture size, 1024 here), Make Cartoon, and
Detect Landmarks. Figures go into docs/addon.md.
"""

import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
from fs_addon_util import EXAMPLE, REPO, install_addon  # noqa: E402

N = int(os.environ.get("FACESKETCH_BENCH_N", "7"))
tmp, fs = install_addon(texture_size=int(os.environ.get("FACESKETCH_BENCH_TEXTURE", "1024")))
op = bpy.ops.facesketch
handlers, ops = fs.handlers, fs.operators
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
empties = ops.landmark_empties(scene)
samples = []
for k in range(max(N, 10)):
    empties[50].location.x += 0.0005 * (1 if k % 2 else -1)
    sess.tracker.remember(ops.empties_local(empties))
    samples.append(timed(lambda: handlers.live_resolve(bpy.context, scene)))
report("live re-solve", samples)
report("texture rebuild (drag end)",
       [timed(lambda: handlers.live_retexture(bpy.context, scene)) for _ in range(3)])
op.import_cs_face(filepath=str(REPO / "data" / "cartoon" / "toon" / "face.obj"))
report("make cartoon", [timed(op.make_cartoon) for _ in range(3)])
scene.facesketch.cartoon_follows = True
report("drag end, cartoon follows",
       [timed(lambda: handlers.live_retexture(bpy.context, scene)) for _ in range(3)])
report("detect landmarks", [timed(op.detect_landmarks) for _ in range(3)])
print(f"Blender {bpy.app.version_string}, {os.cpu_count()} CPUs", flush=True)
sys.stdout.flush()
os._exit(0)  # bpy as a module may crash at interpreter exit (see Checks.finish)
