"""The face generator's configuration, shared by every set drawn from it (bpy-free).

A generated face is a MakeHuman subject (:func:`.makehuman.sample_population`: macro targets,
random face modifiers, optional asymmetry) plus a random combination of the ICT-FaceKit identity
modes, c ~ N(0, identity_sd^2). :class:`GeneratorSettings` holds what shapes that population; the
training set (:class:`.dataset.BuildSettings`), the first held-out set
(:data:`.dataset.HELDOUT_GENERATOR`) and the second, wider one (:class:`.wide_heldout.WideSettings`)
each carry one.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

from . import makehuman as _mh


@dataclass(frozen=True)
class GeneratorSettings:
    """The generator; the defaults are the paper configuration's.

    ``modifier_amplitude`` / ``modifier_fraction``: each face modifier is used with that
    probability at N(0, amplitude^2); ``ethnic_dominant`` and ``gender_spread``: mixed ethnicity /
    gender weights (:func:`.makehuman.sample_subject`); ``muscle_range`` / ``weight_range``: the
    macro sliders' uniform ranges; ``asym_amplitude`` (> 0: asymmetric faces with the asym
    targets, else mirror-symmetric ones); ``identity_sd``: the ICT identity coefficients' spread."""

    modifier_amplitude: float = 0.25
    modifier_fraction: float = 0.5
    ethnic_dominant: tuple = (0.75, 1.0)
    gender_spread: float = 0.15
    muscle_range: tuple = (0.35, 0.65)
    weight_range: tuple = (0.35, 0.65)
    asym_amplitude: float = 0.0
    identity_sd: float = 0.8

    def as_dict(self) -> dict:
        """The fields, in their order, JSON-ready (tuples as lists)."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in fields(self)}

    def population_kw(self) -> dict:
        """The keyword arguments of :func:`.makehuman.sample_population`."""
        return {"modifier_amplitude": self.modifier_amplitude, "symmetric": self.asym_amplitude <= 0,
                "modifier_fraction": self.modifier_fraction, "asym_amplitude": self.asym_amplitude,
                "ethnic_dominant": tuple(self.ethnic_dominant), "gender_spread": self.gender_spread,
                "muscle_range": tuple(self.muscle_range), "weight_range": tuple(self.weight_range)}

    def sample_shapes(self, seed: int, count: int, female: int, data: Path | str | None = None,
                      ages: tuple[float, float] = _mh.ADULT_AGES) -> list:
        """``count`` MakeHuman subjects (``female`` of them female) of this generator,
        deterministic for ``seed`` (:func:`.makehuman.sample_population`)."""
        return _mh.sample_population(seed, count, female, ages=tuple(ages), data=data,
                                     **self.population_kw())


def subject_entry(shape, split: str, identity) -> dict:
    """A generated subject's JSON record: its MakeHuman parameters, the split it belongs to, its
    labels and its ICT identity coefficients (rounded to 5 decimals)."""
    entry = shape.params()
    entry.update({"split": split, "gender": shape.gender_label, "ethnicity": shape.ethnicity_label,
                  "identity_coefficients": [round(float(x), 5) for x in identity]})
    return entry


#: The paper configuration's generator: training and the first held-out set.
PAPER = GeneratorSettings()
#: The wider generator: the second held-out set and the ``wide`` training configuration
#: (every modifier at sigma 0.4, mixed ethnicity and gender, wider sliders, asymmetric faces,
#: the ICT model's measured identity spread N(0, 1)).
WIDE = GeneratorSettings(modifier_amplitude=0.4, modifier_fraction=1.0, ethnic_dominant=(0.5, 1.0),
                         gender_spread=0.3, muscle_range=(0.15, 0.85), weight_range=(0.15, 0.85),
                         asym_amplitude=0.3, identity_sd=1.0)
