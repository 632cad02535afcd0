"""One reconstruction: landmarks -> 3D landmarks -> surface -> cartoon -> texture -> head.

The pipeline is three named stages, each a function of the loaded Reconstructor and a
:class:`Request`; :func:`run` is the three in order, with the face's per-vertex uncertainty
(:mod:`.uncertainty`, issue 14 item 5: report.json ``uncertainty`` and uncertainty.npz) computed
between ``geometry`` and ``texture`` for a human face (not for a cartoon, not with
``Request(uncertainty=False)``; never in :func:`geometry`, so never on a live re-solve). Everyone goes through them: the command
line, the scripting API (``facesketch.api``), batch and the skin-tone evaluation call
:func:`run`; the add-on's Reconstruct and Make Cartoon (``extension/faces.py``) build a Request
from the scene and call :func:`geometry` and :func:`texture` (its background texture job, after
a live drag, calls :func:`texture` in the thread), and live update calls :func:`geometry` with
the session's cached Reconstructor (``session.Session.solve``, a cache of the last human
geometry). The evaluation and the benchmark measure the stages' implementations one by one.

=============  ===========================================================  ====================
stage          what                                                         result
=============  ===========================================================  ====================
``geometry``   landmarks (83 by 2 px) -> 3D landmarks (section 5, with the  :class:`Geometry`
               known size) -> surface (6.1: the options.METHOD function)
               -> cartoon surface (6.2 Eq. 5, when the request has one)
(in ``run``)   the face's uncertainty: the landmark posterior through the   ``Uncertainty``
               surface map (:mod:`.uncertainty`)                            (None: off, cartoon)
``texture``    the human texture (7.1: region search, Poisson blending,     :class:`Texture`
               skin-tone transfer) -> the cartoon texture (7.2)             (None: no texture)
``head``       the head around the face, its texture, parts, expressions    head.HeadOutput
               (``output="head"``, :mod:`.head`)                            (None: a face)
=============  ===========================================================  ====================

``files(result)`` turns run's result into the output files of INTERFACE.md (face.obj,
face.mtl, face_texture.png, landmarks3d.json, report.json, and uncertainty.npz when computed; with ``output="head"`` also head.obj,
head.mtl, head_texture.png, parts/*.obj|mtl|png and expressions.npz, see :mod:`.head`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import images as _images
from . import landmark_file as _lf
from . import options as _options
from . import reconstruct as _reconstruct


@dataclass
class Cartoon:
    """A cartoon request: a loaded CS-face (cartoon.CsFace), Eq. 5's mode and weight, colour.
    Several CS-faces at once (issue 17): ``cs_face`` a list of (CsFace, weight), the weights
    summing to at most 1; ``weight`` is then not used (their sum is the blend weight)."""

    cs_face: object
    mode: str = _options.CARTOON_MODE.default
    weight: float = _options.CARTOON_WEIGHT.default
    color: str = _options.CARTOON_COLOR.default

    def faces(self) -> list:
        """The CS-faces and their weights: [(CsFace, weight), ...]."""
        if isinstance(self.cs_face, (list, tuple)):
            return list(self.cs_face)
        return [(self.cs_face, self.weight)]

    def total_weight(self) -> float:
        return float(sum(w for _cs, w in self.faces()))

    def validate(self) -> None:
        from . import cartoon

        if isinstance(self.cs_face, (list, tuple)):
            cartoon.check_blend_weights(self.cs_face)
        else:
            _options.check_weights([self.weight])
        _options.CARTOON_MODE.check(self.mode)
        _options.CARTOON_COLOR.check(self.color)


@dataclass
class Request:
    """What to reconstruct: the landmarks, the user's settings, the outputs wanted."""

    landmarks: _lf.LandmarkFile
    settings: _reconstruct.Settings = field(default_factory=_reconstruct.Settings)
    texture_size: int | None = _options.TEXTURE_SIZE.default  # None: no texture
    cartoon: Cartoon | None = None
    output: str = _options.OUTPUT.default      # "face" or "head" (INTERFACE.md --output)
    iris: str = _options.IRIS.default          # head: the eyes' iris texture (options.IRIS)
    eyebrows: str = _options.EYEBROWS.default  # head: the eyebrow style 001, 006 or 010
    uncertainty: bool = True   # the face's per-vertex std (uncertainty.py), not for a cartoon

    def validate(self) -> None:
        from . import head

        self.settings.validate()
        head.validate_options(self.output, self.iris, self.eyebrows)
        if self.texture_size is not None:
            _options.TEXTURE_SIZE.check(self.texture_size)
        if self.cartoon is not None:
            self.cartoon.validate()


