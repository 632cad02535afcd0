"""Sketch landmarks -> 3D landmarks -> face surface (paper sections 5 and 6.1), bpy-free.

:class:`Reconstructor` loads the model once and keeps everything that can be prepared — the
landmark estimator, the prefactored MeshIK solver and the per-group eigen-surfaces — so the
add-on can re-solve live while landmarks are dragged.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import landmark_file as _lf
from . import native as _native
from . import bundle as _bundle
from . import options as _options
from . import known_size as _known_size
from . import surfaces as _surfaces

#: The option words (registered in options.py).
GENDERS = _options.GENDER.words
ETHNICITIES = _options.ETHNICITY.words
#: ``METHODS`` (the surface methods' words) is read from options.METHOD on every access (a
#: method registered later is included): see ``__getattr__`` below.
#: Gender x ethnicity groups with fewer training subjects use the overall deformation model.
MIN_GROUP_SIZE = 8


@dataclass
class Settings:
    """What the user chose (INTERFACE.md option words)."""

    gender: str = "female"
    ethnicity: str = "european"
    skin_tone: int = 0
    method: str = "meshik"
    projection: str | None = None  # None: the file's camera model
    ipd_mm: float | None = None          # a known interpupillary distance (known_size.py)
    face_width_mm: float | None = None   # a known face width (known_size.py)

    def validate(self) -> None:
        for opt, v in ((_options.IPD_MM, self.ipd_mm), (_options.FACE_WIDTH_MM, self.face_width_mm)):
            if v is not None:
                _known_size.check_size(opt, v)  # names the setting and its range
        _options.GENDER.check(self.gender)
        _options.ETHNICITY.check(self.ethnicity)
        _options.METHOD.check(self.method)
        if self.projection is not None:
            _options.PROJECTION.check(self.projection)
        _options.SKIN_TONE.check(self.skin_tone)

    @property
    def group(self) -> str:
        return f"{self.gender}_{self.ethnicity}"


@dataclass
class Result:
    """A reconstruction: 3D landmarks, the surface and what was done."""

    landmarks3d: np.ndarray    # 83 by 3 mm
    vertices: np.ndarray       # #V by 3 mm
    report: dict = field(default_factory=dict)
    timings_ms: dict = field(default_factory=dict)
    estimate: object = None    # the native LandmarkEstimate (uncertainty.py)
    size_scale: float = 1.0    # k: the known-size or calibrated size factor applied


class Reconstructor:
    """The model plus its prepared solvers."""

    def __init__(self, model: str | Path | None = None, groups: list[str] | None = None,
                 vertex_pca: bool = True, detector: bool = True):
        """``model``: a model bundle, or a model directory holding one (default:
        ``$FACESKETCH_MODEL``, else the checkout's build/model). Raises BundleError (a
        ValueError) naming the file when it is missing or unusable.

        ``groups`` (None: all), ``vertex_pca`` and ``detector`` say which large parts of the
        model to decode now (a one-shot command knows its request); anything left out is
        decoded from the file on first use."""
        t0 = time.perf_counter()
        self.fs = _native.load()
        self.bundle = _bundle.ModelBundle.open(_bundle.resolve(model))
        f = self.bundle.model_file
        self.model_file = f
        #: The build directory (dataset, evaluation data) when the bundle sits in one.
        self.model_dir = self.bundle.build_dir or self.bundle.root
        self.model = self.fs.load_statistical_model(str(f), groups=groups, vertex_pca=vertex_pca,
                                                    detector=detector)
        self.bundle.check_model(self.model)
        m = self.model
        self.mean = np.asarray(m.mean_vertices)
        self.triangles = np.asarray(m.triangles)
        self.uv = np.asarray(m.uv)
        self.landmark_vertices = list(m.landmark_vertices)
        self.estimator = self.fs.LandmarkEstimator(m.landmark_pca)
        self.solver = self.fs.SurfaceSolver(self.mean, self.triangles, self.landmark_vertices)
        self._examples: dict[str, object] = {}
        self._landmark_means: dict[str, np.ndarray] = {}
        self._groups = {d_.group: d_ for d_ in m.deformation}
        #: The method ``auto`` runs for this model (surfaces.auto_method), chosen once here.
        self.auto_method = _surfaces.auto_method(self)
        self.load_ms = (time.perf_counter() - t0) * 1000.0

    # ---- 3D landmarks (section 5)
    def camera(self, lf: _lf.LandmarkFile, projection: str | None = None):
        proj = projection or lf.projection
        p = self.fs.Projection.PERSPECTIVE if proj == "perspective" else self.fs.Projection.PARALLEL
        return self.fs.Camera(p, float(lf.focal_length_px), tuple(map(float, lf.principal_point)),
                              int(lf.width), int(lf.height))

    def landmark_prior_mean(self, settings: Settings | None) -> np.ndarray:
        """Mean 3D landmarks of the chosen gender x ethnicity group (the overall mean for small
        groups). Under perspective projection size and distance are ambiguous, so the size
        comes from the prior; face size differs by up to 15% between groups (README)."""
        if settings is None:
            return np.asarray(self.model.landmark_pca.mean)
        group, _ = self.group_for(settings)
        if group not in self._landmark_means:
            lm = np.asarray(self.model.subject_landmarks)
            members = list(self._groups[group].subjects) if group != "all" else list(range(len(lm)))
            self._landmark_means[group] = lm[members].mean(axis=0)
        return self._landmark_means[group]

    def landmarks3d(self, lf: _lf.LandmarkFile, projection: str | None = None,
                    settings: Settings | None = None):
        pts = np.where(lf.observed[:, None], lf.points, 0.0)
        return self.estimator.estimate(pts, [bool(o) for o in lf.observed], self.camera(lf, projection),
                                       prior_mean=self.landmark_prior_mean(settings))

    def sized_landmarks3d(self, lf: _lf.LandmarkFile, settings: Settings):
        """:meth:`landmarks3d` with the user's known size applied (:mod:`.known_size`): the
        estimate, its landmarks (#83 by 3 mm), the camera centre (3, mm, moved with the scale),
        the scale factor k (1 without a known size; a parallel scale becomes scale / k) and the
        report's ``known_size`` entry (None without a known size). Without a known size the
        bundle's calibrated size prior scales the landmarks instead (known_size.calibrate; k is
        its factor, 1 for a bundle without one). The factor was fitted for a perspective camera,
        so a parallel projection gets none (k = 1; known_size.prior_entry says so)."""
        est = self.landmarks3d(lf, settings.projection, settings)
        lm3, k, m, size_info = _known_size.apply(np.asarray(est.landmarks),
                                                 list(self.model.landmark_names),
                                                 settings.ipd_mm, settings.face_width_mm)
        if size_info is None and (settings.projection or lf.projection) != "parallel":
            lm3, k, m, _prior = _known_size.calibrate(lm3, self.bundle.size_calibration)
        centre = np.asarray(est.camera_centre)
        if size_info is not None or k != 1.0:
            centre = m + k * (centre - m)
        return est, lm3, centre, k, size_info

    # ---- surfaces (section 6.1 and the baselines)
    def group_for(self, settings: Settings) -> tuple[str, bool]:
        g = self._groups.get(settings.group)
        if g is not None and len(g.subjects) >= MIN_GROUP_SIZE:
            return settings.group, False
        return "all", True

    def deformation(self, group: str):
        """The group's deformation PCA, its components decoded from the file if the load left
        them out."""
        d = self._groups[group]
        if not d.loaded:
            part = self.fs.load_statistical_model(str(self.model_file), groups=[group],
                                                  vertex_pca=False, detector=False)
            d = self._groups[group] = next(x for x in part.deformation if x.group == group)
        return d

    def vertex_pca(self):
        """The vertex PCA of the linear baseline (decoded on first use if the load left it out)."""
        if getattr(self, "_vertex_pca", None) is None:
            p = self.model.vertex_pca
            if p.num_components == 0 and p.dimension > 0 and len(p.variances) > 0:
                p = self.fs.load_statistical_model(str(self.model_file), groups=[],
                                                   detector=False).vertex_pca
            self._vertex_pca = p
        return self._vertex_pca

    def examples(self, group: str):
        if group not in self._examples:
            self._examples[group] = self.solver.prepare(self.fs.eigen_surfaces(self.deformation(group)))
        return self._examples[group]

    def surface(self, landmarks: np.ndarray, method: str, settings: Settings) -> tuple[np.ndarray, dict]:
        """The surface of ``method`` (a registered options.METHOD choice, :mod:`.surfaces`)
        for the 3D landmarks (#83 by 3 mm): #V by 3 mm and the report's ``surface`` dict."""
        info: dict = {"method": method}
        return _options.METHOD.function(method)(self, landmarks, settings, info), info

    def texture_synthesizer(self, size: int):
        """The (cached) texture synthesizer for one texture size."""
        from . import texture as _texture

        if not hasattr(self, "_synth"):
            self._synth = {}
        if size not in self._synth:
            self._synth[size] = _texture.TextureSynthesizer(self, size)
        return self._synth[size]

    # ---- all of it
    def reconstruct(self, lf: _lf.LandmarkFile, settings: Settings) -> Result:
        settings.validate()
        timings = {}
        t0 = time.perf_counter()
        est, lm3, centre, k, size_info = self.sized_landmarks3d(lf, settings)
        t1 = time.perf_counter()
        timings["landmarks3d"] = round((t1 - t0) * 1000.0, 3)
        projection = settings.projection or lf.projection
        verts, sinfo = self.surface(lm3, settings.method, settings)
        timings["surface"] = round((time.perf_counter() - t1) * 1000.0, 3)
        report = {
            "settings": {"gender": settings.gender, "ethnicity": settings.ethnicity,
                         "skin_tone": settings.skin_tone, "method": settings.method,
                         "projection": projection},
            "landmarks3d": {
                "placed": lf.placed, "iterations": est.iterations, "converged": est.converged,
                "reprojection_rms_px": round(est.reprojection_rms_px, 4),
                "ppca_sigma2_mm2": round(est.sigma2, 5),
                "prior_group": self.group_for(settings)[0],
                "camera_from_file": lf.camera_in_file, "projection": projection,
                "focal_length_px": round(lf.focal_length_px, 3) if projection == "perspective" else None,
                "principal_point": list(lf.principal_point),
                "camera_centre_mm": [round(float(c), 3) for c in centre],
                "parallel_scale_px_per_mm": round(est.parallel_scale / k, 6) if projection == "parallel" else None,
            },
            "surface": sinfo,
        }
        if size_info is not None:
            report["known_size"] = size_info
        else:
            report["size_prior"] = _known_size.prior_entry(self.bundle.size_calibration, projection)
        return Result(landmarks3d=lm3, vertices=verts, report=report, timings_ms=timings,
                      estimate=est, size_scale=k)


def landmarks3d_json(lm3: np.ndarray, names: list[str], observed: np.ndarray) -> dict:
    return {"format": "facesketch.landmarks3d", "version": 1, "units": "mm",
            "frame": "model: +Y up, the face looks toward +Z",
            "names": list(names), "placed": [bool(o) for o in observed],
            "points": np.round(lm3, 4).tolist()}


def dumps(doc: dict) -> str:
    """JSON text with one object key per line and every list on one line: as readable as
    ``indent=1`` for these documents, and encoded by json's C encoder (indent=1 uses the pure
    Python one, about 3 ms per report)."""
    return _dumps(doc, "") + "\n"


def _dumps(value, pad: str) -> str:
    if not isinstance(value, dict) or not value:
        return json.dumps(value)
    inner = pad + " "
    items = [f"{inner}{json.dumps(str(k))}: {_dumps(v, inner)}" for k, v in value.items()]
    return "{\n" + ",\n".join(items) + "\n" + pad + "}"


def __getattr__(name):
    """``reconstruct.METHODS``: the registered surface methods now (options.METHOD.words)."""
    if name == "METHODS":
        return _options.METHOD.words
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
