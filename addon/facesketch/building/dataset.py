"""Build the training set, the held-out set and the statistical model from the open data.

bpy-free. This is the substitute for the paper's licensed BU-3DFE set (paper section 4):

* shape: MakeHuman macro targets (gender x ethnicity x age, MakeHuman's own weighting) plus
  random face modifiers (:mod:`.makehuman`), plus a random combination of the 100 ICT-FaceKit
  identity modes registered onto the template (:mod:`.ict`), so the within-group identity
  variation comes from measured faces;
* texture: the MakeHuman skin of the subject's gender / ethnicity / age bracket (adjacent age
  brackets blended by age), moved into the template's UV layout, with a per-subject tone
  variation (gain and colour cast) so the skin-tone GMM has real spread;
* every subject carries its 83 3D landmarks and labels.

Outputs (``out`` directory, all regenerated, never committed)::

    model.fsm                 statistical model (versioned binary, native core)
    mean_texture.png          mean of the training textures
    mean_face.obj             the mean face (template topology, UVs)
    dataset/subjects.json     labels and parameters of every subject (train and held-out)
    dataset/train_vertices.npy, dataset/heldout_vertices.npy   #N by #V by 3 (mm)
    dataset/heldout_wide_vertices.npy, dataset/heldout_wide.json  the second held-out set
                              (:mod:`.wide_heldout`: a wider generator configuration)
    dataset/textures/<id>.png per-subject textures (template UV layout)
    build_report.json         timings, counts, registration error
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Callable

import numpy as np

from . import generator as _generator
from . import ict as _ict
from ..core import landmarks83 as _lm
from . import makehuman as _mh
from . import model_folder as _folder
from . import wide_heldout as _wide
from ..core import native as _native
from ..core import obj as _obj
from . import template as _template
from ..core.paths import data_dir as _data_dir, project_data_dir
from ..core import options as _options
from ..core import images as _images
from ..core import skin_tone as _skin_tone

#: MakeHuman skin folder names per ethnicity label.
SKIN_RACE = {"european": "caucasian", "african": "african", "asian": "asian"}
#: Age brackets of the MakeHuman skins and the age (years) each represents.
SKIN_AGES = (("young", 25.0), ("middleage", 50.0), ("old", 75.0))
#: Texture regions (paper section 7.1) as groups of landmarks83 regions.
TEXTURE_REGIONS = (("eyes", ("eye_left", "eye_right")), ("brows", ("brow_left", "brow_right")),
                   ("nose", ("nose",)), ("mouth", ("mouth",)), ("outline", ("outline",)))


@dataclass
class BuildSettings:
    """Everything that determines the dataset. The field defaults are the paper configuration
    (``CONFIGS["paper"]``: 100 subjects, the paper's count, ``build-model``'s default);
    ``CONFIGS["wide"]`` is the 600-subject wider population (``--config wide``, README).

    ``generator``: the training population's face generator (:class:`.generator.GeneratorSettings`:
    modifier spread, ethnicity / gender mix, slider ranges, asymmetry, ICT identity spread).
    ``texture_count``: only the first that many training subjects get a texture of their own
    (0: all); each further subject shares the texture (skin, tone) of the textured subject of its
    gender x ethnicity nearest in age, so a larger shape population does not enlarge the bundle.
    The first held-out set is always drawn with the paper's generator (:data:`HELDOUT_GENERATOR`)."""

    train_seed: int = 1
    heldout_seed: int = 2
    train_count: int = 100
    train_female: int = 56
    heldout_count: int = 30
    heldout_female: int = 17
    generator: GeneratorSettings = _generator.PAPER
    texture_size: int = 512
    tone_gain_sd: float = 0.07       # per-subject brightness: gain = exp(N(0, sd^2))
    tone_cast_sd: float = 0.025      # per-channel colour cast: exp(N(0, sd^2)) per channel
    skin_tone_components: int = 10
    landmark_variance: float = 0.95
    deformation_variance: float = 0.95
    texture_count: int = 0

    def as_dict(self) -> dict:
        """The stored settings (model.fsm metadata, dataset/subjects.json): flat, the generator's
        fields among the others in the order of :data:`STORED_KEYS`."""
        flat = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "generator"}
        flat.update(self.generator.as_dict())
        return {k: (list(flat[k]) if isinstance(flat[k], tuple) else flat[k]) for k in STORED_KEYS}


