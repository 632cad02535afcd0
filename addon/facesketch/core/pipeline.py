"""One reconstruction, landmarks -> 3D landmarks -> surface -> cartoon -> texture (bpy-free).

``run(rec, request)`` is the pipeline the command line and the scripting API (``facesketch.api``)
share; ``files(result)`` turns its result into the output files of INTERFACE.md (face.obj,
face.mtl, face_texture.png, landmarks3d.json, report.json; with ``output="head"`` also head.obj,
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

    def validate(self) -> None:
        from . import head

        self.settings.validate()
        head.validate_options(self.output, self.iris, self.eyebrows)
        if self.texture_size is not None:
            _options.TEXTURE_SIZE.check(self.texture_size)
        if self.cartoon is not None:
            self.cartoon.validate()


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


def run(rec, request: Request) -> Output:
    """Run the whole pipeline with a loaded Reconstructor. Bad input raises ValueError."""
    request.validate()
    settings = request.settings
    result = rec.reconstruct(request.landmarks, settings)
    report = dict(result.report)
    timings = dict(result.timings_ms)
    vertices = result.vertices
    cart = request.cartoon
    if cart is not None:
        from . import cartoon as _cartoon

        t = time.perf_counter()
        vertices, cinfo = _cartoon.blend_surface(rec, cart.faces(), result.landmarks3d, cart.mode,
                                                 settings)
        cinfo["color"] = cart.color
        report["cartoon"] = cinfo
        timings["cartoon_surface"] = round((time.perf_counter() - t) * 1000.0, 3)
    img = None
    t = time.perf_counter()
    if request.texture_size is not None:
        synth = rec.texture_synthesizer(request.texture_size)
        img, tinfo = synth.synthesize(result.landmarks3d, settings.gender, settings.ethnicity,
                                      settings.skin_tone)
        if cart is not None:
            faces = cart.faces()
            img = synth.cartoon_texture_multi(img, [(cs.texture, w) for cs, w in faces], cart.color)
            tinfo["cartoon"] = {"base": str(faces[0][0].texture_path), "color": cart.color,
                                "human_detail": round(1.0 - cart.total_weight(), 4)}
            if len(faces) > 1:
                tinfo["cartoon"]["bases"] = [{"base": str(cs.texture_path), "weight": w}
                                             for cs, w in faces]
        report["texture"] = tinfo
    timings["texture"] = round((time.perf_counter() - t) * 1000.0, 3)
    report["output"] = request.output
    head_out = None
    if request.output == "head":
        from . import head as _head

        t = time.perf_counter()
        sub = report["texture"]["regions"]["outline"]["subject"] if img is not None else None
        tone = np.asarray(rec.model.skin_tones.means)[settings.skin_tone]
        head_out = _head.make_head(rec, np.asarray(vertices), request.iris, request.eyebrows,
                                   face_texture=img, texture_subject=sub,
                                   cartoon_weight=cart.total_weight() if cart is not None else None,
                                   skin_rgb=tone, timings=timings)
        timings["head"] = round((time.perf_counter() - t) * 1000.0, 3)
        report["head"] = head_out.report
    report["timings_ms"] = timings
    return Output(vertices=np.asarray(vertices), triangles=rec.triangles, uv=rec.uv,
                  landmarks3d=result.landmarks3d, texture=img, report=report,
                  landmark_names=list(rec.model.landmark_names),
                  observed=np.asarray(request.landmarks.observed), head=head_out)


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
