"""The one registry of the user's choices and limits (bpy-free).

Every option the command line, the scripting API, the Blender add-on and the evaluation offer
is declared here once: its name, label, description, its choices (each a :class:`Choice`
with the command line's word, a label, a description and, for surface methods, the function
that computes it) or its numeric limits and default. Everything else is generated from it:

* the command line's ``choices``, ``default`` and ``--help`` text (``cli.py``: :meth:`Option.cli`),
* the Blender EnumProperty items (INTERFACE.md identifiers: the word upper-cased, ``-`` -> ``_``;
  ``addon/extension/properties.py``: :meth:`Option.enum_items`),
* the evaluation's colours and labels (``evaluate.py``: :meth:`Option.color`, never a KeyError),
* the validation with its message (:meth:`Option.check`: ValueError naming the value; the
  cartoon blend's weights: :func:`check_weights`, with the one :data:`WEIGHT_SUM_TOLERANCE`).

Adding a surface method is one function ``(rec, landmarks #83 by 3 mm, settings, info) -> #V
by 3 mm`` (in :mod:`.surfaces` or anywhere) plus one :meth:`Option.add` line::

    options.METHOD.add(options.Choice("toy", "Toy", "what it does", function=my_surface))

Limits that live in C++ are read from the compiled core (``native_limits``), not repeated.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field
from typing import Callable

from . import surfaces as _surfaces


def enum_id(word: str) -> str:
    """INTERFACE.md's enum identifier of a command-line word: ``surface-only`` -> ``SURFACE_ONLY``."""
    return word.upper().replace("-", "_")


@dataclass(frozen=True)
class Choice:
    """One value of an option: the command line's word, how the UI shows it, what it does."""

    word: str
    label: str
    description: str
    function: Callable | None = None   # surface methods: (rec, landmarks, settings, info) -> #V by 3
    plot_color: str | None = None      # the evaluation's figures (None: from a fixed cycle)

    @property
    def enum_id(self) -> str:
        return enum_id(self.word)


#: Colours for choices that name none (matplotlib's tab10, grey left out).
_COLOR_CYCLE = ("#d62728", "#9467bd", "#8c564b", "#e377c2", "#bcbd22", "#17becf")


@dataclass
class Option:
    """A user option: ``choices`` (an enum) or numeric ``limits`` (inclusive, ints or floats)."""

    name: str                  # the command line's --name and the scene setting's name
    label: str
    description: str
    default: object = None
    choices: list[Choice] = field(default_factory=list)
    limits: tuple | None = None
    cli_extra: str = ""        # more --help text after the generated part
    ui_default: object = None  # the add-on's default when it differs from the command line's

    # ---- choices
    @property
    def words(self) -> tuple[str, ...]:
        return tuple(c.word for c in self.choices)

    def add(self, choice: Choice) -> Choice:
        """Register one more choice (e.g. a surface method); its word must be new."""
        if choice.word in self.words:
            raise ValueError(f"{self.name}: {choice.word!r} is registered already")
        self.choices.append(choice)
        return choice

    def remove(self, word: str) -> None:
        self.choices[:] = [c for c in self.choices if c.word != word]

    def choice(self, word: str) -> Choice:
        """The registered choice ``word``; ValueError naming it and the known ones."""
        for c in self.choices:
            if c.word == word:
                return c
        raise ValueError(f"unknown {self.label.lower()} {word!r} (expected {self._expected()})")

    def function(self, word: str) -> Callable:
        fn = self.choice(word).function
        if fn is None:
            raise ValueError(f"{self.name} {word!r} has no function")
        return fn

    def _expected(self) -> str:
        w = self.words
        return " or ".join(w) if len(w) <= 2 else ", ".join(w)

    def color(self, word: str, index: int | None = None) -> str:
        """The evaluation figures' colour of ``word``: its own, else one from a fixed cycle."""
        for c in self.choices:
            if c.word == word and c.plot_color:
                return c.plot_color
        k = index if index is not None else (self.words.index(word) if word in self.words else 0)
        return _COLOR_CYCLE[k % len(_COLOR_CYCLE)]

    def label_of(self, word: str) -> str:
        for c in self.choices:
            if c.word == word:
                return c.label
        return word

    # ---- numbers
    def check(self, value):
        """``value`` if valid, else ValueError naming it and what is allowed (never clamped)."""
        if self.choices:
            return self.choice(value).word
        lo, hi = self.limits
        integer = isinstance(lo, int)
        ok_type = (isinstance(value, int) if integer else isinstance(value, (int, float))) \
            and not isinstance(value, bool)
        if not ok_type or not lo <= value <= hi:
            kind = "an integer" if integer else "a number"
            raise ValueError(f"{self.label.lower()} must be {kind} {lo}..{hi}, got {value!r}")
        return value

    # ---- generated interfaces
    def cli(self) -> dict:
        """argparse keywords: choices, default and the help text."""
        kw: dict = {"default": self.default}
        if self.choices:
            kw["choices"] = list(self.words)
            kw["metavar"] = "|".join(self.words)
            default = f" (default {self.default})" if self.default is not None else ""
            kw["help"] = f"{self.description}{default}{self.cli_extra}"
        else:
            lo, hi = self.limits
            kw["type"] = int if isinstance(lo, int) else float
            default = "optional" if self.default is None else f"default {self.default}"
            kw["help"] = f"{self.description}, {lo}..{hi} ({default}){self.cli_extra}"
        return kw

    def enum_items(self, extra: tuple[Choice, ...] = ()) -> list[tuple[str, str, str]]:
        """Blender EnumProperty items: (IDENTIFIER, label, description)."""
        return [(c.enum_id, c.label, c.description) for c in (*extra, *self.choices)]

    def enum_default(self) -> str:
        """The add-on's default identifier (``ui_default`` if set, else ``default``)."""
        return enum_id(self.default if self.ui_default is None else self.ui_default)