#: The key order of :meth:`BuildSettings.as_dict`, the layout the stored settings have always had
#: (the model file's metadata is compared byte for byte across builds).
STORED_KEYS = ("train_seed", "heldout_seed", "train_count", "train_female", "heldout_count",
               "heldout_female", "identity_sd", "modifier_amplitude", "texture_size",
               "tone_gain_sd", "tone_cast_sd", "skin_tone_components", "landmark_variance",
               "deformation_variance", "modifier_fraction", "ethnic_dominant", "gender_spread",
               "muscle_range", "weight_range", "asym_amplitude", "texture_count")


#: The build configurations (``build-model --config NAME``): "paper" (the default) reproduces
#: the 100-subject set of the paper's size; "wide" is the 600-subject wider population, better on
#: the second held-out set and worse on the first (README "Issue 14"); its generator is the second
#: held-out set's (:data:`.generator.WIDE`).
DEFAULT_CONFIG = "paper"
CONFIGS = {
    "wide": BuildSettings(train_count=600, train_female=300, generator=_generator.WIDE,
                          deformation_variance=0.5, texture_count=100),
    "paper": BuildSettings(),
}
#: The first held-out set's generator: the paper configuration's, whatever the training config.
HELDOUT_GENERATOR = _generator.PAPER


def config(name: str) -> BuildSettings:
    """A copy of build configuration ``name``; ValueError naming it and the known ones."""
    if name not in CONFIGS:
        raise ValueError(f"unknown build configuration {name!r} (expected {', '.join(CONFIGS)})")
    return replace(CONFIGS[name])


@dataclass
class Subject:
    """One generated subject."""

    subject_id: str
    split: str
    shape: _mh.SubjectShape
    identity: np.ndarray      # ICT mode coefficients
    vertices: np.ndarray      # #V by 3 mm
    skin: dict                # skin folders and blend weights
    tone: dict                # per-subject tone variation
    forehead_rgb: np.ndarray | None = None


def _log(progress: Callable[[str], None] | None, msg: str) -> None:
    if progress:
        progress(msg)


def skin_image_path(data: Path, age_bracket: str, ethnicity: str, gender: str, variant: int) -> Path:
    """The diffuse texture of a MakeHuman skin (variant 1 or 2 where the skin has two)."""
    folder = data / "makehuman" / "skins" / f"{age_bracket}_{SKIN_RACE[ethnicity]}_{gender}"
    name = f"{age_bracket}_{SKIN_RACE[ethnicity]}_{gender}"
    js = folder / f"{name}{'2' if variant == 2 else ''}.json"
    if not js.is_file():
        js = folder / f"{name}.json"
    if not js.is_file():
        raise FileNotFoundError(f"{js}: MakeHuman skin not found")
    spec = json.loads(js.read_text())
    return folder / spec["mapDiffuse"]


def skin_blend(age_years: float) -> list[tuple[str, float]]:
    """Age-bracket weights: linear between the brackets' representative ages, clamped."""
    ages = [a for _, a in SKIN_AGES]
    if age_years <= ages[0]:
        return [(SKIN_AGES[0][0], 1.0)]
    if age_years >= ages[-1]:
        return [(SKIN_AGES[-1][0], 1.0)]
    for (n0, a0), (n1, a1) in zip(SKIN_AGES, SKIN_AGES[1:]):
        if a0 <= age_years <= a1:
            t = (age_years - a0) / (a1 - a0)
            return [(n0, 1.0 - t), (n1, t)]
    raise AssertionError("unreachable")


def forehead_triangles(tmpl: _template.Template, landmarks: list[dict]) -> np.ndarray:
    """Triangles of the forehead patch used for the skin tone (paper section 4) on the template:
    skin_tone.forehead_triangles, the one definition the texture synthesis uses too."""
    return _skin_tone.forehead_triangles(tmpl.vertices, tmpl.triangles,
                                         [e["template_vertex"] for e in landmarks],
                                         [e["name"] for e in landmarks],
                                         [e["region"] for e in landmarks])


def _apply_tone(img: np.ndarray, gain: float, cast: np.ndarray) -> np.ndarray:
    out = img.copy()
    out[..., :3] = np.clip(img[..., :3] * (gain * cast)[None, None, :], 0.0, 1.0)
    return out


def texture_sources(train: list[Subject], texture_count: int) -> dict[str, str]:
    """subject id -> the id of the textured subject whose texture it shares, for the training
    subjects after the first ``texture_count`` (0: none share): the textured subject of the same
    gender x ethnicity nearest in age (ties: the first). A subject of a group without a textured
    one keeps its own texture (and becomes textured)."""
    if texture_count <= 0 or texture_count >= len(train):
        return {}
    textured = list(train[:texture_count])
    out = {}
    for x in train[texture_count:]:
        cands = [y for y in textured if (y.shape.gender_label, y.shape.ethnicity_label)
                 == (x.shape.gender_label, x.shape.ethnicity_label)]
        if not cands:
            textured.append(x)
            continue
        out[x.subject_id] = min(cands, key=lambda y: abs(y.shape.age_years - x.shape.age_years)).subject_id
    return out


