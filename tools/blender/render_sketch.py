"""Render a face OBJ as a pen-sketch line drawing (runs inside Blender).

    blender --background --factory-startup --python-exit-code 1 \
        --python tools/blender/render_sketch.py -- \
        --obj FACE.obj --out SKETCH.png --size 1024 --distance-mm 650 --focal-px 2329.6 \
        [--landmark-vertices IDS.json --landmarks-out LANDMARKS.json] [--grayscale]

The OBJ is in the model frame (mm, +Y up, face toward +Z). It is imported into Blender's Z-up,
face-toward -Y frame, (x, y, z)_model -> (x, -z, y)_blender, scaled mm -> m. A perspective
camera sits on the face's viewing axis, D mm in front of the model origin, looking at it; the
sensor and lens are set so the focal length is exactly F pixels and the principal point is the
image centre. The fill is pure white (a white emission material on a white world, Standard view
transform) and Freestyle draws the silhouette, border, crease and contour edges in black.

With --landmarks-out the listed template vertices (a JSON list of 83 vertex ids) are projected
with the same camera (bpy_extras.object_utils.world_to_camera_view) and written as a FaceSketch
landmark file (INTERFACE.md): pixels, origin top-left, y down.

The scene pieces live in fs_sketch.py (shared with the batch renderer render_sketches.py).
"""

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bpy  # noqa: E402
from fs_scene import clear_scene, import_obj  # noqa: E402
from fs_sketch import (add_camera, check_vertex_order, landmark_doc, mark_loops,  # noqa: E402
                       project_landmarks, read_obj_vertices, set_png_output, setup_render,
                       white_material, white_world, write_json)


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    p = argparse.ArgumentParser(prog="render_sketch.py")
    p.add_argument("--obj", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--size", type=int, default=1024)
    p.add_argument("--distance-mm", type=float, required=True)
    p.add_argument("--focal-px", type=float, required=True)
    p.add_argument("--line-px", type=float, default=2.0, help="Freestyle line thickness in pixels")
    p.add_argument("--crease-deg", type=float, default=140.0, help="Freestyle crease angle")
    p.add_argument("--smooth-px", type=float, default=8.0,
                   help="Bezier smoothing error of the strokes in pixels (0: none)")
    p.add_argument("--grayscale", action="store_true", help="write an 8-bit grayscale PNG")
    p.add_argument("--mark-loops", help="JSON file: closed loops of vertex ids (e.g. the lip "
                   "border and brow outlines) drawn as lines along the mesh's shortest edge paths")
    p.add_argument("--landmark-vertices", help="JSON file: list of the 83 template vertex ids")
    p.add_argument("--landmarks-out", help="write the projected landmarks to this file")
    a = p.parse_args(argv)
    if bool(a.landmark_vertices) != bool(a.landmarks_out):
        p.error("--landmark-vertices and --landmarks-out go together")
    return a


def main():
    a = parse_args()
    t0 = time.perf_counter()
    clear_scene()
    scene = bpy.context.scene
    src = read_obj_vertices(a.obj)
    obj = import_obj(os.path.abspath(a.obj), validate=False)
    err = check_vertex_order(obj, src)
    if a.mark_loops:
        with open(a.mark_loops, encoding="utf-8") as f:
            n = mark_loops(obj, json.load(f))
        print(f"render_sketch: marked {n} feature edges")
    white_material(obj)
    white_world(scene)
    cam = add_camera(scene, a.size, a.distance_mm, a.focal_px)
    setup_render(scene, a.size, a.line_px, a.crease_deg, a.smooth_px)

    out = os.path.abspath(a.out)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    set_png_output(scene, out, grayscale=a.grayscale)
    t1 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    t2 = time.perf_counter()
    print(f"render_sketch: wrote {out} ({a.size} px, lens {cam.data.lens:.4f} mm on "
          f"{cam.data.sensor_width} mm sensor, import check {err:.2e} mm, "
          f"render {t2 - t1:.2f} s, total {t2 - t0:.2f} s)")

    if a.landmarks_out:
        with open(a.landmark_vertices, encoding="utf-8") as f:
            ids = [int(i) for i in json.load(f)]
        if len(ids) != 83:
            raise RuntimeError(f"{a.landmark_vertices}: expected 83 vertex ids, got {len(ids)}")
        pts = project_landmarks(scene, cam, obj, ids, a.size)
        doc = landmark_doc(a.size, a.focal_px, os.path.basename(out), pts)
        lo = write_json(a.landmarks_out, doc)
        print(f"render_sketch: wrote {lo} (83 landmarks)")


main()