@dataclass
class Geometry:
    """The geometry stage's result (arrays in mm, the model frame, template vertex order)."""

    request: Request           # what it was solved for
    landmarks3d: np.ndarray    # 83 by 3 mm (the known size applied)
    vertices: np.ndarray       # #V by 3 mm: the human surface
    cartoon: np.ndarray | None  # #V by 3 mm: the cartoon surface (request.cartoon), else None
    report: dict               # settings, landmarks3d, surface[, known_size][, cartoon]
    timings_ms: dict           # landmarks3d, surface[, cartoon_surface]
    estimate: object = None    # the landmark estimate (section 5: EM's result, for posteriors)
    size_scale: float = 1.0    # the known-size factor k applied to it (1 without a known size)

    @property
    def surface(self) -> np.ndarray:
        """The surface the request asked for: the cartoon's with a cartoon, else the human."""
        return self.vertices if self.cartoon is None else self.cartoon


@dataclass
class Texture:
    """The texture stage's result (S by S by 3 float32, 0..1, the template's UV layout)."""

    human: np.ndarray           # the human texture (section 7.1)
    cartoon: np.ndarray | None  # the cartoon texture (7.2, request.cartoon), else None
    report: dict                # the report's ``texture`` entry

    @property
    def image(self) -> np.ndarray:
        """The texture the request asked for: the cartoon's with a cartoon, else the human."""
        return self.human if self.cartoon is None else self.cartoon


@dataclass
class Output:
    """A reconstruction: the mesh (template topology), its texture and the report."""

    vertices: np.ndarray       # #V by 3 mm (the cartoon's when a cartoon was asked for)
    triangles: np.ndarray      # #F by 3
    uv: np.ndarray             # #V by 2
    landmarks3d: np.ndarray    # 83 by 3 mm
    texture: np.ndarray | None  # S by S by 3 float32, 0..1 (None without texture)
    report: dict
    landmark_names: list[str]
    observed: np.ndarray       # 83 bools: placed landmarks
    head: object = None        # head.HeadOutput with output="head", else None
    uncertainty: object = None  # uncertainty.Uncertainty of the face (None for a cartoon)


def _ms(t0: float) -> float:
    return round((time.perf_counter() - t0) * 1000.0, 3)


# ---- the stages
def geometry(rec, request: Request, human: Geometry | None = None) -> Geometry:
    """Stage 1: the request's landmarks -> 3D landmarks -> surface -> cartoon surface (when
    ``request.cartoon``). ``human``: a geometry of the same landmarks and settings already
    solved (the add-on's last solve): its 3D landmarks and surface are taken, only the cartoon
    is solved. Light enough for the add-on's live re-solve (the Reconstructor keeps the
    prepared solvers). Bad input raises ValueError."""
    request.validate()
    settings = request.settings
    if human is None:
        result = rec.reconstruct(request.landmarks, settings)
        lm3, verts = result.landmarks3d, np.asarray(result.vertices)
        report, timings = dict(result.report), dict(result.timings_ms)
        est, k = result.estimate, result.size_scale
    else:
        lm3, verts = human.landmarks3d, human.vertices
        est, k = human.estimate, human.size_scale
        report = {k: v for k, v in human.report.items() if k != "cartoon"}
        timings = {k: v for k, v in human.timings_ms.items() if k != "cartoon_surface"}
    toon = None
    cart = request.cartoon
    if cart is not None:
        from . import cartoon as _cartoon

        t = time.perf_counter()
        toon, cinfo = _cartoon.blend_surface(rec, cart.faces(), lm3, cart.mode, settings)
        toon = np.asarray(toon)
        cinfo["color"] = cart.color
        report["cartoon"] = cinfo
        timings["cartoon_surface"] = _ms(t)
    return Geometry(request, lm3, verts, toon, report, timings, est, k)


def texture(rec, request: Request, geom: Geometry, human: tuple | None = None,
            progress=None) -> Texture | None:
    """Stage 2: the human texture of the 3D landmarks (``rec.texture_synthesizer``, section 7.1)
    and, when ``request.cartoon``, the cartoon texture (the human detail on the CS-faces', 7.2).
    None when ``request.texture_size`` is None. ``human``: (texture, report) of these landmarks
    and settings when the caller has it (the add-on's current texture when the region search
    picks the same faces): not synthesised again. ``progress(stage)`` is called before each
    step ("skin texture", "cartoon texture"). Touches no bpy: the add-on runs it in a
    background thread. Bad input raises ValueError."""
    request.validate()
    if request.texture_size is None:
        return None
    settings = request.settings
    synth = rec.texture_synthesizer(request.texture_size)
    if human is None:
        if progress:
            progress("skin texture")
        img, tinfo = synth.synthesize(geom.landmarks3d, settings.gender, settings.ethnicity,
                                      settings.skin_tone)
    else:
        img, tinfo = human[0], dict(human[1])
    toon = None
    cart = request.cartoon
    if cart is not None:
        if progress:
            progress("cartoon texture")
        faces = cart.faces()
        toon = synth.cartoon_texture_multi(img, [(cs.texture, w) for cs, w in faces], cart.color)
        tinfo["cartoon"] = {"base": str(faces[0][0].texture_path), "color": cart.color,
                            "human_detail": round(1.0 - cart.total_weight(), 4)}
        if len(faces) > 1:
            tinfo["cartoon"]["bases"] = [{"base": str(cs.texture_path), "weight": w}
                                         for cs, w in faces]
    return Texture(img, toon, tinfo)


