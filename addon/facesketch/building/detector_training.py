"""Training the landmark detector (model building, ``build-model``): the native
ActiveShapeModel trained on the sketches :mod:`.sketches` renders and stored in the model file
(section ``detector.``). Detection itself (the run time) is :mod:`facesketch.core.detect`. Not
shipped in the Blender extension."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from ..core import images as _images
from ..core import landmark_file as _lf
from ..core import native as _native
from . import model_folder as _folder


def training_examples(manifest_dir: os.PathLike | str) -> list[tuple[Path, np.ndarray]]:
    """(image path, 83 by 2 true points) of every item of a rendered sketch set."""
    from . import sketches as _sk

    d = Path(manifest_dir)
    manifest = _sk.load_sketch_set(d)
    out = []
    for item in manifest["items"]:
        lf = _lf.read(d / item["landmarks"])
        if lf.placed != len(lf.points):
            raise ValueError(f"{d / item['landmarks']}: a training file must place all points")
        out.append((d / item["image"], np.asarray(lf.points, float)))
    return out


def train(examples: list[tuple[Path, np.ndarray]], options: dict | None = None,
          progress=None):
    """Train the native ActiveShapeModel on (image, points) pairs."""
    fs = _native.load()
    o = fs.ActiveShapeModelOptions()
    for k, v in (options or {}).items():
        if not hasattr(o, k):
            raise ValueError(f"unknown detector option {k!r}")
        setattr(o, k, v)
    trainer = fs.ActiveShapeModelTrainer(fs.landmark_contour_neighbours_83(), o)
    t0 = time.perf_counter()
    for n, (img, pts) in enumerate(examples):
        trainer.add(_images.read_image(img), np.ascontiguousarray(pts, float))
        if progress and (n + 1) % 50 == 0:
            progress(f"  detector: {n + 1}/{len(examples)} training sketches")
    asm = trainer.finish()
    if progress:
        progress(f"  detector: ASM from {trainer.size} sketches, {asm.shape.num_components} shape "
                 f"modes ({100 * asm.shape.explained_variance:.1f}%), "
                 f"{time.perf_counter() - t0:.1f} s")
    return asm


def add_to_model(model_path: os.PathLike | str, asm, info: dict | None = None) -> None:
    """Store the detector in the model file (rewritten atomically)."""
    fs = _native.load()
    m = fs.load_statistical_model(str(model_path))
    m.detector = asm
    meta = json.loads(m.metadata_json or "{}")
    meta["detector"] = dict(info or {}, training_images=int(asm.num_training_images),
                            shape_modes=int(asm.shape.num_components),
                            format_version=int(fs.DETECTOR_FORMAT_VERSION))
    m.metadata_json = json.dumps(meta)
    m.save(str(model_path))



#: Training renders per subject (each with its own style).
DETECTOR_VARIANTS = 2
#: The detector learns from the first this many training subjects (the paper's 100; a larger
#: shape population would only lengthen build-model: the ASM needs no more).
DETECTOR_SUBJECTS = 100


def build_detector(out: Path, blender: str | None = None, jobs: int = 2, progress=print) -> bool:
    """Render the training sketches (Blender, cached) and store the trained landmark detector in
    the model file. Without Blender the model stays detector-less (a warning; detect refuses)."""
    from . import sketches

    try:
        blender_exe = sketches.find_blender(blender)
    except FileNotFoundError as exc:
        print(f"facesketch: warning: {exc}; the model has no landmark detector "
              "(tools/facesketch detect and the add-on's Detect will refuse)", file=sys.stderr)
        return False
    t0 = time.perf_counter()
    folder = _folder.of(out)
    sketch_dir = folder.sketches("train")
    n_train = len(sketches.load_split(out, "train")[0])
    manifest = sketches.render_sketch_set(out, "train", sketch_dir, variants=DETECTOR_VARIANTS,
                                          seed=0, blender=blender_exe, jobs=jobs,
                                          subjects=range(min(n_train, DETECTOR_SUBJECTS)),
                                          progress=progress)
    t1 = time.perf_counter()
    asm = train(training_examples(sketch_dir), progress=progress)
    add_to_model(folder.model_file, asm,
                 {"sketch_set": str(sketch_dir), "sketch_set_key": manifest["key"],
                  "render_s": round(t1 - t0, 1),
                  "train_s": round(time.perf_counter() - t1, 1)})
    if progress:
        progress(f"  detector: sketches {t1 - t0:.1f} s, training "
                 f"{time.perf_counter() - t1:.1f} s -> {out / 'model.fsm'}")
    return True

