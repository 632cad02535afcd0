"""Worked example: FaceSketch from a plain Python script, no Blender needed.

    pip install facesketch-<version>-cp311-cp311-manylinux_2_35_x86_64.whl   # + numpy
    python headless_api.py SKETCH.png MODEL_BUNDLE OUT_DIR

MODEL_BUNDLE is a model bundle folder: build/model/bundle of a source build, or the ``model``
folder of the installed Blender extension. The script detects the 83 landmarks, reconstructs a
textured face with explicit settings, writes it, and reconstructs again from a plain array with
another method. blender_tests/test_extension_scripting.py runs it on every Blender's Python.
"""

import sys
from pathlib import Path

import numpy as np

import facesketch.api as fsk

sketch, model, out = sys.argv[1], sys.argv[2], Path(sys.argv[3])

fs = fsk.FaceSketch(model)                      # loads the bundle once
landmarks = fs.detect(sketch)                   # a LandmarkFile; .detection has the confidence
print(f"detected {landmarks.placed} landmarks, confidence {landmarks.detection['confidence']:.2f}")

face = fs.reconstruct(landmarks, gender="female", ethnicity="european", skin_tone=2,
                      method="meshik", texture_size=256)
face.write(out / "meshik")                      # face.obj, face.mtl, face_texture.png, ...
print(f"meshik: {len(face.vertices)} vertices, texture {face.texture.shape}, "
      f"{face.report['timings_ms']['surface']:.1f} ms surface")

# The same from an 83 x 2 pixel array (NaN rows = not placed), another method, no texture.
points = np.asarray(landmarks.points, float)
points[landmarks.observed == False] = np.nan  # noqa: E712 - numpy mask
rbf = fs.reconstruct(points, image_size=(landmarks.width, landmarks.height), method="rbf",
                     texture_size=None)
rbf.write(out / "rbf")
print(f"rbf: mean distance to meshik {np.linalg.norm(rbf.vertices - face.vertices, axis=1).mean():.2f} mm")
