"""FaceSketch's scripting API, for headless scripts and studio regression runs (bpy-free).

    import facesketch.api as fsk

    fs = fsk.FaceSketch("/path/to/model/bundle")        # or $FACESKETCH_MODEL
    landmarks = fs.detect("sketch.png")                   # or an H x W [x C] float array
    face = fs.reconstruct(landmarks, gender="female", ethnicity="asian", skin_tone=3,
                          method="meshik", texture_size=512)
    face.vertices, face.triangles, face.uv, face.texture  # numpy arrays (mm, +Y up, face to +Z)
    face.write("out/")                                     # face.obj, face.mtl, face_texture.png,
                                                           # landmarks3d.json, report.json
    fs.reconstruct_batch("landmarks/", "out/", jobs=2)     # many files, one model load

Landmarks are a landmark file's path (INTERFACE.md), a parsed ``LandmarkFile``, or an 83 x 2
array of pixel positions (NaN rows: not placed) with ``image_size=(width, height)``. Settings use
the command line's words. Errors: ValueError (bad input, naming it), FileNotFoundError, and the
core's ``Error`` (a RuntimeError) for I/O and numerical failures.

The model is a model bundle folder (``tools/facesketch build-model`` writes one to
``build/model/bundle``; the Blender extension carries one in its ``model/`` folder).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .core import images as _images
from .core import landmark_file as _lf
from .core import options as _o
from .core import pipeline as _pipeline
from .core import reconstruct as _reconstruct

__all__ = ["FaceSketch", "Face", "read_landmarks"]


class Face:
    """A reconstructed face (template topology, vertex order of data/template.json)."""

    def __init__(self, out: _pipeline.Output):
        self._out = out
        self.vertices = out.vertices          #: #V by 3, mm
        self.triangles = out.triangles        #: #F by 3
        self.uv = out.uv                      #: #V by 2
        self.landmarks3d = out.landmarks3d    #: 83 by 3, mm
        self.texture = out.texture            #: S by S by 3 float32 0..1, or None
        self.report = out.report              #: settings, solver details, timings_ms
        self.head = out.head                  #: head.HeadOutput (output="head") or None

    def write(self, out_dir: os.PathLike | str) -> Path:
        """Write the command line's output files into ``out_dir``; returns it."""
        _pipeline.write(self._out, out_dir, {"format": "facesketch.report", "version": 1})
        return Path(out_dir)


def read_landmarks(landmarks, image_size=None, camera: dict | None = None) -> _lf.LandmarkFile:
    """A LandmarkFile from a path, a LandmarkFile, or an 83 x 2 array (NaN: unplaced) of the
    image ``image_size`` = (width, height), with an optional INTERFACE.md camera object."""
    if isinstance(landmarks, _lf.LandmarkFile):
        return landmarks
    if isinstance(landmarks, (str, os.PathLike)):
        return _lf.read(landmarks)
    pts = np.asarray(landmarks, float)
    if image_size is None:
        raise ValueError("landmark arrays need image_size=(width, height)")
    w, h = (int(v) for v in image_size)
    doc = {"format": "facesketch.landmarks", "version": 1,
           "image": {"width": w, "height": h},
           "points": [None if not np.all(np.isfinite(p)) else [float(p[0]), float(p[1])]
                      for p in pts.reshape(-1, 2)]}
    if camera is not None:
        doc["camera"] = camera
    return _lf.parse(doc, "<array>")


