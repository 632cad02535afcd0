"""Render many face OBJs as pen-sketch line drawings in one Blender process (runs inside Blender).

    blender --background --factory-startup --python-exit-code 1 \
        --python tools/blender/render_sketches.py -- --jobs JOBS.json [--report R.json] [--threads N]

JOBS.json::

    {"landmark_vertices": [83 template vertex ids],
     "jobs": [{"obj": "face.obj", "out": "sketch.png", "landmarks_out": "sketch.json",
               "size": 1024, "distance_mm": 650.0, "focal_px": 2329.6,
               "yaw_deg": 0.0, "pitch_deg": 0.0, "roll_deg": 0.0,
               "line_px": 2.0, "crease_deg": 140.0, "smooth_px": 8.0,
               "sampling_px": 10.0,
               "loops": [{"vertices": [ids], "closed": true}, ...]}, ...]}

Relative paths are relative to JOBS.json. ``sampling_px`` (optional, default 10: Freestyle's
default, which render_sketch.py keeps) is the stroke resampling step before the Bezier
smoothing. Each job draws what render_sketch.py draws for the same parameters (fs_sketch.py;
pixel-identical for a job without rotation), after rotating the face about the model origin by
fs_sketch.model_rotation(yaw, pitch, roll) = Rz(roll) Rx(pitch) Ry(yaw) in the model frame (yaw
about model +Y, pitch about model +X, roll about the viewing axis), applied to the mesh, so the
landmark projection includes it. The PNG is 8-bit grayscale; the landmark file is
INTERFACE.md's (image size and basename, perspective camera with the focal length and the image
centre as principal point, 83 points in pixels from the top-left corner, y down).

The Bezier smoothing sometimes flings a stroke far out of the face (an overshoot at a cusp of a
coarsely sampled stroke, mostly in small images). Every render is therefore checked for ink
outside the face's projected bounding box (grown by line width + smoothing error + 2 px); when
there is some, the job is drawn again with half the sampling step (at most MAX_RETRIES times,
not below 1 px). The report records the step used, the retries and the stray pixels left.

The scene (world, material, camera, render and Freestyle settings) is built once; per job only
the face mesh is replaced and the camera and line style parameters are set. Cycles runs with
1 sample, no denoising, no bounces, adaptive sampling off and one tile (fast_settings; the
fill is pure white, so nothing else changes the drawing). A failed job is reported on stderr
(``render_sketches: FAILED job I/N (OUT): ...``) and the others still run; the exit status is 1
when any job failed. One line per job on stdout:
``render_sketches: job I/N ok SIZE px render R s total T s retries K stray S OUT``.
``--report`` writes {"jobs": [{"out", "landmarks_out", "render_s", "total_s", "sampling_px",
"retries", "stray_px"} or {"out", "failed": true}, ...]}. ``--threads N`` fixes Cycles' render
threads (default: all cores).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import traceback

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_scene import MM, clear_scene, import_obj  # noqa: E402
from fs_sketch import (add_camera, check_vertex_order, landmark_doc, mark_loops,  # noqa: E402
                       project_landmarks, read_obj_vertices, rotate_face, set_camera,
                       set_png_output, set_style, setup_render, white_material, white_world,
                       write_json)

NUM_LANDMARKS = 83
#: Stroke resampling step (px) when a job gives none: Freestyle's default, as render_sketch.py.
DEFAULT_SAMPLING_PX = 10.0
#: A render with stray ink is drawn again with half the sampling step, at most this often.
MAX_RETRIES = 3
MIN_SAMPLING_PX = 1.0
#: zlib effort of the PNG writer (render_sketch.py: 100); the pixels do not depend on it.
PNG_COMPRESSION = 90
JOB_KEYS = ("obj", "out", "landmarks_out", "size", "distance_mm", "focal_px", "yaw_deg",
            "pitch_deg", "roll_deg", "line_px", "crease_deg", "smooth_px")


def parse_args(argv=None):
    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    p = argparse.ArgumentParser(prog="render_sketches.py")
    p.add_argument("--jobs", required=True, help="the JOBS.json file")
    p.add_argument("--threads", type=int, default=0, help="Cycles render threads (0: all cores)")
    p.add_argument("--report", help="write per-job results (times, retries, failures) as JSON")
    return p.parse_args(argv)


class SketchRenderer:
    """The reusable sketch scene: build once, then render() any number of jobs."""

    def __init__(self, threads: int = 0):
        clear_scene()
        self.scene = bpy.context.scene
        self.material = None
        self.obj = None
        white_world(self.scene)
        self.cam = add_camera(self.scene, 1024, 650.0, 2000.0)
        setup_render(self.scene, 1024, 2.0, 140.0, 8.0)
        fast_settings(self.scene)
        r = self.scene.render
        if threads > 0:
            r.threads_mode = "FIXED"
            r.threads = threads
        else:
            r.threads_mode = "AUTO"

    def _replace_face(self, path: str):
        # every mesh goes, also one a failed job left behind
        self.obj = None
        for o in [o for o in bpy.data.objects if o.type == "MESH"]:
            bpy.data.objects.remove(o, do_unlink=True)
        for me in [me for me in bpy.data.meshes if me.users == 0]:
            bpy.data.meshes.remove(me)
        for o in list(bpy.context.selected_objects):
            o.select_set(False)
        src = read_obj_vertices(path)
        obj = import_obj(path, validate=False)
        check_vertex_order(obj, src)
        self.obj = obj
        return obj

    def render(self, job: dict, ids) -> dict:
        """Render one job; returns {"out", "landmarks_out", "render_s", "total_s",
        "sampling_px", "retries", "stray_px"}."""
        t0 = time.perf_counter()
        missing = [k for k in JOB_KEYS if k not in job]
        if missing:
            raise ValueError(f"job lacks {', '.join(missing)}")
        size = int(job["size"])
        obj = self._replace_face(os.path.abspath(job["obj"]))
        rotate_face(obj, float(job["yaw_deg"]), float(job["pitch_deg"]), float(job["roll_deg"]))
        if job.get("loops"):
            mark_loops(obj, job["loops"])
        self.material = white_material(obj, self.material)
        set_camera(self.cam, size, float(job["distance_mm"]), float(job["focal_px"]))
        sampling = float(job.get("sampling_px", DEFAULT_SAMPLING_PX))
        bpy.context.view_layer.update()

        out = os.path.abspath(job["out"])
        os.makedirs(os.path.dirname(out), exist_ok=True)
        set_png_output(self.scene, out, grayscale=True)
        self.scene.render.image_settings.compression = PNG_COMPRESSION
        margin = 2.0 + float(job["line_px"]) + float(job["smooth_px"])
        render_s = 0.0
        retries = 0
        while True:
            set_style(self.scene, size, float(job["line_px"]), float(job["crease_deg"]),
                      float(job["smooth_px"]), sampling)
            t1 = time.perf_counter()
            bpy.ops.render.render(write_still=True)
            render_s += time.perf_counter() - t1
            if not os.path.isfile(out):
                raise RuntimeError(f"{out}: Blender did not write the image")
            stray = stray_ink(out, size, face_box(obj, size, float(job["distance_mm"]),
                                                   float(job["focal_px"]), margin))
            if stray == 0 or retries >= MAX_RETRIES or sampling <= MIN_SAMPLING_PX:
                break
            # a Bezier overshoot of the smoothing: draw again from finer stroke samples
            retries += 1
            sampling = max(MIN_SAMPLING_PX, sampling / 2.0)

        pts = project_landmarks(self.scene, self.cam, obj, ids, size)
        doc = landmark_doc(size, float(job["focal_px"]), os.path.basename(out), pts)
        lo = write_json(job["landmarks_out"], doc)
        return {"out": out, "landmarks_out": lo, "render_s": render_s,
                "total_s": time.perf_counter() - t0, "sampling_px": sampling,
                "retries": retries, "stray_px": stray}


def face_box(obj, size: int, distance_mm: float, focal_px: float, margin: float):
    """(x0, y0, x1, y1): the pixel bounding box of every mesh vertex seen by the sketch camera
    (at (0, -D, 0) looking along +Y, up +Z), grown by ``margin`` pixels."""
    me = obj.data
    co = np.empty(len(me.vertices) * 3, np.float64)
    me.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    depth = co[:, 1] + distance_mm * MM
    x = size / 2.0 + focal_px * co[:, 0] / depth
    y = size / 2.0 - focal_px * co[:, 2] / depth
    return x.min() - margin, y.min() - margin, x.max() + margin, y.max() + margin


def stray_ink(path: str, size: int, box) -> int:
    """Ink pixels (< 50 % grey) of the written image outside ``box``: a stroke the Bezier
    smoothing flung out of the face."""
    img = bpy.data.images.load(path, check_existing=False)
    try:
        w, h = img.size
        px = np.empty(w * h * img.channels, np.float32)
        img.pixels.foreach_get(px)
        grey = px.reshape(h, w, img.channels)[::-1, :, 0]   # Blender's rows are bottom-up
    finally:
        bpy.data.images.remove(img)
    yy, xx = np.nonzero(grey < 0.5)
    x0, y0, x1, y1 = box
    inside = (xx + 0.5 >= x0) & (xx + 0.5 <= x1) & (yy + 0.5 >= y0) & (yy + 0.5 <= y1)
    return int((~inside).sum())


def fast_settings(scene) -> None:
    """The cheapest Cycles settings for a drawing whose fill is pure white: one sample, no
    denoising, adaptive sampling, light paths, caustics or motion blur, one tile per image,
    no compositing/sequencer passes, and the render result not kept for display."""
    c = scene.cycles
    c.samples = 1
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.max_bounces = 0
    c.diffuse_bounces = c.glossy_bounces = c.transmission_bounces = 0
    c.volume_bounces = c.transparent_max_bounces = 0
    c.caustics_reflective = c.caustics_refractive = False
    c.use_auto_tile = False
    r = scene.render
    r.use_motion_blur = False
    r.use_compositing = False
    r.use_sequencer = False
    r.use_persistent_data = False
    r.use_lock_interface = True


def resolve(base: str, p: str) -> str:
    return p if os.path.isabs(p) else os.path.join(base, p)


def load_jobs(path: str) -> tuple[list[int], list[dict]]:
    """The landmark ids and the jobs of JOBS.json, with paths made absolute."""
    with open(path, encoding="utf-8") as f:
        doc = json.load(f)
    base = os.path.dirname(os.path.abspath(path))
    ids = [int(i) for i in doc.get("landmark_vertices", [])]
    if len(ids) != NUM_LANDMARKS:
        raise ValueError(f"{path}: landmark_vertices must hold {NUM_LANDMARKS} ids, got {len(ids)}")
    jobs = []
    for j in doc.get("jobs", []):
        j = dict(j)
        for k in ("obj", "out", "landmarks_out"):
            if k in j:
                j[k] = resolve(base, j[k])
        jobs.append(j)
    return ids, jobs


def run_jobs(ids, jobs, threads: int = 0, log=print) -> list[dict | None]:
    """Render every job; returns one result per job (None where it failed)."""
    renderer = SketchRenderer(threads)
    results = []
    n = len(jobs)
    for k, job in enumerate(jobs, 1):
        try:
            res = renderer.render(job, ids)
        except Exception as exc:  # report and go on with the others
            traceback.print_exc()
            print(f"render_sketches: FAILED job {k}/{n} ({job.get('out')}): "
                  f"{type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
            results.append(None)
            continue
        log(f"render_sketches: job {k}/{n} ok {int(job['size'])} px render "
            f"{res['render_s']:.2f} s total {res['total_s']:.2f} s retries {res['retries']} "
            f"stray {res['stray_px']} {res['out']}")
        sys.stdout.flush()
        results.append(res)
    return results


def main() -> int:
    a = parse_args()
    t0 = time.perf_counter()
    ids, jobs = load_jobs(a.jobs)
    results = run_jobs(ids, jobs, a.threads)
    failed = sum(r is None for r in results)
    if a.report:
        write_json(a.report, {"jobs": [r if r is not None else {"out": j.get("out"), "failed": True}
                                       for r, j in zip(results, jobs)]})
    dt = time.perf_counter() - t0
    print(f"render_sketches: {len(jobs) - failed}/{len(jobs)} rendered in {dt:.1f} s"
          + (f", {failed} FAILED" if failed else ""), flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
