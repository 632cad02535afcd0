"""The second held-out set ("wide"): faces that differ from training the way real faces do.

bpy-free. The first held-out set (``dataset/heldout_vertices.npy``) is drawn from the training
generator itself (same modifier spread, same ethnicity weights, symmetric faces, the same ICT
identity spread); only the seed differs. This set uses a different generator configuration
(:class:`WideSettings`, its generator :data:`.generator.WIDE`), deterministic for its seed:

* every MakeHuman face modifier active (``modifier_fraction`` 1) at sigma 0.4 (training: half of
  them at sigma 0.25);
* mixed ethnicity: the labelled ethnicity weighs U(0.5, 1) (training U(0.75, 1)), the rest split
  between the other two; gender slider spread 0.3 (training 0.15); muscle and weight sliders
  U(0.15, 0.85) (training U(0.35, 0.65));
* asymmetry: the lateral modifiers are allowed and every ``asym-*`` target is added with a weight
  U(0, 0.3) (training: mirror-symmetric faces);
* ICT-FaceKit identity coefficients c ~ N(0, 1): the measured population of the ICT model (its
  modes are unit-variance PCA modes; ICT-FaceKit's ``randomize_identity`` draws N(0, 1)),
  1.25x the training spread (0.8);
* ages 18..85 years (training 18..80).

Shapes only (no textures): the set measures the surface, not the texture search. Written by
``build-model`` beside the first set, and made on demand (then cached) by ``evaluate`` for a
model built before it existed::

    dataset/heldout_wide_vertices.npy   #N by #V by 3 (mm)
    dataset/heldout_wide.json           settings, labels and parameters of every subject
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from . import generator as _generator
from .generator import GeneratorSettings

FORMAT = "facesketch.heldout_wide"
VERSION = 1
VERTICES_FILE = "heldout_wide_vertices.npy"
SUBJECTS_FILE = "heldout_wide.json"
#: The set's name in the evaluation.
NAME = "wide"


@dataclass
class WideSettings:
    """The second held-out set: its seed, size and ages, and its generator (see the module
    docstring; :data:`.generator.WIDE`, which the ``wide`` training configuration shares)."""

    seed: int = 3
    count: int = 30
    female: int = 15
    generator: GeneratorSettings = _generator.WIDE
    ages: tuple = (18.0, 85.0)

    def as_dict(self) -> dict:
        """The stored settings (``heldout_wide.json``): flat, the generator's fields in place."""
        d = {"seed": self.seed, "count": self.count, "female": self.female}
        d.update(self.generator.as_dict())
        d["ages"] = list(self.ages)
        return d


@dataclass
class WideSet:
    """The loaded set: labels per subject and their vertices (#N by #V by 3 mm)."""

    subjects: list[dict]
    vertices: np.ndarray = field(repr=False)
    settings: dict = field(default_factory=dict)


def generate(transfer, data: Path | str | None = None, settings: WideSettings | None = None,
             ) -> tuple[list[dict], np.ndarray]:
    """The subjects (labels and parameters, JSON-ready) and their vertices (#N by #V by 3 mm).

    ``transfer``: the ICT registration (``ict.register_ict``), whose ``modes`` (#M by #V by 3)
    give the identity variation."""
    s = settings or WideSettings()
    shapes = s.generator.sample_shapes(s.seed, s.count, s.female, data, ages=s.ages)
    rng = np.random.default_rng([s.seed, 7919])
    subjects, verts = [], []
    for shp in shapes:
        c = rng.normal(0.0, s.generator.identity_sd, transfer.modes.shape[0])
        verts.append(shp.vertices + np.tensordot(c, transfer.modes, axes=1))
        subjects.append(_generator.subject_entry(shp, "heldout_wide", c))
    return subjects, np.stack(verts)


def write(dataset_dir: Path | str, subjects: list[dict], vertices: np.ndarray,
          settings: WideSettings | None = None) -> None:
    """Write the set into ``dataset_dir`` (the two files of the module docstring)."""
    d = Path(dataset_dir)
    d.mkdir(parents=True, exist_ok=True)
    s = settings or WideSettings()
    np.save(d / VERTICES_FILE, np.ascontiguousarray(vertices, dtype=np.float64))
    doc = {"format": FORMAT, "version": VERSION, "settings": s.as_dict(), "subjects": subjects}
    (d / SUBJECTS_FILE).write_text(json.dumps(doc, indent=1) + "\n")


def load(dataset_dir: Path | str, settings: WideSettings | None = None) -> WideSet | None:
    """The cached set in ``dataset_dir``, or None when it is missing or was made with other
    settings. ValueError naming the file when it is there but inconsistent."""
    d = Path(dataset_dir)
    js, npy = d / SUBJECTS_FILE, d / VERTICES_FILE
    if not (js.is_file() and npy.is_file()):
        return None
    doc = json.loads(js.read_text())
    if doc.get("format") != FORMAT or doc.get("version") != VERSION:
        raise ValueError(f"{js}: not a {FORMAT} version {VERSION} file")
    if doc["settings"] != (settings or WideSettings()).as_dict():
        return None
    v = np.load(npy)
    if v.ndim != 3 or v.shape[0] != len(doc["subjects"]) or v.shape[2] != 3:
        raise ValueError(f"{npy}: shape {v.shape} does not match {len(doc['subjects'])} subjects "
                         f"in {js}")
    return WideSet(doc["subjects"], v, doc["settings"])


def ensure(model_dir: Path | str, data: Path | str | None = None,
           settings: WideSettings | None = None,
           progress: Callable[[str], None] | None = None) -> WideSet:
    """The set of the model in ``model_dir``: the cached one, else generated from the open data
    (``data``; the ICT registration is redone, about 1 s) and cached in ``model_dir/dataset``."""
    from . import ict as _ict
    from . import template as _template
    from ..core.paths import data_dir as _data_dir

    from . import model_folder as _folder

    dset = _folder.of(model_dir).dataset
    hit = load(dset, settings)
    if hit is not None:
        return hit
    data = Path(_data_dir(data))
    if not (data / "makehuman" / "base.obj").is_file():
        raise FileNotFoundError(f"{data}: open data not found (expected makehuman/base.obj); the "
                                f"second held-out set is made from it (set $FACESKETCH_DATA)")
    if progress:
        progress(f"making the second held-out set from {data} (cached in {dset})")
    transfer = _ict.register_ict(_template.build_template(data), data)
    subjects, verts = generate(transfer, data, settings)
    write(dset, subjects, verts, settings)
    return WideSet(subjects, verts, (settings or WideSettings()).as_dict())
