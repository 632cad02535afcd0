#!/usr/bin/python3.11
"""Make the committed example sketch: data/example/sketch.png + sketch_landmarks.json.

Run from the repository root after the model is built:

    /usr/bin/python3.11 tools/make_example.py [--model build/model] [--blender /usr/bin/blender]

Held-out subject 0 of the built dataset (a synthetic face made from open data) is written to a
temporary OBJ and rendered by Blender (tools/blender/render_sketch.py) as a pen-style line
drawing, 1024 x 1024, camera 650 mm in front of the model origin, focal length
0.7 * 1024 * 650 / 200 px (a 200 mm field covers 70 % of the image width). The same camera
projects the 83 landmark vertices into the landmark file. The projection is checked against an
independent pinhole projection in the model frame (must agree to < 0.5 px).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "build" / "python"))

SIZE = 1024
DISTANCE_MM = 650.0
FOCAL_PX = 0.7 * SIZE * DISTANCE_MM / 200.0
MAX_BYTES = 150_000


def feature_loops(ids: list[int]) -> list[dict]:
    """Pen strokes along the lip border and the brows (landmarks83.json order)."""
    brow_l, brow_r, mouth = ids[16:26], ids[26:36], ids[48:60]
    loops = [{"vertices": mouth, "closed": True}]          # outer lip border ring
    for b in (brow_l, brow_r):
        # 0 outer end, 1..4 upper edge inwards, 5..9 lower edge outwards: two open strokes
        # meeting at the outer end; the inner head stays open as a pen sketch would draw it.
        loops.append({"vertices": b[0:5], "closed": False})
        loops.append({"vertices": [b[0]] + b[9:4:-1], "closed": False})
    return loops


def pinhole(v: np.ndarray) -> np.ndarray:
    """Independent reference: camera at (0, 0, D) in the model frame looking along -Z."""
    c = SIZE / 2.0
    depth = DISTANCE_MM - v[:, 2]
    return np.stack([c + FOCAL_PX * v[:, 0] / depth, c - FOCAL_PX * v[:, 1] / depth], axis=1)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--model", default=str(REPO / "build" / "model"))
    ap.add_argument("--blender", default=os.environ.get("BLENDER", "/usr/bin/blender"))
    ap.add_argument("--out", default=str(REPO / "data" / "example"))
    a = ap.parse_args()

    from facesketch.core import landmark_file, native
    from facesketch.core.obj import write_obj

    from facesketch.building import model_folder

    folder = model_folder.of(a.model)
    fs = native.load()
    m = fs.load_statistical_model(str(folder.model_file))
    heldout = folder.subjects("heldout")
    subj = heldout[0]
    verts = np.load(folder.vertices_file("heldout"))[0]
    ids = [int(i) for i in np.asarray(m.landmark_vertices)]
    assert len(ids) == 83

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="facesketch-example-") as tmp:
        tmp = Path(tmp)
        write_obj(tmp / "face.obj", verts, np.asarray(m.triangles), np.asarray(m.uv))
        (tmp / "ids.json").write_text(json.dumps(ids))
        (tmp / "loops.json").write_text(json.dumps(feature_loops(ids)))
        cmd = [a.blender, "--background", "--factory-startup", "--python-exit-code", "1",
               "--python", str(REPO / "tools" / "blender" / "render_sketch.py"), "--",
               "--obj", str(tmp / "face.obj"), "--out", str(tmp / "sketch.png"),
               "--size", str(SIZE), "--distance-mm", str(DISTANCE_MM),
               "--focal-px", repr(FOCAL_PX), "--grayscale",
               "--mark-loops", str(tmp / "loops.json"),
               "--landmark-vertices", str(tmp / "ids.json"),
               "--landmarks-out", str(tmp / "sketch_landmarks.json")]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            sys.stderr.write(r.stdout[-4000:] + r.stderr[-4000:])
            print("make_example: Blender failed", file=sys.stderr)
            return 1
        for line in r.stdout.splitlines():
            if line.startswith("render_sketch:"):
                print(line)

        doc = json.loads((tmp / "sketch_landmarks.json").read_text())
        doc["image"]["path"] = "sketch.png"
        pts = np.asarray(doc["points"], float)
        ref = pinhole(verts[ids])
        err = np.linalg.norm(pts - ref, axis=1)
        print(f"make_example: Blender vs numpy pinhole projection: max {err.max():.4f} px, "
              f"mean {err.mean():.4f} px")
        if err.max() >= 0.5:
            print("make_example: projection check failed (>= 0.5 px)", file=sys.stderr)
            return 1
        if not ((pts > 0) & (pts < SIZE)).all():
            print("make_example: a landmark falls outside the image", file=sys.stderr)
            return 1

        png = tmp / "sketch.png"
        # 8-bit grayscale, metadata stripped, best compression
        small = tmp / "sketch_small.png"
        subprocess.run(["convert", str(png), "-colorspace", "Gray", "-depth", "8", "-strip",
                        "-define", "png:compression-level=9", "-define", "png:color-type=0",
                        str(small)], check=True)
        if small.stat().st_size < png.stat().st_size:
            png = small
        if png.stat().st_size > MAX_BYTES:
            print(f"make_example: sketch.png is {png.stat().st_size} bytes (> {MAX_BYTES})",
                  file=sys.stderr)
            return 1
        shutil.copyfile(png, out / "sketch.png")
        (out / "sketch_landmarks.json").write_text(landmark_file.dumps(doc))
    print(f"make_example: subject {subj['subject_id']} ({subj['gender']}, {subj['ethnicity']}, "
          f"{subj['age_years']:.0f} y), focal {FOCAL_PX:.2f} px")
    print(f"make_example: wrote {out / 'sketch.png'} ({(out / 'sketch.png').stat().st_size} bytes)"
          f" and {out / 'sketch_landmarks.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