def head(rec, request: Request, geom: Geometry, tex: Texture | None,
         timings: dict | None = None):
    """Stage 3: with ``request.output == "head"`` the head around the geometry's surface
    (:func:`head_of`: its texture from ``tex``), else None. ``timings``: a dict the head's
    steps' times are added to."""
    if request.output != "head":
        return None
    img = tex.image if tex is not None else None
    sub = tex.report["regions"]["outline"]["subject"] if tex is not None else None
    cart = request.cartoon
    return head_of(rec, geom.surface, request.settings, request.iris, request.eyebrows, img, sub,
                   cart.total_weight() if cart is not None else None, timings)


def head_of(rec, surface, settings, iris: str, eyebrows: str, image=None, subject=None,
            cartoon_weight: float | None = None, timings: dict | None = None):
    """The head stage's work on arrays (:func:`.head.make_head`): the head around ``surface``
    (#V by 3 mm, the face or cartoon surface), ``image`` its S by S by 3 texture (None: no head
    texture) whose outline region came from training subject ``subject``, Eq. 5's total
    ``cartoon_weight`` for a cartoon (None: a human), the skin tone's colour of ``settings``.
    :func:`head` calls it for a request; the add-on's head objects call it with the scene's
    current surfaces and texture (extension/head_objects.py)."""
    from . import head as _head

    tone = np.asarray(rec.model.skin_tones.means)[settings.skin_tone]
    return _head.make_head(rec, np.asarray(surface), iris, eyebrows, face_texture=image,
                           texture_subject=subject, cartoon_weight=cartoon_weight,
                           skin_rgb=tone, timings=timings)


def run(rec, request: Request) -> Output:
    """The whole pipeline, :func:`geometry`, :func:`texture` and :func:`head` in order, with a
    loaded Reconstructor. Bad input raises ValueError."""
    request.validate()
    geom = geometry(rec, request)
    report, timings = dict(geom.report), dict(geom.timings_ms)
    unc = None
    if request.uncertainty and request.cartoon is None:
        from . import uncertainty as _uncertainty

        t = time.perf_counter()
        unc = _uncertainty.for_geometry(rec, geom)
        report["uncertainty"] = unc.report
        timings["uncertainty"] = _ms(t)
    t = time.perf_counter()
    tex = texture(rec, request, geom)
    if tex is not None:
        report["texture"] = tex.report
    timings["texture"] = _ms(t)
    report["output"] = request.output
    t = time.perf_counter()
    head_out = head(rec, request, geom, tex, timings)
    if head_out is not None:
        timings["head"] = _ms(t)
        report["head"] = head_out.report
    report["timings_ms"] = timings
    return Output(vertices=np.asarray(geom.surface), triangles=rec.triangles, uv=rec.uv,
                  landmarks3d=geom.landmarks3d, texture=tex.image if tex is not None else None,
                  report=report, landmark_names=list(rec.model.landmark_names),
                  observed=np.asarray(request.landmarks.observed), head=head_out,
                  uncertainty=unc)


def files(out: Output, report_head: dict | None = None) -> dict:
    """The output files: name -> text, or a callable writing the file at a path."""
    from . import obj

    result: dict = {}
    if out.texture is not None:
        result["face_texture.png"] = lambda path, img=out.texture: _images.write_image(img, path)
    mtl = None if out.texture is None else "face.mtl"
    result["face.obj"] = obj.obj_text(out.vertices, out.triangles, out.uv, mtl_name=mtl)
    if mtl:
        result["face.mtl"] = obj.mtl_text("face_texture.png")
    result["landmarks3d.json"] = _reconstruct.dumps(_reconstruct.landmarks3d_json(
        out.landmarks3d, out.landmark_names, out.observed))
    if out.uncertainty is not None:
        from . import uncertainty as _uncertainty

        result[_uncertainty.FILE_NAME] = lambda path, u=out.uncertainty: _uncertainty.write_npz(u, path)
    if out.head is not None:
        from . import head as _head

        result.update(_head.head_files(out.head))
    report = dict(report_head or {})
    report.update(out.report)
    result["report.json"] = _reconstruct.dumps(report)
    return result


def write(out: Output, out_dir: Path | str, report_head: dict | None = None) -> None:
    """Write the output files into ``out_dir`` (created; every file atomically, nothing
    half-written: safeio.write_dir; its OutputError, an OSError, names the file)."""
    from . import safeio

    safeio.write_dir(Path(out_dir), files(out, report_head))