def _write_mean_face(path: Path, vertices: np.ndarray, tmpl: _template.Template) -> None:
    _obj.write_obj(path, vertices, tmpl.triangles, tmpl.uv, mtl_name=None)


def build(data: Path | str | None = None, out: Path | str | None = None,
          settings: BuildSettings | None = None,
          progress: Callable[[str], None] | None = print) -> dict:
    """Build dataset and model; returns the build report (also written to build_report.json)."""
    from ..core.paths import model_dir

    s = settings or BuildSettings()
    data = Path(_data_dir(data))
    out = Path(model_dir(out))
    folder = _folder.of(out)
    if not (data / "makehuman" / "base.obj").is_file():
        raise FileNotFoundError(f"{data}: open data not found (expected makehuman/base.obj); set "
                                "$FACESKETCH_DATA or pass --data")
    fs = _native.load()
    timings: dict[str, float] = {}
    t_all = time.perf_counter()

    def lap(name: str, t0: float) -> float:
        t1 = time.perf_counter()
        timings[name] = round((t1 - t0) * 1000.0, 1)
        _log(progress, f"  {name}: {timings[name] / 1000:.2f} s")
        return t1

    t0 = time.perf_counter()
    _log(progress, f"FaceSketch build-model: data {data} -> {out}")
    tmpl = _template.build_template(data)
    proj = project_data_dir()
    committed = _template.load_template_json(proj / "template.json")
    if list(committed["hm08_vertices"]) != [int(i) for i in tmpl.hm08_vertices]:
        raise ValueError(f"{proj / 'template.json'}: does not match the template extracted from "
                         f"{data} (regenerate with tools/make_landmarks.py)")
    landmarks = _lm.load_landmarks83_json(proj / "landmarks83.json")
    lm_vertices = np.array([e["template_vertex"] for e in landmarks], np.int64)
    t0 = lap("template", t0)

    transfer = _ict.register_ict(tmpl, data)
    t0 = lap("ict_registration", t0)

    train_shapes = s.generator.sample_shapes(s.train_seed, s.train_count, s.train_female, data)
    held_shapes = HELDOUT_GENERATOR.sample_shapes(s.heldout_seed, s.heldout_count,
                                                  s.heldout_female, data)
    t0 = lap("makehuman_shapes", t0)

    subjects: list[Subject] = []
    for split, shapes, seed, sd in (
            ("train", train_shapes, s.train_seed, s.generator.identity_sd),
            ("heldout", held_shapes, s.heldout_seed, HELDOUT_GENERATOR.identity_sd)):
        rng = np.random.default_rng([seed, 7919])
        for shp in shapes:
            c = rng.normal(0.0, sd, transfer.modes.shape[0])
            verts = shp.vertices + np.tensordot(c, transfer.modes, axes=1)
            # Keep the subject symmetric in the same way MakeHuman shapes are: ICT identities are
            # not, and the asymmetry is real, so it is kept (no mirror averaging).
            blend = skin_blend(shp.age_years)
            variant = int(rng.integers(1, 3))
            gain = float(np.exp(rng.normal(0.0, s.tone_gain_sd)))
            cast = np.exp(rng.normal(0.0, s.tone_cast_sd, 3))
            subjects.append(Subject(
                subject_id=shp.subject_id, split=split, shape=shp, identity=c, vertices=verts,
                skin={"brackets": [[b, round(w, 4)] for b, w in blend], "variant": variant,
                      "ethnicity": SKIN_RACE[shp.ethnicity_label], "gender": shp.gender_label},
                tone={"gain": round(gain, 5), "cast": [round(float(x), 5) for x in cast]}))
    share = texture_sources([x for x in subjects if x.split == "train"], s.texture_count)
    t0 = lap("identity_modes", t0)

    # Textures: each skin image resampled once into the template layout, then blended per subject.
    size = s.texture_size
    tex_dir = folder.textures_dir
    if tex_dir.exists():
        shutil.rmtree(tex_dir)
    tex_dir.mkdir(parents=True, exist_ok=True)
    tri = tmpl.triangles.astype(np.int32)
    cache: dict[Path, np.ndarray] = {}

    def skin_texture(path: Path) -> np.ndarray:
        if path not in cache:
            src = _images.read_image(path)[..., :3]
            cache[path] = fs.resample_texture(src, tmpl.body_uv, tmpl.uv, tri, size, size, 4, 0.0)
        return cache[path]

    tri_id, _bary, inside = fs.rasterize_uv(tmpl.uv, tri, size, size, 0)
    fh_tris = forehead_triangles(tmpl, landmarks)
    fh_mask = np.isin(tri_id, fh_tris) & inside
    mean_tex = np.zeros((size, size, 3), np.float64)
    for sub in subjects:
        if sub.subject_id in share:
            continue
        img = np.zeros((size, size, 3), np.float32)
        for bracket, w in sub.skin["brackets"]:
            img += w * skin_texture(skin_image_path(data, bracket, sub.shape.ethnicity_label,
                                                    sub.shape.gender_label, sub.skin["variant"]))
        img = _apply_tone(img, sub.tone["gain"], np.asarray(sub.tone["cast"]))
        sub.forehead_rgb = img[fh_mask].mean(axis=0).astype(np.float64)
        _images.write_image(img, tex_dir / f"{sub.subject_id}.png", level=6)
        if sub.split == "train":
            mean_tex += img
    mean_tex /= sum(1 for x in subjects if x.split == "train" and x.subject_id not in share)
    by_id = {x.subject_id: x for x in subjects}
    for sub_id, src in share.items():
        x, y = by_id[sub_id], by_id[src]
        x.skin, x.tone, x.forehead_rgb = y.skin, y.tone, y.forehead_rgb
    _images.write_image(mean_tex.astype(np.float32), folder.mean_texture_file, level=6)
    t0 = lap("textures", t0)

    train = [x for x in subjects if x.split == "train"]
    held = [x for x in subjects if x.split == "heldout"]
    train_v = np.stack([x.vertices for x in train])
    held_v = np.stack([x.vertices for x in held])
    name_to_index = {e["name"]: i for i, e in enumerate(landmarks)}
    regions = [(name, [name_to_index[e["name"]] for e in landmarks if e["region"] in members])
               for name, members in TEXTURE_REGIONS]
    metadata = {"format": "facesketch.model", "settings": s.as_dict(), "data_dir": str(data),
                "registration": transfer.stats,
                "landmarks_file": "data/landmarks83.json", "texture_regions": dict(
                    (n, list(m)) for n, m in TEXTURE_REGIONS)}
    model = fs.build_statistical_model(
        vertices=train_v.reshape(len(train), -1), triangles=tri, uv=tmpl.uv,
        landmark_vertices=[int(i) for i in lm_vertices],
        landmark_names=[e["name"] for e in landmarks], regions=regions,
        gender=[_options.GENDER.words.index(x.shape.gender_label) for x in train],
        ethnicity=[_options.ETHNICITY.words.index(x.shape.ethnicity_label) for x in train],
        age=np.array([x.shape.age_years for x in train]),
        tones=np.stack([x.forehead_rgb for x in train]),
        landmark_variance=s.landmark_variance, deformation_variance=s.deformation_variance,
        skin_tone_components=s.skin_tone_components, seed=s.train_seed,
        metadata_json=json.dumps(metadata))
    t0 = lap("statistical_model", t0)

    np.save(folder.vertices_file("train"), train_v)
    np.save(folder.vertices_file("heldout"), held_v)
    wide_subjects, wide_v = _wide.generate(transfer, data)
    _wide.write(folder.dataset, wide_subjects, wide_v)
    doc = {"format": "facesketch.dataset", "version": 1, "settings": s.as_dict(),
           "landmark_vertices": [int(i) for i in lm_vertices], "subjects": []}
    for x in subjects:
        entry = _generator.subject_entry(x.shape, x.split, x.identity)
        entry.update({"skin": x.skin, "tone": x.tone,
                      "forehead_rgb": [round(float(c), 5) for c in x.forehead_rgb],
                      "texture": (folder.textures_dir / f"{share.get(x.subject_id, x.subject_id)}.png")
                      .relative_to(folder.dataset).as_posix(),
                      "landmarks3d": np.round(x.vertices[lm_vertices], 4).tolist()})
        doc["subjects"].append(entry)
    folder.subjects_file.write_text(json.dumps(doc, indent=1) + "\n")
    _write_mean_face(folder.mean_face_file, np.asarray(model.mean_vertices), tmpl)
    model.save(str(folder.model_file))
    _ict.save_registration_report(transfer, folder.registration_report)
    t0 = lap("write", t0)
    timings["total"] = round((time.perf_counter() - t_all) * 1000.0, 1)
    report = {"timings_ms": timings, "model_file": str(folder.model_file),
              "train": len(train), "heldout": len(held), "registration": transfer.stats}
    folder.build_report.write_text(json.dumps(report, indent=1) + "\n")
    _log(progress, f"  total: {timings['total'] / 1000:.2f} s")
    return report
