"""The model folder's layout: what ``build-model --out DIR`` writes, and the one owner of its
paths (the runtime bundle inside it, ``DIR/bundle``, is owned by :mod:`facesketch.core.bundle`).

* ``model.fsm``: the statistical model and the detector (copied into the bundle);
* ``mean_face.obj``, ``mean_texture.png``: the mean face and texture (for looking at);
* ``registration.json``, ``build_report.json``: the ICT registration report, the build report;
* ``dataset/``: ``subjects.json`` (every subject's labels, parameters and split),
  ``<split>_vertices.npy`` (#N by #V by 3 mm, split ``train`` or ``heldout``), ``textures/``
  (the training textures) and the second held-out set's files (:mod:`.wide_heldout`);
* ``sketches/<set>/``: rendered training and held-out sketch sets (:mod:`.sketches`,
  :mod:`facesketch.evaluation.style_shift`);
* ``bundle/``: the runtime model bundle (:mod:`facesketch.core.bundle`).

Model building, the evaluation, the benchmark and the tools ask this module for a path; none
writes the strings itself.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from ..core import bundle as _bundle


class ModelFolder:
    """A model folder at ``root`` (it need not exist yet: build-model creates it)."""

    def __init__(self, root: os.PathLike | str):
        self.root = Path(root)

    # ---- top level
    @property
    def model_file(self) -> Path:
        return self.root / _bundle.MODEL_FILE

    @property
    def mean_face_file(self) -> Path:
        return self.root / "mean_face.obj"

    @property
    def mean_texture_file(self) -> Path:
        return self.root / _bundle.MEAN_TEXTURE

    @property
    def registration_report(self) -> Path:
        return self.root / "registration.json"

    @property
    def build_report(self) -> Path:
        return self.root / "build_report.json"

    @property
    def bundle_dir(self) -> Path:
        return self.root / _bundle.SUBDIR

    # ---- dataset/
    @property
    def dataset(self) -> Path:
        return self.root / _bundle.DATASET_DIR

    @property
    def subjects_file(self) -> Path:
        return self.dataset / "subjects.json"

    def vertices_file(self, split: str) -> Path:
        """``dataset/<split>_vertices.npy`` (#N by #V by 3 mm), split "train" or "heldout"."""
        if split not in ("train", "heldout"):
            raise ValueError(f"a dataset split is 'train' or 'heldout', got {split!r}")
        return self.dataset / f"{split}_vertices.npy"

    @property
    def textures_dir(self) -> Path:
        return self.dataset / "textures"

    def dataset_file(self, rel: str) -> Path:
        """A file named relative to ``dataset/`` (a subject's ``texture`` entry)."""
        p = Path(rel)
        if p.is_absolute() or ".." in p.parts:
            raise ValueError(f"a dataset file must be relative to dataset/, got {rel!r}")
        return self.dataset / p

    def subjects(self, split: str | None = None) -> list[dict]:
        """The subjects of ``subjects.json`` (those of ``split`` only, when given)."""
        doc = json.loads(self.subjects_file.read_text(encoding="utf-8"))
        subs = doc["subjects"]
        return subs if split is None else [s for s in subs if s["split"] == split]

    def subjects_doc(self) -> dict:
        return json.loads(self.subjects_file.read_text(encoding="utf-8"))

    # ---- sketches/
    @property
    def sketches_root(self) -> Path:
        return self.root / "sketches"

    def sketches(self, name: str) -> Path:
        """``sketches/<name>/``: a rendered or transformed sketch set (train, heldout, ...)."""
        if not name or "/" in name or name in (".", ".."):
            raise ValueError(f"bad sketch set name {name!r}")
        return self.sketches_root / name

    def is_built(self) -> bool:
        """True when build-model has written its model and dataset here."""
        return self.model_file.is_file() and self.subjects_file.is_file()

    def __repr__(self) -> str:
        return f"ModelFolder({str(self.root)!r})"


def of(root) -> ModelFolder:
    """The ModelFolder of ``root`` (a path, or a ModelFolder)."""
    return root if isinstance(root, ModelFolder) else ModelFolder(root)
