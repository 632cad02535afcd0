"""The add-on's per-session cache (bpy-free): the model is loaded once per Blender session and
kept with its prepared solvers and texture synthesizers; the landmark metadata and the bundled
CS-faces are read once. Solving is the pipeline's stages (``pipeline.geometry``,
``pipeline.texture``): ``Session.solve`` only remembers the face's last geometry.
``TextureJob`` runs a texture rebuild in a background thread (numpy and the native core, which
releases the GIL; never bpy), so the add-on's UI is not blocked.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np

from . import blender_logic as bl
from . import landmarks83 as _l83
from .paths import project_data_dir


class TextureJob:
    """One texture rebuild in a background thread. ``work(job)`` must not touch bpy: it gets the
    job (to set ``fraction`` and ``stage``) and returns the result, or raises. The thread is a
    daemon, so a job never keeps Blender from quitting."""

    def __init__(self, work, what: str = "texture", **info):
        self.work = work
        self.what = what
        self.info = info            # whatever the caller needs to apply the result
        self.fraction = 0.0
        self.stage = "starting"
        self.result = None
        self.error: BaseException | None = None
        self.started = None
        self.finished = None
        self.applied = False        # set by the caller once the result is in Blender
        self.feedback = False       # the caller showed progress for it
        self._thread = threading.Thread(target=self._run, name="facesketch-" + what, daemon=True)

    def _run(self):
        self.worker_ident = threading.get_ident()  # the thread the work ran on (tests)
        try:
            self.result = self.work(self)
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread
            self.error = exc
        finally:
            self.finished = time.perf_counter()

    def start(self) -> "TextureJob":
        self.started = time.perf_counter()
        self._thread.start()
        return self

    def done(self) -> bool:
        return self.started is not None and not self._thread.is_alive()

    def wait(self, timeout: float | None = None) -> bool:
        if self.started is not None:
            self._thread.join(timeout)
        return self.done()

    def elapsed(self) -> float:
        if self.started is None:
            return 0.0
        return (self.finished or time.perf_counter()) - self.started


def texture_key(size: int, regions: dict, skin_tone: int) -> tuple:
    """What a synthesised human texture depends on: its size, the subject chosen per region
    (``TextureSynthesizer.search``'s best, or a synthesis report's ``regions``) and the skin
    tone (the swatch the texture is moved onto, skin_tone.transfer_tone). Equal keys give
    identical textures."""
    return ((int(size),) + tuple(sorted((r, int(v[0]["subject"] if isinstance(v, list) else
                                             v["subject"])) for r, v in regions.items()))
            + (("skin_tone", int(skin_tone)),))


class Session:
    def __init__(self):
        self._rec = None
        self._rec_file: Path | None = None
        self._rec_dir: str | None = None
        self._template = None
        self.job: TextureJob | None = None
        self.dropped_feedback = False  # a dropped job had shown progress: end it
        #: The face's current texture (H x W x 3) and its texture_key, to skip a rebuild that
        #: would give the same pixels and to give a cartoon the human texture without reading
        #: it back from Blender.
        self.face_texture = None
        self.face_texture_key: tuple | None = None
        self._entries = None
        self._det = None
        self._det_model = None
        self.last_solve = None  # pipeline.Geometry: the face's last solve
        self.throttle = bl.Throttle()
        self.tracker = bl.MoveTracker()
        self.timings: list[float] = []

    # ---- project data
    def landmark_entries(self) -> list[dict]:
        if self._entries is None:
            self._entries = _l83.load_landmarks83_json(project_data_dir() / "landmarks83.json")
        return self._entries

    def mirror_permutation(self) -> np.ndarray:
        return _l83.mirror_permutation(self.landmark_entries())

    def template_size(self) -> tuple[int, int]:
        """(vertices, triangles) of the template (data/template.json, read once)."""
        if self._template is None:
            doc = json.loads((project_data_dir() / "template.json").read_text(encoding="utf-8"))
            self._template = (len(doc["hm08_vertices"]), len(doc["triangles"]))
        return self._template

    @staticmethod
    def bundled_cs_faces() -> list[tuple[str, Path]]:
        d = project_data_dir() / "cartoon"
        if not d.is_dir():
            return []
        return [(p.name, p / "face.obj") for p in sorted(d.iterdir()) if (p / "face.obj").is_file()]

    # ---- the model
    @staticmethod
    def _model_key(model_dir):
        """What identifies a loaded model: the bundle's model file, its size and mtime (a file
        replaced while Blender runs is loaded anew)."""
        f = bl.check_model_dir(model_dir).model_file.resolve()
        st = f.stat()
        return (f, st.st_size, st.st_mtime_ns)

    def loaded(self, model_dir):
        """The cached Reconstructor if it was loaded from ``model_dir`` and its model file is
        unchanged, else None. One stat, no bundle check: for the live re-solve, many times a
        second (the operators go through ``reconstructor``, which checks the bundle)."""
        if self._rec is None or self._rec_dir != str(model_dir):
            return None
        f = self._rec_file[0]
        try:
            st = f.stat()
        except OSError:
            return None
        return self._rec if (f, st.st_size, st.st_mtime_ns) == self._rec_file else None

    def reconstructor(self, model_dir, progress=None):
        """The cached Reconstructor for the bundle at ``model_dir`` (loaded on first use;
        BundleError, a ValueError, naming the file when it is missing or unusable)."""
        key = self._model_key(model_dir)
        f = key[0].parent
        if self._rec is None or self._rec_file != key:
            from .reconstruct import Reconstructor

            if progress:
                progress(0.1, "loading the FaceSketch model")
            job = self.wait_job()
            if job is not None:  # its texture is the old model's: never apply it
                self.job = None
                self.dropped_feedback = self.dropped_feedback or bool(job.feedback)
            self._rec = None
            self.face_texture = self.face_texture_key = None
            self._rec = Reconstructor(f)
            self._rec_file = key
            if progress:
                progress(0.5, "model loaded")
        self._rec_dir = str(model_dir)
        return self._rec

    def detector(self, rec):
        """The landmark detector of the Reconstructor's model (prepared once per model;
        DetectorMissing, a RuntimeError, when the model has none)."""
        if self._det is None or self._det_model is not rec.model:
            from .detect import Detector

            self._det = Detector(statistical_model=rec.model)
            self._det_model = rec.model
        return self._det

    # ---- the background texture job
    def wait_job(self, timeout: float | None = None) -> TextureJob | None:
        """Wait for the running texture job (the synthesizers are not shared between threads:
        call this before using one on the main thread). Returns the job, finished, or None."""
        job = self.job
        if job is not None:
            job.wait(timeout)
        return job

    def drop(self) -> None:
        self.wait_job()
        self.job = None
        self.face_texture = self.face_texture_key = None
        self._det = None
        self._det_model = None
        self._rec = None
        self._rec_file = None
        self.last_solve = None

    # ---- solving
    def solve(self, rec, request, human=None):
        """``pipeline.geometry(rec, request, human)`` (the pipeline's geometry stage: 3D
        landmarks, surface, and the cartoon surface when ``request.cartoon``), remembered as
        ``last_solve`` (the face's: what live update, the texture job and the head start from)
        when the request has no cartoon. Bad input raises ValueError."""
        from . import pipeline

        geom = pipeline.geometry(rec, request, human)
        if request.cartoon is None:
            self.last_solve = geom
        return geom


_SESSION: Session | None = None


def get() -> Session:
    global _SESSION
    if _SESSION is None:
        _SESSION = Session()
    return _SESSION


def reset() -> None:
    global _SESSION
    if _SESSION is not None:
        _SESSION.wait_job()
    _SESSION = None