# ---------------------------------------------------------------- the registry
GENDER = Option("gender", "Gender", "the model's faces to use", "female", [
    Choice("female", "Female", "Use the female faces of the model"),
    Choice("male", "Male", "Use the male faces of the model")])

ETHNICITY = Option("ethnicity", "Ethnicity", "the model's faces to use", "european", [
    Choice("european", "European", "Use the faces of European descent"),
    Choice("african", "African", "Use the faces of African descent"),
    Choice("asian", "Asian", "Use the faces of Asian descent")])

#: The surface methods (paper section 6.1 and the baselines of section 8).
METHOD = Option("method", "Method", "surface method", "meshik", [
    Choice("meshik", "MeshIK", "The paper's method: bends a learned face shape to every landmark",
           _surfaces.meshik, "#1f77b4"),
    Choice("rbf", "RBF", "Simpler: smoothly warps the average face to the landmarks",
           _surfaces.rbf, "#ff7f0e"),
    Choice("linear", "Linear", "Simpler: the closest blend of the learned face shapes",
           _surfaces.linear, "#2ca02c"),
    Choice("mean", "Mean face", "The average face, only moved and scaled onto the sketch",
           _surfaces.mean, "#7f7f7f"),
    Choice("auto", "Auto", "The most accurate on faces the model has not seen (measured): "
                           "MeshIK, or Linear for a model of 300+ faces", _surfaces.auto,
           "#17becf")],
    cli_extra="; meshik is the paper's, auto the measured best", ui_default="auto")

PROJECTION = Option("projection", "Projection", "camera model of the sketch", None, [
    Choice("perspective", "Perspective", "The sketch was drawn as a camera sees (foreshortened)"),
    Choice("parallel", "Parallel", "The sketch was drawn flat, without foreshortening")],
    cli_extra=" (default: the landmark file's camera)")
#: The add-on's extra projection choice: the loaded file's camera (the CLI's default, None).
PROJECTION_FROM_FILE = Choice("file", "Automatic",
                              "The camera saved with loaded landmarks, else perspective")

CARTOON_MODE = Option("cartoon-mode", "Cartoon mode", "cartoon surface", "blend", [
    Choice("surface-only", "Surface only",
           "The cartoon face's own shape, fitted to your landmarks"),
    Choice("blend", "Blend", "A mix of the human face and the cartoon face, set by Weight")])

CARTOON_COLOR = Option("cartoon-color", "Cartoon colour", "cartoon texture colour space", "hsv", [
    Choice("rgb", "RGB", "Copy the sketch face's skin detail in full colour"),
    Choice("hsv", "HSV", "Copy only brightness and saturation: keeps the cartoon's own colours")])

OUTPUT = Option("output", "Output", "what to write", "face", [
    Choice("face", "Face", "The face only (FaceSketch Face)"),
    Choice("head", "Head", "A full head and neck around the face, with eyes, eyebrows, "
                           "eyelashes, teeth, tongue and expression shape keys (FaceSketch Head)")],
    cli_extra="; head: also head.obj + texture, parts/, expressions.npz")

_IRIS_LABELS = {"bluegreen": "Blue-green", "brownlight": "Light brown", "deepblue": "Deep blue",
                "lightblue": "Light blue"}
#: The head's iris textures (MakeHuman's eyes materials).
IRIS = Option("iris", "Iris", "head: iris texture", "brown", [
    Choice(w, _IRIS_LABELS.get(w, w.capitalize()),
           f"The {_IRIS_LABELS.get(w, w).lower()} iris texture of MakeHuman's eyes")
    for w in ("blue", "bluegreen", "brown", "brownlight", "deepblue", "green", "grey", "ice",
              "lightblue")])
