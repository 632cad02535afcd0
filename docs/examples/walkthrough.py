"""Worked example: the pipeline stage by stage, as pipeline.run does it (docs/architecture.md).

    tools/facesketch's Python: PYTHONPATH=build/python build/venv/bin/python \
        docs/examples/walkthrough.py data/example/sketch_landmarks.json build/model OUT_DIR

Sketch landmarks -> 3D landmarks (paper section 5) -> surface (6.1) -> texture (7.1) -> cartoon
surface and texture (6.2 Eq. 5, 7.2), each stage printed with its array shapes; the face is
written as OBJ + PNG, and checked against one pipeline.run call, which must give the same
arrays (exit status 1 if not). addon/tests/test_walkthrough.py runs it on the bundled example.
"""

import sys
from pathlib import Path

import numpy as np

from facesketch.core import cartoon, images, obj, options, pipeline
from facesketch.core import landmark_file
from facesketch.core.reconstruct import Reconstructor, Settings

landmarks_path, model, out = Path(sys.argv[1]), sys.argv[2], Path(sys.argv[3])
out.mkdir(parents=True, exist_ok=True)
repo = Path(__file__).resolve().parents[2]

# 1. The input: 83 sketch landmarks in pixels (INTERFACE.md landmark file). ``points`` is
#    83 by 2 (NaN where not placed), ``observed`` 83 bools; the camera is the file's or the
#    default one (focal length 2.75 x the larger image side).
lf = landmark_file.read(landmarks_path)
print(f"1. landmarks: {lf.placed} of {len(lf.points)} placed on a {lf.width}x{lf.height} "
      f"sketch, {lf.projection} camera, f = {lf.focal_length_px:.0f} px")

# 2. The model bundle: the statistical model (mean face #V by 3 mm, triangles #F by 3, UVs
#    #V by 2, the landmark PCA, the deformation-gradient PCAs, the skin-tone GMM). Loaded once;
#    the solvers are prepared here (the add-on keeps this object for live re-solves).
rec = Reconstructor(model)
print(f"2. model: {len(rec.mean)} vertices, {len(rec.triangles)} triangles, "
      f"{rec.model.landmark_pca.num_components} landmark PCA components ({rec.load_ms:.0f} ms)")

# 3. The user's choices, each one of options.py's registered words.
settings = Settings(gender="female", ethnicity="european", skin_tone=2, method="meshik")
settings.validate()
print(f"3. settings: {settings}; methods: {', '.join(options.METHOD.words)}")

# 4. 3D landmarks (section 5): PPCA/EM over the landmark PCA, z and the unplaced landmarks
#    missing, the camera centre re-fitted each iteration; then the size: a known size, else
#    the bundle's calibrated size prior (factor k). 83 by 3 mm.
est, lm3, _centre, k, _known = rec.sized_landmarks3d(lf, settings)
print(f"4. 3D landmarks {lm3.shape}: {est.iterations} EM iterations, reprojection RMS "
      f"{est.reprojection_rms_px:.2f} px, size factor {k:.4f}")

# 5. The surface (section 6.1): the registered method's function, here MeshIK (the group's
#    eigen-surfaces bent to the landmarks). #V by 3 mm on the template.
surface = options.METHOD.function(settings.method)
info = {"method": settings.method}
vertices = surface(rec, lm3, settings, info)
print(f"5. surface {vertices.shape} by {surface.__name__}: {info['iterations']} Gauss-Newton "
      f"iterations, landmark RMS {info['landmark_rms_mm']:.2f} mm")

# 6. The texture (section 7.1): per region the training texture that best fits the landmarks
#    and the skin tone (Eq. 6), Poisson-blended into one S by S by 3 image (0..1).
synth = rec.texture_synthesizer(256)
texture, tinfo = synth.synthesize(lm3, settings.gender, settings.ethnicity, settings.skin_tone)
print(f"6. texture {texture.shape}: regions from " +
      ", ".join(f"{r} {v['subject']}" for r, v in tinfo["regions"].items()))

# 7. A cartoon (sections 6.2 and 7.2): a CS-face (an OBJ on the template topology + texture)
#    blended with the human eigen-surfaces by Eq. 5, weight 0.5; its texture takes the human
#    texture's detail (HSV: the cartoon keeps its colours).
cs = cartoon.load_cs_face(repo / "data" / "cartoon" / "toon" / "face.obj", rec.triangles, rec.fs)
toon, cinfo = cartoon.cartoon_surface(rec, cs, lm3, "blend", 0.5, settings)
toon_texture = synth.cartoon_texture(texture, cs.texture, 0.5, "hsv")
print(f"7. cartoon {toon.shape} ({cinfo['mode']}, weight {cinfo['weight']}), "
      f"texture {toon_texture.shape}")

# 8. Write the face and the cartoon: OBJ in template vertex order with UVs, the PNG textures.
obj.write_obj(out / "face.obj", vertices, rec.triangles, rec.uv)
images.write_image(texture, out / "face_texture.png")
obj.write_obj(out / "cartoon.obj", toon, rec.triangles, rec.uv)
images.write_image(toon_texture, out / "cartoon_texture.png")
print(f"8. wrote {', '.join(sorted(p.name for p in out.iterdir()))} in {out}")

# 9. The same through the one entry point the CLI, the API and the add-on use.
run = pipeline.run(rec, pipeline.Request(lf, settings, texture_size=256))
toon_run = pipeline.run(rec, pipeline.Request(lf, settings, texture_size=None,
                                              cartoon=pipeline.Cartoon(cs, "blend", 0.5, "hsv")))
same = {"landmarks3d": np.array_equal(run.landmarks3d, lm3),
        "surface": np.array_equal(run.vertices, vertices),
        "texture": np.array_equal(run.texture, texture),
        "cartoon surface": np.array_equal(toon_run.vertices, toon)}
print("9. pipeline.run gives the same " +
      ", ".join(f"{k}: {'yes' if v else 'NO'}" for k, v in same.items()))
sys.exit(0 if all(same.values()) else 1)