class FaceSketch:
    """A loaded model: detect landmarks in sketches and reconstruct faces, many times over."""

    def __init__(self, model: os.PathLike | str | None = None):
        """``model``: a model bundle folder (the installed extension's ``model/`` folder, or
        ``build/model/bundle`` of a source build); default ``$FACESKETCH_MODEL``."""
        from .core import bundle as _bundle

        if not model and not os.environ.get("FACESKETCH_MODEL"):
            from .core.paths import model_dir

            if not (model_dir() / _bundle.SUBDIR / _bundle.MANIFEST).is_file():
                raise _bundle.BundleError(
                    "no model bundle given: pass FaceSketch(path) with a bundle folder (the "
                    "FaceSketch extension's model/ folder, or build/model/bundle of a source "
                    "build) or set $FACESKETCH_MODEL")
        self._rec = _reconstruct.Reconstructor(model)
        self._detector = None

    @property
    def bundle(self):
        return self._rec.bundle

    def detect(self, image, initial=None) -> _lf.LandmarkFile:
        """The 83 landmarks of a sketch (a path, or an H x W [x C] float array 0..1, dark lines
        on light paper) as a LandmarkFile; ``.detection`` holds the confidence."""
        from .core import detect as _detect

        if self._detector is None:
            self._detector = _detect.Detector(statistical_model=self._rec.model)
        if isinstance(image, (str, os.PathLike)):
            name = Path(image).name
            pixels = _images.read_image(image)
        else:
            a = np.asarray(image)
            if a.dtype == np.uint8:  # 0..255 -> 0..1 (as an 8-bit image file reads)
                a = a / 255.0
            elif a.dtype == np.uint16:
                a = a / 65535.0
            elif not np.issubdtype(a.dtype, np.floating):
                raise ValueError(f"image arrays must be float 0..1, uint8 or uint16, got {a.dtype}")
            name, pixels = "<array>", np.ascontiguousarray(a, np.float32)
        observed = None
        if initial is not None:
            lf0 = read_landmarks(initial, image_size=(pixels.shape[1], pixels.shape[0]))
            initial, observed = lf0.points, lf0.observed
        doc = self._detector.detect_pixels(pixels, name, initial, observed)
        lf = _lf.parse(doc, name)
        lf.detection = doc.get("detection")
        return lf

    def reconstruct(self, landmarks, *, gender: str = _o.GENDER.default,
                    ethnicity: str = _o.ETHNICITY.default, skin_tone: int = _o.SKIN_TONE.default,
                    method: str = _o.METHOD.default, projection: str | None = None,
                    texture_size: int | None = _o.TEXTURE_SIZE.default, cartoon=None,
                    cartoon_mode: str = _o.CARTOON_MODE.default,
                    cartoon_weight: float = _o.CARTOON_WEIGHT.default,
                    cartoon_color: str = _o.CARTOON_COLOR.default, image_size=None,
                    output: str = _o.OUTPUT.default, iris: str = _o.IRIS.default,
                    eyebrows: str = _o.EYEBROWS.default) -> Face:
        """Reconstruct a face. ``texture_size=None``: no texture. ``cartoon``: a CS-face OBJ
        path (its texture beside it) to blend with (Eq. 5). ``output="head"``: also the full
        head (``face.head``: a HeadOutput with ``head.vertices`` in hm08 order, ``parts``,
        ``texture``, ``expression_names``/``expression_deltas``), ``iris`` and ``eyebrows``
        as on the command line."""
        lf = read_landmarks(landmarks, image_size)
        settings = _reconstruct.Settings(gender=gender, ethnicity=ethnicity, skin_tone=skin_tone,
                                         method=method, projection=projection)
        cart = None
        if cartoon is not None:
            from .core import cartoon as _cartoon

            cs = _cartoon.load_cs_face(cartoon, self._rec.triangles, self._rec.fs)
            cart = _pipeline.Cartoon(cs, cartoon_mode, cartoon_weight, cartoon_color)
        return Face(_pipeline.run(self._rec, _pipeline.Request(
            lf, settings, texture_size, cart, output=output, iris=iris, eyebrows=eyebrows)))

    def reconstruct_batch(self, inputs, out_dir: os.PathLike | str, *, jobs: int = 1,
                          progress: bool = False, gender: str = "female",
                          ethnicity: str = "european", skin_tone: int = 0, method: str = "meshik",
                          projection: str | None = None, texture_size: int | None = 1024,
                          uncertainty: bool = False) -> dict:
        """Reconstruct many landmark files (a folder of ``*.json``, a list file, or a list of
        paths) into ``out_dir/<name>/`` with ``jobs`` processes, skipping finished outputs and
        never leaving half-written ones; returns the batch report (``batch_report.json``)."""
        from .core import batch as _batch

        paths = [Path(p) for p in inputs] if isinstance(inputs, (list, tuple)) \
            else _batch.list_inputs(inputs)
        settings = _reconstruct.Settings(gender=gender, ethnicity=ethnicity, skin_tone=skin_tone,
                                         method=method, projection=projection)
        settings.validate()
        return _batch.run(self._rec, _batch.Job(settings, texture_size, uncertainty=uncertainty),
                          paths, out_dir,
                          jobs=jobs, progress=progress)
