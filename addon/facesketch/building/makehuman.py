"""A labelled synthetic population of faces, made the way MakeHuman 1.1 makes people (bpy-free).

MakeHuman builds a person as ``base mesh + sum_k w_k * target_k`` where every ``.target`` file is a
sparse list of per-vertex offsets (decimetres, hm08 base-mesh indices) and the weights ``w_k`` come
from *modifiers*. This module reproduces that for the face template (``template.build_template``):

* :func:`read_target` / :func:`load_target` parse the targets (numpy, cached);
* :func:`macro_weights` reproduces the *macro* modifiers (gender, age, ethnicity, muscle, weight);
* :func:`face_modifiers` lists the face *detail* modifiers of ``modeling_modifiers.json``;
* :func:`sample_subject` / :func:`sample_population` draw labelled random subjects.

MakeHuman rules reproduced (``apps/human.py`` and ``apps/humanmodifier.py`` of MakeHuman 1.1,
makehumancommunity/makehuman):

1. **Gender** ``g`` in [0, 1] (0 = female, 1 = male): ``maleVal = g``, ``femaleVal = 1 - g``.
2. **Age** slider ``a`` in [0, 1]; years <-> slider is piecewise linear through
   1 y (a=0), 25 y (a=0.5), 90 y (a=1) (``Human.setAgeYears``/``getAgeYears``: MIN_AGE 1,
   MID_AGE 25, MAX_AGE 90), so a=0.1875 is 10 years. ``Human._setAgeVals``::

       a < 0.5:  oldVal = 0, babyVal = max(0, 1 - 5.333 a), youngVal = max(0, 3.2 (a - 0.1875)),
                 childVal = max(0, min(1, 5.333 a) - youngVal)
       a >= 0.5: babyVal = childVal = 0, oldVal = max(0, 2a - 1), youngVal = 1 - oldVal

   i.e. the four age families are a partition of unity with control points baby 0,
   child 0.1875, young 0.5, old 1 (5.333 is MakeHuman's literal constant for 1/0.1875).
3. **Ethnicity** african/asian/caucasian values are normalised to sum 1 (``_setEthnicVals``;
   all zero resets to 1/3 each, MakeHuman's default).
4. **Muscle** ``m`` and **Weight** ``w`` (``_setMuscleVals``/``_setWeightVals``)::

       maxmuscleVal = max(0, 2m - 1), minmuscleVal = max(0, 1 - 2m),
       averagemuscleVal = 1 - maxmuscleVal - minmuscleVal      (same for weight)

5. **Target weight** = product of the macro-variable values named in the target's file name
   (``getTargetWeights``; the modifier-group factor is 1 for macro modifiers):
   ``macrodetails/{race}-{gender}-{age}`` gets ``race * gender * age`` (group ``macrodetails``,
   24 targets, weights sum to 1) and ``macrodetails/universal-{gender}-{age}-{muscle}-{weight}``
   gets ``gender * age * muscle * weight`` (group ``macrodetails-universal``, 72 targets,
   weights sum to 1; the 8 ``averagemuscle-averageweight`` files are empty).
6. **Height / body proportions** (groups ``macrodetails-height``/``-proportions``): their
   targets are not in the staged data. At MakeHuman's default value 0.5 both
   ``min/maxheightVal`` and ``uncommon/idealproportionsVal`` are 0 and the "average"/"regular"
   level has no target file, so leaving them at 0.5 is exact: they are not used.
7. **Detail modifiers** (``UniversalModifier``): a modifier with ``min``/``max`` targets takes a
   value v in [-1, 1], applying the ``min`` ("decr") target with weight ``-min(v, 0)`` and the
   ``max`` ("incr") target with weight ``max(v, 0)``; a single-target modifier (e.g.
   ``head-oval``) takes v in [0, 1]. Left/right modifiers are found as MakeHuman does
   (``getSymmetrySide``: an ``l``/``r`` token in the dash-separated name; the opposite swaps it)
   and, like MakeHuman's symmetry mode, a symmetric face gives both sides the same value.

Not sampled: the head-pose modifiers ``head-trans-*`` (pure 2-3 cm translations of the whole head)
and ``head-angle`` (a tilt), see :data:`POSE_MODIFIERS`, and the ``ears`` group (the ears are not
in the template; their targets would only drag its boundary, see :func:`face_modifiers`).

Not reproduced: the ``asym-*`` targets (MakeHuman's asymmetry plug-in) are skipped by default;
``sample_subject(..., asym_amplitude=s)`` adds them with weights uniform in [0, s] (the subject is
then not mirror symmetric). Targets that only move the face sideways/tilt it (``head-trans-in|out``,
``head-angle``, ``nose-trans-in|out``, ``mouth-trans-in|out`` ...) are detected numerically (a
target that is not its own mirror image and has no left/right partner) and excluded from symmetric
faces. Tiny asymmetries of the stored (3-decimal) target data are removed by mirror-averaging the
result when ``symmetric=True`` (documented in :func:`sample_subject`).

Units: targets are decimetre offsets on base-mesh indices; :func:`load_target` returns dense
millimetre offsets on the template's vertices, so a subject is
``t.vertices + sum_k w_k * load_target(k)`` == ``(base + sum_k w_k target_k) * 100 - origin``.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import template as _template
from ..core.paths import data_dir as _data_dir

#: MakeHuman's age control points (Human.MIN_AGE, MID_AGE, MAX_AGE), years.
MIN_AGE, MID_AGE, MAX_AGE = 1.0, 25.0, 90.0
#: The three MakeHuman ethnicities, and the dataset labels that map onto them.
RACES = ("african", "asian", "caucasian")
ETHNICITY_LABELS = {"european": "caucasian", "african": "african", "asian": "asian"}
GENDER_LABELS = ("female", "male")
#: Modifier groups of modeling_modifiers.json that shape the face (``ears``: opt-in, see
#: :func:`face_modifiers`).
FACE_GROUPS = ("head", "forehead", "eyebrows", "eyes", "nose", "mouth", "chin", "cheek")
#: Detail modifiers that are head pose, not face shape (rigid translations of the whole head and
#: the head tilt): never sampled.
POSE_MODIFIERS = ("head/head-angle-in|out", "head/head-trans-in|out", "head/head-trans-down|up",
                  "head/head-trans-backward|forward")
#: Adult age range of the population, years.
ADULT_AGES = (18.0, 80.0)

_COMMENT = re.compile(rb"(?m)^\s*#.*$")
_SPARSE: dict[str, tuple[np.ndarray, np.ndarray]] = {}
_DENSE: dict[tuple, np.ndarray] = {}
_TEMPLATES: dict[str, _template.Template] = {}
_MODS: dict[tuple, tuple] = {}


# --------------------------------------------------------------------------------------------
# Targets
# --------------------------------------------------------------------------------------------

def targets_dir(data: Path | str | None = None) -> Path:
    return Path(_data_dir(data)) / "makehuman" / "targets"


def read_target(path: Path | str) -> tuple[np.ndarray, np.ndarray]:
    """Parse a ``.target`` file -> (base-mesh indices #K int64, offsets #K by 3 float64, dm).

    Cached by absolute path. Comment lines start with ``#``; an empty target gives K = 0.
    """
    key = str(Path(path).resolve())
    hit = _SPARSE.get(key)
    if hit is not None:
        return hit
    raw = _COMMENT.sub(b"", Path(key).read_bytes())
    vals = np.array(raw.split(), dtype=np.float64)
    if vals.size % 4:
        raise ValueError(f"{path}: expected 'index dx dy dz' lines")
    vals = vals.reshape(-1, 4)
    idx = vals[:, 0].astype(np.int64)
    if not np.array_equal(idx, vals[:, 0]):
        raise ValueError(f"{path}: non-integer vertex index")
    out = (idx, np.ascontiguousarray(vals[:, 1:]))
    _SPARSE[key] = out
    return out


def load_target(path: Path | str, hm08_vertices: np.ndarray) -> np.ndarray:
    """Dense #V by 3 offset (mm) of a target restricted to the template's base-mesh vertices."""
    hm08 = np.asarray(hm08_vertices, np.int64)
    # keyed by the path as given (resolving it costs more than the rest of a cached call)
    key = (str(path), len(hm08), hash(hm08.tobytes()))
    hit = _DENSE.get(key)
    if hit is not None:
        return hit
    idx, dm = read_target(path)
    size = int(max(hm08.max(initial=0), idx.max(initial=0))) + 1
    remap = -np.ones(size, np.int64)
    remap[hm08] = np.arange(len(hm08))
    k = remap[idx]
    keep = k >= 0
    dense = np.zeros((len(hm08), 3))
    np.add.at(dense, k[keep], dm[keep] * _template.HM08_TO_MM)
    dense.setflags(write=False)
    _DENSE[key] = dense
    return dense


def clear_cache() -> None:
    _SPARSE.clear()
    _DENSE.clear()
    _TEMPLATES.clear()
    _MODS.clear()


def get_template(data: Path | str | None = None) -> _template.Template:
    """``template.build_template`` cached per data directory."""
    key = str(Path(_data_dir(data)).resolve())
    if key not in _TEMPLATES:
        _TEMPLATES[key] = _template.build_template(Path(key))
    return _TEMPLATES[key]


# --------------------------------------------------------------------------------------------
# Macro modifiers
# --------------------------------------------------------------------------------------------

def age_years_to_slider(age_years: float) -> float:
    """``Human.setAgeYears``: 1 y -> 0, 25 y -> 0.5, 90 y -> 1 (piecewise linear)."""
    y = float(age_years)
    if not MIN_AGE <= y <= MAX_AGE:
        raise ValueError(f"age {y} outside [{MIN_AGE}, {MAX_AGE}] years")
    if y < MID_AGE:
        return (y - MIN_AGE) / ((MID_AGE - MIN_AGE) * 2)
    return (y - MID_AGE) / ((MAX_AGE - MID_AGE) * 2) + 0.5


def slider_to_age_years(age: float) -> float:
    """``Human.getAgeYears``."""
    if age < 0.5:
        return MIN_AGE + ((MID_AGE - MIN_AGE) * 2) * age
    return MID_AGE + ((MAX_AGE - MID_AGE) * 2) * (age - 0.5)


def age_values(age: float) -> dict[str, float]:
    """``Human._setAgeVals`` for the age slider ``age`` in [0, 1]."""
    a = min(max(float(age), 0.0), 1.0)
    if a < 0.5:
        old = 0.0
        baby = max(0.0, 1 - a * 5.333)
        young = max(0.0, (a - 0.1875) * 3.2)
        child = max(0.0, min(1.0, 5.333 * a) - young)
    else:
        child = baby = 0.0
        old = max(0.0, a * 2 - 1)
        young = 1 - old
    return {"baby": baby, "child": child, "young": young, "old": old}


def _three_level(v: float, name: str) -> dict[str, float]:
    v = min(max(float(v), 0.0), 1.0)
    hi = max(0.0, v * 2 - 1)
    lo = max(0.0, 1 - v * 2)
    return {"min" + name: lo, "average" + name: 1 - (hi + lo), "max" + name: hi}


def normalise_ethnic(ethnic: dict[str, float]) -> dict[str, float]:
    vals = {r: max(0.0, float(ethnic.get(r, 0.0))) for r in RACES}
    unknown = set(ethnic) - set(RACES)
    if unknown:
        raise ValueError(f"unknown ethnicities {sorted(unknown)} (MakeHuman has {RACES})")
    total = sum(vals.values())
    if total <= 0:
        return {r: 1.0 / 3 for r in RACES}
    return {r: v / total for r, v in vals.items()}


def macro_weights(gender: float, age_years: float, ethnic: dict[str, float],
                  muscle: float = 0.5, weight: float = 0.5) -> dict[str, float]:
    """MakeHuman 1.1 macro target weights: ``"macrodetails/<file stem>" -> weight`` (non-zero only).

    ``gender`` 0 = female .. 1 = male; ``age_years`` 1..90; ``ethnic`` african/asian/caucasian
    (normalised to sum 1); ``muscle``/``weight`` sliders 0..1 (0.5 = average). See the module
    docstring for the rules. Both families (race and universal) sum to 1.
    """
    g = min(max(float(gender), 0.0), 1.0)
    gv = {"female": 1 - g, "male": g}
    av = age_values(age_years_to_slider(age_years))
    ev = normalise_ethnic(ethnic)
    mv = _three_level(muscle, "muscle")
    wv = _three_level(weight, "weight")
    out: dict[str, float] = {}
    for gn, gw in gv.items():
        for an, aw in av.items():
            if gw * aw == 0:
                continue
            for rn, rw in ev.items():
                if rw:
                    out[f"macrodetails/{rn}-{gn}-{an}"] = rw * gw * aw
            for mn, mw in mv.items():
                for wn, ww in wv.items():
                    if mw * ww:
                        out[f"macrodetails/universal-{gn}-{an}-{mn}-{wn}"] = gw * aw * mw * ww
    return out


# --------------------------------------------------------------------------------------------
# Face (detail) modifiers
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class FaceModifier:
    """One MakeHuman detail modifier. ``decr`` is None for a single-target (0..1) modifier.

    ``opposite``: the name of the mirror (left/right) modifier, or None. ``self_symmetric``:
    for an unpaired modifier, whether its deformation is its own mirror image (set by
    :func:`face_modifiers` when a template is given; None if unknown).
    """

    name: str
    decr: Path | None
    incr: Path
    group: str
    opposite: str | None = None
    self_symmetric: bool | None = None

    @property
    def lo(self) -> float:
        return 0.0 if self.decr is None else -1.0

    def __iter__(self):  # (name, decr_target_path or None, incr_target_path)
        return iter((self.name, self.decr, self.incr))


def _opposite_name(name: str) -> str | None:
    group, _, rest = name.partition("/")
    toks = rest.split("-")
    if "l" not in toks and "r" not in toks:
        return None
    return group + "/" + "-".join("r" if p == "l" else "l" if p == "r" else p for p in toks)


def face_modifiers(data_dir: Path | str | None = None,
                   hm08_vertices: np.ndarray | None = None,
                   include_ears: bool = False) -> list[FaceModifier]:
    """The face-relevant detail modifiers of ``modeling_modifiers.json``.

    Groups head, forehead, eyebrows, eyes, nose, mouth, chin, cheek (134 - 18 = 116 modifiers).
    The ears are not part of the template: the ear targets only reach its boundary at the ear
    root (about 15 % of an ear target's vertices, e.g. ``ear-trans-down|up`` drags 60 boundary
    vertices by up to 20 mm, ``ear-lobe``/``ear-flap`` none), which would only stretch the
    template's edge, so the ``ears`` group is left out unless ``include_ears=True`` (then the
    18 ear modifiers that touch the template are listed). Names follow MakeHuman
    (``group/target-min|max``, e.g. ``cheek/l-cheek-bones-decr|incr``). Each item unpacks to
    ``(name, decr_target_path or None, incr_target_path)``. With ``hm08_vertices`` (default: the
    template's), modifiers whose targets do not move any template vertex are dropped and
    ``self_symmetric`` is computed.
    """
    mh = Path(_data_dir(data_dir)) / "makehuman"
    t = get_template(data_dir)
    hm08, mirror = t.hm08_vertices, t.mirror
    if hm08_vertices is not None and not np.array_equal(hm08_vertices, hm08):
        hm08, mirror = np.asarray(hm08_vertices, np.int64), None
    key = (str(mh.resolve()), hash(hm08.tobytes()), include_ears)
    if key in _MODS:
        return list(_MODS[key])
    tdir = mh / "targets"
    doc = json.loads((mh / "modifiers" / "modeling_modifiers.json").read_text())
    mods: list[FaceModifier] = []
    for grp in doc:
        group = grp["group"]
        if group not in FACE_GROUPS and not (include_ears and group == "ears"):
            continue
        for m in grp["modifiers"]:
            if "target" not in m:
                continue
            tgt = m["target"]
            if "min" in m and "max" in m:
                name = f"{group}/{tgt}-{m['min']}|{m['max']}"
                decr = tdir / group / f"{tgt}-{m['min']}.target"
                incr = tdir / group / f"{tgt}-{m['max']}.target"
            else:
                name, decr, incr = f"{group}/{tgt}", None, tdir / group / f"{tgt}.target"
            for p in (decr, incr):
                if p is not None and not p.is_file():
                    raise FileNotFoundError(p)
            mods.append(FaceModifier(name, decr, incr, group))
    names = {m.name for m in mods}
    mods = [FaceModifier(m.name, m.decr, m.incr, m.group,
                         _opposite_name(m.name) if _opposite_name(m.name) in names else None)
            for m in mods]
    out = []
    for m in mods:
        dense = [load_target(p, hm08) for p in (m.decr, m.incr) if p is not None]
        if max(np.abs(d).max() for d in dense) == 0:
            continue  # does not touch the face template
        sym = None
        if mirror is not None and m.opposite is None:
            sym = all(_asymmetry(d, mirror) < 0.05 for d in dense)
        out.append(FaceModifier(m.name, m.decr, m.incr, m.group, m.opposite, sym))
    _MODS[key] = tuple(out)
    return out


def _mirror_field(d: np.ndarray, mirror: np.ndarray) -> np.ndarray:
    """The mirror image of a per-vertex field (x negated, vertices swapped)."""
    return d[mirror] * np.array([-1.0, 1.0, 1.0])


def _asymmetry(d: np.ndarray, mirror: np.ndarray) -> float:
    """Relative asymmetry of a deformation: |d - mirror(d)| / |d| (0 = symmetric)."""
    n = np.linalg.norm(d)
    return float(np.linalg.norm(d - _mirror_field(d, mirror)) / n) if n else 0.0


def asym_targets(data_dir: Path | str | None = None) -> list[Path]:
    return sorted((targets_dir(data_dir) / "asym").glob("asym-*.target"))


# --------------------------------------------------------------------------------------------
# Subjects
# --------------------------------------------------------------------------------------------

@dataclass
class SubjectShape:
    """One synthetic subject: template vertex positions (mm, model frame) and its parameters."""

    subject_id: str
    gender_label: str           # "female" / "male"
    ethnicity_label: str        # "european" / "african" / "asian"
    age_years: float
    gender: float               # MakeHuman gender slider (0 female .. 1 male)
    age: float                  # MakeHuman age slider (0..1)
    ethnic: dict[str, float]    # african/asian/caucasian, sum 1
    muscle: float
    weight: float
    modifiers: dict[str, float]  # detail modifier name -> value
    asym: dict[str, float]      # asym target stem -> weight (empty when symmetric)
    symmetric: bool
    vertices: np.ndarray = field(repr=False)   # #V by 3 mm
    translation_mm: np.ndarray = field(default_factory=lambda: np.zeros(3))  # removed (center)
    seed: int | None = None

    @property
    def raw_vertices(self) -> np.ndarray:
        """``(base + sum w * targets) * 100 - origin`` without the centering translation."""
        return self.vertices + self.translation_mm

    def params(self) -> dict:
        """JSON-ready labels/parameters (everything but the vertices)."""
        return {"subject_id": self.subject_id, "gender_label": self.gender_label,
                "ethnicity_label": self.ethnicity_label, "age_years": round(self.age_years, 3),
                "makehuman": {"gender": self.gender, "age": self.age, "ethnic": dict(self.ethnic),
                              "muscle": self.muscle, "weight": self.weight,
                              "height": 0.5, "bodyproportions": 0.5},
                "modifiers": dict(self.modifiers), "asym": dict(self.asym),
                "symmetric": self.symmetric, "seed": self.seed,
                "translation_mm": [float(x) for x in self.translation_mm]}


def compose(macro: dict[str, float], modifiers: dict[str, float],
            asym: dict[str, float] | None = None, data: Path | str | None = None,
            symmetric: bool = False) -> np.ndarray:
    """Template vertices (mm) for macro weights + detail-modifier values (+ asym weights)."""
    t = get_template(data)
    tdir = targets_dir(data)
    mods = {m.name: m for m in face_modifiers(data, include_ears=True)}
    X = t.vertices.copy()
    for name, w in macro.items():
        if w:
            X += w * load_target(tdir / f"{name}.target", t.hm08_vertices)
    for name, v in modifiers.items():
        m = mods[name]
        if v > 0:
            X += v * load_target(m.incr, t.hm08_vertices)
        elif v < 0:
            if m.decr is None:
                raise ValueError(f"{name}: single-target modifier takes values in [0, 1]")
            X += -v * load_target(m.decr, t.hm08_vertices)
    for stem, w in (asym or {}).items():
        if w:
            X += w * load_target(tdir / "asym" / f"{stem}.target", t.hm08_vertices)
    if symmetric:
        X = 0.5 * (X + _mirror_field(X, t.mirror))
    return X


def _macro_draw(rng: np.random.Generator, gender_label: str, ethnicity_label: str,
                gender_spread: float = 0.15, ethnic_dominant: tuple[float, float] = (0.75, 1.0)):
    if gender_label not in GENDER_LABELS:
        raise ValueError(f"gender_label {gender_label!r} not in {GENDER_LABELS}")
    if ethnicity_label not in ETHNICITY_LABELS:
        raise ValueError(f"ethnicity_label {ethnicity_label!r} not in {tuple(ETHNICITY_LABELS)}")
    if not 0.5 <= ethnic_dominant[0] <= ethnic_dominant[1] <= 1.0:
        raise ValueError(f"ethnic_dominant {ethnic_dominant!r}: the labelled ethnicity's weight "
                         "range must lie in [0.5, 1] (so the label stays the largest weight)")
    g = rng.uniform(0.0, gender_spread)
    gender = g if gender_label == "female" else 1.0 - g
    dom = ETHNICITY_LABELS[ethnicity_label]
    wd = rng.uniform(*ethnic_dominant)
    others = [r for r in RACES if r != dom]
    split = rng.uniform()
    ethnic = {dom: wd, others[0]: (1 - wd) * split, others[1]: (1 - wd) * (1 - split)}
    return gender, normalise_ethnic(ethnic)


def sample_subject(rng: np.random.Generator, gender_label: str, ethnicity_label: str,
                   age_years: float, modifier_amplitude: float = 0.25,
                   modifier_fraction: float = 0.5, muscle_range=(0.35, 0.65),
                   weight_range=(0.35, 0.65), symmetric: bool = True,
                   asym_amplitude: float = 0.0, subject_id: str = "", center: bool = True,
                   data: Path | str | None = None, gender_spread: float = 0.15,
                   ethnic_dominant: tuple[float, float] = (0.75, 1.0)) -> SubjectShape:
    """One random subject around the given labels.

    Macro values: gender uniform in [0, gender_spread] (female) or [1 - gender_spread, 1]
    (male), default 0.15; the labelled ethnicity ("european" = MakeHuman caucasian) gets a weight
    uniform in ``ethnic_dominant`` (default [0.75, 1]; at least 0.5, so the label is always the
    largest weight), the rest is split uniformly at random between the other two; muscle/weight uniform in the given ranges;
    the age is used as given (years). Detail modifiers: each face modifier (one draw per
    left/right pair) is used with probability ``modifier_fraction``, with a value
    ``N(0, modifier_amplitude)`` clipped to [-1, 1] (single-target 0..1 modifiers such as
    ``head-oval`` take ``|N(0, modifier_amplitude)|`` clipped to [0, 1]). The head pose
    modifiers (:data:`POSE_MODIFIERS`: whole-head translations and tilt) are never used.

    ``symmetric=True`` (default): pairs share their value, unpaired modifiers that are not their
    own mirror image (sideways moves/tilts) are not used, no asym targets, and the result is
    mirror-averaged (removes the rounding-level asymmetry of the stored targets; x of mirror
    vertices is exactly negated). ``symmetric=False``: pairs still share their value but the
    lateral modifiers are allowed, and ``asym_amplitude > 0`` adds each ``asym-*`` target with a
    weight uniform in [0, asym_amplitude].

    ``center=True`` (default): the macro targets move the whole head by up to ~20 cm (body
    height differs with gender and age: a male head sits ~13 cm above a female one), so the
    mean displacement of the template vertices from the neutral template is removed (a pure
    translation, no rotation or scale; sizes stay in mm) and kept in ``translation_mm``;
    ``raw_vertices`` gives the uncentered ``(base + sum w * targets) * 100 - origin``.
    """
    gender, ethnic = _macro_draw(rng, gender_label, ethnicity_label, gender_spread, ethnic_dominant)
    muscle = float(rng.uniform(*muscle_range))
    weight = float(rng.uniform(*weight_range))
    macro = macro_weights(gender, age_years, ethnic, muscle, weight)
    values: dict[str, float] = {}
    for m in face_modifiers(data):
        if m.name in values:
            continue  # the opposite of a pair already drawn
        if m.name in POSE_MODIFIERS:
            continue
        if symmetric and m.opposite is None and m.self_symmetric is False:
            continue
        use = rng.uniform() < modifier_fraction
        v = float(rng.normal(0.0, modifier_amplitude))
        if not use:
            continue
        v = float(np.clip(abs(v), 0.0, 1.0) if m.decr is None else np.clip(v, -1.0, 1.0))
        values[m.name] = v
        if m.opposite:
            values[m.opposite] = v
    asym: dict[str, float] = {}
    if not symmetric and asym_amplitude > 0:
        for p in asym_targets(data):
            asym[p.stem] = float(rng.uniform(0.0, asym_amplitude))
    X = compose(macro, values, asym, data, symmetric=symmetric)
    shift = np.zeros(3)
    if center:
        shift = (X - get_template(data).vertices).mean(0)
        if symmetric:
            shift[0] = 0.0
        X = X - shift
    return SubjectShape(subject_id, gender_label, ethnicity_label, float(age_years), float(gender),
                        age_years_to_slider(age_years), ethnic, muscle, weight, values, asym,
                        symmetric, X, shift)


def _balanced(labels: tuple[str, ...], count: int, start: int) -> list[str]:
    return [labels[(start + i) % len(labels)] for i in range(count)]


def sample_population(seed: int, n: int, female_count: int, modifier_amplitude: float = 0.25,
                      ages: tuple[float, float] = ADULT_AGES, symmetric: bool = True,
                      center: bool = True, data: Path | str | None = None, **subject_kw) -> list[SubjectShape]:
    """``n`` subjects, deterministic for ``seed``: exactly ``female_count`` females; within each
    gender the three ethnicities are as equal as possible (the leftover subjects of the two
    genders go to different ethnicities, so the total is balanced too); ages are stratified
    uniformly over ``ages`` (default 18..80 years) within each gender x ethnicity cell. The list
    is shuffled; ids are ``mh<seed>_<k>``.
    """
    if not 0 <= female_count <= n:
        raise ValueError("female_count must be in [0, n]")
    rng = np.random.default_rng(seed)
    eth = tuple(ETHNICITY_LABELS)
    order = tuple(rng.permutation(eth))
    genders = ["female"] * female_count + ["male"] * (n - female_count)
    ethnics = (_balanced(order, female_count, 0) + _balanced(order, n - female_count, female_count))
    age_of = np.zeros(n)
    lo, hi = ages
    for g in GENDER_LABELS:
        for e in eth:
            cell = [i for i in range(n) if genders[i] == g and ethnics[i] == e]
            m = len(cell)
            if not m:
                continue
            strata = (rng.permutation(m) + rng.uniform(size=m)) / m
            age_of[cell] = lo + (hi - lo) * strata
    perm = rng.permutation(n)
    out = []
    for k, i in enumerate(perm):
        s = sample_subject(rng, genders[i], ethnics[i], float(age_of[i]),
                           modifier_amplitude=modifier_amplitude, symmetric=symmetric, center=center,
                           subject_id=f"mh{seed}_{k:03d}", data=data, **subject_kw)
        s.seed = seed
        out.append(s)
    return out


def mean_shape(gender_label: str, ethnicity_label: str = "european", age_years: float = 30.0,
               center: bool = True, data: Path | str | None = None) -> np.ndarray:
    """The pure macro shape (no detail modifiers) of a group: gender 0/1, one ethnicity,
    average muscle/weight; centered like :func:`sample_subject` unless ``center=False``."""
    g = 0.0 if gender_label == "female" else 1.0
    macro = macro_weights(g, age_years, {ETHNICITY_LABELS[ethnicity_label]: 1.0})
    X = compose(macro, {}, None, data)
    if center:
        shift = (X - get_template(data).vertices).mean(0)
        shift[0] = 0.0
        X = X - shift
    return X
