"""The add-on's per-session cache (bpy-free): the model is loaded once per Blender session and
kept with its prepared solvers and texture synthesizers; the landmark metadata and the bundled
CS-faces are read once.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import blender_logic as bl
from . import landmark_file as _lf
from . import landmarks83 as _l83
from .paths import project_data_dir


@dataclass
class Solve:
    landmarks3d: np.ndarray
    vertices: np.ndarray
    timings_ms: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)


class Session:
    def __init__(self):
        self._rec = None
        self._rec_file: Path | None = None
        self._entries = None
        self._det = None
        self._det_model = None
        self.last_solve: Solve | None = None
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

    def is_loaded(self, model_dir) -> bool:
        try:
            key = self._model_key(model_dir)
        except (OSError, ValueError):
            return False
        return self._rec is not None and self._rec_file == key

    def reconstructor(self, model_dir, progress=None):
        """The cached Reconstructor for the bundle at ``model_dir`` (loaded on first use;
        BundleError, a ValueError, naming the file when it is missing or unusable)."""
        key = self._model_key(model_dir)
        f = key[0].parent
        if self._rec is None or self._rec_file != key:
            from .reconstruct import Reconstructor

            if progress:
                progress(0.1, "loading the FaceSketch model")
            self._rec = None
            self._rec = Reconstructor(f)
            self._rec_file = key
            if progress:
                progress(0.5, "model loaded")
        return self._rec

    def detector(self, rec):
        """The landmark detector of the Reconstructor's model (prepared once per model;
        DetectorMissing, a RuntimeError, when the model has none)."""
        if self._det is None or self._det_model is not rec.model:
            from .detect import Detector

            self._det = Detector(statistical_model=rec.model)
            self._det_model = rec.model
        return self._det

    def drop(self) -> None:
        self._det = None
        self._det_model = None
        self._rec = None
        self._rec_file = None
        self.last_solve = None

    # ---- solving
    def solve(self, rec, lf: _lf.LandmarkFile, settings, cartoon=None) -> Solve:
        """Landmarks -> 3D landmarks -> surface (and the cartoon surface when ``cartoon`` is
        (CsFace, mode, weight))."""
        from . import cartoon as _cartoon

        t0 = time.perf_counter()
        est = rec.landmarks3d(lf, settings.projection, settings)
        lm3 = np.asarray(est.landmarks)
        t1 = time.perf_counter()
        verts, info = rec.surface(lm3, settings.method, settings)
        t2 = time.perf_counter()
        timings = {"landmarks3d": (t1 - t0) * 1e3, "surface": (t2 - t1) * 1e3}
        info = {"surface": info, "iterations": est.iterations,
                "reprojection_rms_px": float(est.reprojection_rms_px)}
        if cartoon is not None:
            cs, mode, weight = cartoon
            verts, cinfo = _cartoon.cartoon_surface(rec, cs, lm3, mode, weight, settings)
            info["cartoon"] = cinfo
            timings["cartoon"] = (time.perf_counter() - t2) * 1e3
        s = Solve(lm3, np.asarray(verts), timings, info)
        if cartoon is None:
            self.last_solve = s
        return s


_SESSION: Session | None = None


def get() -> Session:
    global _SESSION
    if _SESSION is None:
        _SESSION = Session()
    return _SESSION


def reset() -> None:
    global _SESSION
    _SESSION = None
