"""The one registry of methods and options (core/options.py, issue 11): adding a surface method
is one function plus one registry line, and the command line, the pipeline, the add-on's enum
items and the evaluation's figures all take it from there."""

import json

import numpy as np
import pytest

from conftest import REPO
from facesketch.core import cli, options, pipeline, reconstruct
from facesketch.core import landmark_file as lfm

EXAMPLE = REPO / "data" / "example" / "sketch_landmarks.json"


def toy_surface(rec, landmarks, settings, info):
    """A toy surface method: the mean face moved so its landmark centroid is the landmarks'
    (#V by 3 mm)."""
    shift = np.asarray(landmarks).mean(axis=0) - rec.mean[rec.landmark_vertices].mean(axis=0)
    info["shift_mm"] = [round(float(x), 4) for x in shift]
    return rec.mean + shift


@pytest.fixture
def toy():
    # the one registry line that adds a method
    options.METHOD.add(options.Choice("toy", "Toy", "The mean face, shifted", function=toy_surface))
    yield
    options.METHOD.remove("toy")


def test_a_registered_method_runs_through_the_pipeline(toy, rec):
    lf = lfm.read(EXAMPLE)
    out = pipeline.run(rec, pipeline.Request(lf, reconstruct.Settings(method="toy"),
                                             texture_size=None))
    assert out.report["surface"]["method"] == "toy"
    assert out.report["settings"]["method"] == "toy"
    shift = np.array(out.report["surface"]["shift_mm"])
    assert np.allclose(out.vertices, rec.mean + shift, atol=1e-3)
    lm = out.landmarks3d.mean(axis=0) - rec.mean[rec.landmark_vertices].mean(axis=0)
    assert np.allclose(shift, lm, atol=1e-3)


def test_reconstruct_methods_is_the_registry_now(toy):
    """reconstruct.METHODS is read from options.METHOD on each access, not copied at import
    (docs/architecture.md)."""
    assert "toy" in reconstruct.METHODS
    assert reconstruct.METHODS == options.METHOD.words


def test_a_registered_method_reaches_the_command_line(toy, tmp_path):
    args = cli.build_parser().parse_args(["reconstruct", str(EXAMPLE), "--out", str(tmp_path),
                                          "--method", "toy"])
    assert args.method == "toy"
    assert "toy" in cli.build_parser()._subparsers._group_actions[0].choices[
        "reconstruct"].format_help()


def test_an_unregistered_method_is_refused_everywhere(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.build_parser().parse_args(["reconstruct", str(EXAMPLE), "--out", str(tmp_path),
                                       "--method", "toy"])
    assert exc.value.code == 2 and "toy" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown method 'toy' .*meshik, rbf, linear, mean"):
        reconstruct.Settings(method="toy").validate()


def test_enum_items_colours_and_docs_come_from_the_registry(toy):
    items = options.METHOD.enum_items()
    assert [i[0] for i in items] == ["MESHIK", "RBF", "LINEAR", "MEAN", "AUTO", "TOY"]
    assert items[-1] == ("TOY", "Toy", "The mean face, shifted")
    # INTERFACE.md's identifiers: the word upper-cased, - as _
    assert [i[0] for i in options.CARTOON_MODE.enum_items()] == ["SURFACE_ONLY", "BLEND"]
    assert [i[0] for i in options.PROJECTION.enum_items((options.PROJECTION_FROM_FILE,))] == \
        ["FILE", "PERSPECTIVE", "PARALLEL"]
    # the evaluation's bar colours: the registered ones, and one for a method that names none
    assert options.METHOD.color("meshik") == "#1f77b4"
    assert options.METHOD.color("toy").startswith("#")
    assert options.METHOD.color("never-registered", 3).startswith("#")
    table = options.markdown_table(options.METHOD)
    assert "| `toy` | Toy | The mean face, shifted |" in table


def test_limits_are_one_set_for_everyone():
    lo, hi = options.TEXTURE_SIZE.limits
    assert (lo, hi, options.TEXTURE_SIZE.default) == (16, 4096, 1024)
    from facesketch.core import texture

    assert texture.MAX_SIZE == hi and texture.DEFAULT_SIZE == options.TEXTURE_SIZE.default
    for bad in (lo - 1, hi + 1, 512.0, True):
        with pytest.raises(ValueError, match="texture size must be an integer 16..4096"):
            pipeline.Request(lfm.read(EXAMPLE), texture_size=bad).validate()
    kw = options.TEXTURE_SIZE.cli()
    assert kw["default"] == 1024 and "16..4096" in kw["help"]
    assert options.SKIN_TONE.limits == (0, options.SKIN_TONES - 1)
    with pytest.raises(ValueError, match="skin tone must be an integer 0..9, got 10"):
        reconstruct.Settings(skin_tone=10).validate()


def test_native_limits_are_read_from_the_core(native):
    from facesketch.core import detect

    lim = options.native_limits()
    assert lim["detect_image_side"] == (native.MIN_DETECT_IMAGE_SIDE, native.MAX_DETECT_IMAGE_SIDE)
    assert (detect.MIN_SIDE, detect.MAX_SIDE) == lim["detect_image_side"]


def test_the_architecture_doc_table_is_the_registry():
    doc = (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")
    assert options.markdown_table(options.METHOD) in doc


def test_cli_defaults_are_the_registry_defaults(tmp_path):
    args = cli.build_parser().parse_args(["reconstruct", str(EXAMPLE), "--out", str(tmp_path)])
    for name in ("gender", "ethnicity", "method", "texture_size", "output", "iris", "eyebrows",
                 "skin_tone"):
        assert getattr(args, name) == options.OPTIONS[name.replace("_", "-")].default, name
    # the cartoon options are None when not given (not guessed from their defaults)
    assert args.cartoon_mode is None and args.cartoon_color is None
    assert json.dumps(options.OPTIONS["method"].words) == '["meshik", "rbf", "linear", "mean", "auto"]'
