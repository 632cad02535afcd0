"""Blender scenario: the batch sketch renderer (tools/blender/render_sketches.py) draws two small
sketches of a held-out face in this Blender, one of them rotated by yaw, pitch and roll. Its
landmark files must match an independent numpy pinhole projection of the rotated vertices
(< 0.5 px), and the PNGs (8-bit grayscale) must have dark ink at the projected outline
landmarks and none far outside the face.

Run: blender --background --factory-startup --python-exit-code 1 --python <this file>
(with PYTHONPATH=<repo>/addon, FACESKETCH_MODEL=<model>; FACESKETCH_NATIVE_DIR is not needed).
"""

import json
import math
import shutil
import struct
import sys
import tempfile
from pathlib import Path

import bpy
import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(REPO / "tools" / "blender"))

from fs_addon_util import Checks  # noqa: E402
import render_sketches  # noqa: E402
from facesketch.building import sketches  # noqa: E402
from facesketch.core.obj import write_obj  # noqa: E402
from facesketch.core.paths import model_dir  # noqa: E402

SIZE = 384
OUTLINE = range(68, 83)        # the 15 outline landmarks (landmarks83.json order)
INK_RADIUS_PX = 3.0


def reference_projection(v, size, distance, focal, yaw, pitch, roll):
    """Independent reference: rotate in the model frame (yaw about +Y, then pitch about +X,
    then roll about +Z), pinhole at (0, 0, D) looking along -Z, y down."""
    def rot(axis, deg):
        a = math.radians(deg)
        c, s = math.cos(a), math.sin(a)
        i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
        m = np.eye(3)
        m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
        return m
    w = v @ rot("y", yaw).T
    w = w @ rot("x", pitch).T
    w = w @ rot("z", roll).T
    depth = distance - w[:, 2]
    c = size / 2.0
    return np.stack([c + focal * w[:, 0] / depth, c - focal * w[:, 1] / depth], axis=1)


def read_gray(path):
    """The PNG's pixels as a top-row-first float array 0..1, and its (bit depth, colour type)."""
    head = Path(path).read_bytes()[:26]
    depth, ctype = struct.unpack(">BB", head[24:26])
    img = bpy.data.images.load(str(path), check_existing=False)
    w, h = img.size
    px = np.empty(w * h * img.channels, np.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    return px.reshape(h, w, -1)[::-1, :, 0], (depth, ctype)


c = Checks("render_sketches")
ids, verts, tris, uv, lm = sketches.load_split(model_dir(), "heldout")
v = verts[0]
tmp = Path(tempfile.mkdtemp(prefix="facesketch-sketches-test-"))
write_obj(tmp / "face.obj", v, tris, uv)

styles = []
for distance, fraction, yaw, pitch, roll in ((650.0, 0.7, 0.0, 0.0, 0.0),
                                             (800.0, 0.6, 4.0, -3.0, 2.5)):
    styles.append({"style": "test", "size": SIZE, "distance_mm": distance,
                   "focal_px": fraction * SIZE * distance / sketches.FIELD_MM,
                   "yaw_deg": yaw, "pitch_deg": pitch, "roll_deg": roll,
                   "line_px": 1.5, "crease_deg": 140.0, "smooth_px": 3.0,
                   "sampling_px": sketches.SAMPLING_PX_1024 * SIZE / 1024})
items = [{"subject": 0, "image": f"sketch_{k}.png", "landmarks": f"sketch_{k}.json", "style": st}
         for k, st in enumerate(styles)]
doc = sketches.build_jobs(items, {0: str(tmp / "face.obj")}, tmp, lm)
results = render_sketches.run_jobs(doc["landmark_vertices"], doc["jobs"])

projections = []
for it, res in zip(items, results):
    st = it["style"]
    name = it["image"]
    if not c.check(res is not None, f"{name}: the job failed"):
        continue
    png, lmf = tmp / it["image"], tmp / it["landmarks"]
    c.check(png.is_file() and lmf.is_file(), f"{name}: outputs not written")
    ld = json.loads(lmf.read_text())
    c.equal(ld["format"], "facesketch.landmarks", f"{name}: format")
    c.equal(ld["version"], 1, f"{name}: version")
    c.equal(ld["image"], {"width": SIZE, "height": SIZE, "path": name}, f"{name}: image")
    c.equal(ld["camera"]["model"], "perspective", f"{name}: camera model")
    c.check(abs(ld["camera"]["focal_length_px"] - st["focal_px"]) < 1e-9, f"{name}: focal length")
    c.equal(ld["camera"]["principal_point"], [SIZE / 2, SIZE / 2], f"{name}: principal point")
    pts = np.asarray(ld["points"], float)
    c.equal(pts.shape, (83, 2), f"{name}: points shape")
    ref = reference_projection(v[lm], SIZE, st["distance_mm"], st["focal_px"], st["yaw_deg"],
                               st["pitch_deg"], st["roll_deg"])
    err = np.linalg.norm(pts - ref, axis=1)
    print(f"{name}: Blender vs numpy projection max {err.max():.4f} px, mean {err.mean():.4f} px")
    c.check(err.max() < 0.5, f"{name}: landmarks differ from the numpy projection by "
                             f"{err.max():.3f} px")
    c.check(((pts > 0) & (pts < SIZE)).all(), f"{name}: a landmark lies outside the image")
    projections.append(pts)

    gray, (depth, ctype) = read_gray(png)
    c.equal((depth, ctype), (8, 0), f"{name}: PNG bit depth and colour type (8-bit grayscale)")
    c.equal(gray.shape, (SIZE, SIZE), f"{name}: image size")
    yy, xx = np.nonzero(gray < 0.5)
    ink = np.stack([xx + 0.5, yy + 0.5], axis=1)
    c.check(200 < len(ink) < 0.1 * SIZE * SIZE, f"{name}: {len(ink)} ink pixels")
    near = [float(np.min(np.linalg.norm(ink - pts[i], axis=1))) for i in OUTLINE]
    inked = sum(d <= INK_RADIUS_PX for d in near)
    print(f"{name}: {inked}/15 outline landmarks have ink within {INK_RADIUS_PX} px "
          f"(distances {', '.join(f'{d:.1f}' for d in near)})")
    c.check(inked >= 13 and max(near) <= 2 * INK_RADIUS_PX,
            f"{name}: outline landmarks without ink nearby: {near}")
    c.equal(res["stray_px"], 0, f"{name}: ink outside the face")

if len(projections) == 2:
    moved = np.linalg.norm(projections[1] - projections[0], axis=1)
    c.check(moved.mean() > 5.0, f"the rotated, re-framed face did not move ({moved.mean():.2f} px)")
if not c.errors:
    shutil.rmtree(tmp, ignore_errors=True)
c.finish()