#: The head's eyebrow styles (MakeHuman's eyebrow cards).
EYEBROWS = Option("eyebrows", "Eyebrows", "head: eyebrow style", "001", [
    Choice(s, f"Style {s}", f"MakeHuman's eyebrow{s} cards, coloured from the skin tone")
    for s in ("001", "006", "010")])

#: The model's skin tones are numbered 0..SKIN_TONES - 1 (the bundle's GMM has this many
#: components; ModelBundle checks the model against it).
SKIN_TONES = 10
SKIN_TONE = Option("skin-tone", "Skin tone", "skin-tone base (0 the lightest)", 0,
                   limits=(0, SKIN_TONES - 1))

#: The synthesised texture's side in pixels: one default and one set of limits everywhere.
TEXTURE_SIZE = Option("texture-size", "Texture size", "texture width = height in pixels", 1024,
                      limits=(16, 4096))

CARTOON_WEIGHT = Option("cartoon-weight", "Cartoon weight", "0 = human .. 1 = cartoon", 0.5,
                        limits=(0.0, 1.0))

#: How far above 1 a cartoon blend's weights may sum (every weight-sum check uses it: cartoon,
#: texture, command line, pipeline, the add-on's styles and panel). Blender stores a weight as a
#: float32, so styles at 0.6 + 0.4 sum to 1.0000000298 there; such sums are rescaled to 1.
WEIGHT_SUM_TOLERANCE = 1e-6


def check_weights(weights, labels=None) -> list[float]:
    """A cartoon blend's weights (one per CS-face, paper Eq. 5): each a number in [0, 1], all
    summing to at most 1 + :data:`WEIGHT_SUM_TOLERANCE`; a sum within the tolerance above 1 is
    rescaled to exactly 1. ``labels`` (optional, one per weight) name the CS-faces in messages.
    Returns the weights as floats; ValueError naming the bad value (never clamped)."""
    weights = list(weights)
    labels = list(labels) if labels is not None else [None] * len(weights)
    out = []
    for w, label in zip(weights, labels):
        of = f" of {label}" if label is not None else ""
        if isinstance(w, bool) or not isinstance(w, numbers.Real) or not 0.0 <= float(w) <= 1.0:
            raise ValueError(f"cartoon weight{of} must be a number in [0, 1], got {w!r}")
        out.append(float(w))
    total = sum(out)
    if total > 1.0 + WEIGHT_SUM_TOLERANCE:
        raise ValueError(f"cartoon weights sum to {total:.2f} "
                         f"({' + '.join(f'{w:g}' for w in out)}): they must sum to at most 1")
    if total > 1.0:
        out = [w / total for w in out]
        for _ in range(4):  # the division's rounding: take any excess off the largest weight
            if sum(out) <= 1.0:
                break
            k = out.index(max(out))
            out[k] = max(0.0, out[k] - (sum(out) - 1.0))
    return out


#: A known measurement of the face fixes its size (known_size.py); None: from the model's prior.
IPD_MM = Option("ipd-mm", "Interpupillary distance", "known distance between the pupils in mm",
                None, limits=(40.0, 90.0), cli_extra="; fixes the face's size")
FACE_WIDTH_MM = Option("face-width-mm", "Face width",
                       "known face width in mm at the temples (outline_0 to outline_14)", None,
                       limits=(90.0, 200.0), cli_extra="; fixes the face's size")

#: Every option, by name.
OPTIONS = {o.name: o for o in (GENDER, ETHNICITY, METHOD, PROJECTION, CARTOON_MODE,
                                CARTOON_COLOR, OUTPUT, IRIS, EYEBROWS, SKIN_TONE, TEXTURE_SIZE,
                                CARTOON_WEIGHT, IPD_MM, FACE_WIDTH_MM)}

#: What to say when no model bundle is found (add-on and command line alike).
MODEL_BUILD_HINT = ("reinstall the FaceSketch extension, or set the model path in the add-on "
                    "preferences to a model bundle (`tools/facesketch build-model` makes one)")


def native_limits() -> dict:
    """The limits that live in the C++ core, read from the compiled module: the detector's
    image sides (landmarks/landmark_detector.h) and the model format versions."""
    from . import native

    fs = native.load()
    return {"detect_image_side": (fs.MIN_DETECT_IMAGE_SIDE, fs.MAX_DETECT_IMAGE_SIDE),
            "model_format_version": fs.MODEL_FORMAT_VERSION,
            "detector_format_version": fs.DETECTOR_FORMAT_VERSION}


def markdown_table(option: Option) -> str:
    """A docs table of an option's choices (word, label, description)."""
    rows = ["| word | label | what it does |", "|---|---|---|"]
    rows += [f"| `{c.word}` | {c.label} | {c.description} |" for c in option.choices]
    return "\n".join(rows) + "\n"
