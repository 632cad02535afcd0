"""Landmark detection (ASM): accuracy on committed held-out sketches, the ``detect`` command
line (INTERFACE.md), bad input, initial points, and the detector's place in the model file."""

from facesketch.core import images  # noqa: E402
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO

TOOL = REPO / "tools" / "facesketch"
EXAMPLE = REPO / "data" / "example"
FIXTURES = EXAMPLE / "heldout_sketches"


def run(*args, timeout=120):
    return subprocess.run([str(TOOL), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=str(REPO))


def truth_of(landmarks: Path) -> np.ndarray:
    return np.array(json.loads(landmarks.read_text())["points"], float)


def error_iod(found, truth) -> float:
    from facesketch.core.detect import interocular

    return float(np.linalg.norm(np.asarray(found) - truth, axis=1).mean() / interocular(truth))


def fixture_pairs():
    pairs = sorted(FIXTURES.glob("*.png"))
    assert len(pairs) >= 3, f"expected committed held-out sketches in {FIXTURES}"
    return [(p, p.with_suffix(".json")) for p in pairs]


# ---------------------------------------------------------------- accuracy
def test_example_sketch_is_found_within_5_percent_of_the_inter_ocular_distance(detector):
    doc = detector.detect(EXAMPLE / "sketch.png")
    e = error_iod(doc["points"], truth_of(EXAMPLE / "sketch_landmarks.json"))
    assert e < 0.05, f"{100 * e:.2f}% of the inter-ocular distance"
    d = doc["detection"]
    assert d["method"] == "asm" and d["initialisation"] == "ink"
    assert d["confidence"] >= 0.75 and d["low_confidence"] is False
    assert len(d["iterations"]) == 3


def test_committed_heldout_sketches_in_unseen_styles(detector):
    errors = []
    for png, lm in fixture_pairs():
        doc = detector.detect(png)
        errors.append(error_iod(doc["points"], truth_of(lm)))
        assert errors[-1] < 0.10, f"{png.name}: failure ({100 * errors[-1]:.1f}%)"
        assert doc["image"]["width"] == json.loads(lm.read_text())["image"]["width"]
    assert np.mean(errors) < 0.05, errors


def test_initial_points_start_the_search(detector):
    truth = truth_of(EXAMPLE / "sketch_landmarks.json")
    init = truth + np.array([25.0, -18.0])        # a rough placement
    observed = np.ones(83, bool)
    observed[:20] = False                          # some not placed at all
    init[:20] = np.nan
    doc = detector.detect(EXAMPLE / "sketch.png", init, observed)
    assert doc["detection"]["initialisation"] == "points"
    assert error_iod(doc["points"], truth) < 0.05
    with pytest.raises(ValueError):                # fewer than 3 placed points
        detector.detect(EXAMPLE / "sketch.png", init, np.zeros(83, bool))


def test_detected_points_respect_the_shape_model(detector, native):
    """Detected points are a plausible shape: fitting the shape model to them moves nothing."""
    doc = detector.detect(EXAMPLE / "sketch.png")
    p = np.asarray(doc["points"], float)
    refit = np.asarray(detector.native.fit_shape(p))
    assert np.abs(refit - p).max() < 0.5


# ---------------------------------------------------------------- command line
def test_cli_detect_writes_a_landmark_file_that_reconstructs(tmp_path, detector):
    from facesketch.core import landmark_file

    out = tmp_path / "found" / "lm.json"
    r = run("detect", EXAMPLE / "sketch.png", "--out", out)
    assert r.returncode == 0, r.stderr
    assert "confidence" in r.stdout
    lf = landmark_file.read(out)
    assert lf.placed == 83 and (lf.width, lf.height) == (1024, 1024)
    assert lf.resolved_image_path().resolve() == (EXAMPLE / "sketch.png").resolve()
    assert not lf.camera_in_file                   # the README's default camera applies
    doc = json.loads(out.read_text())
    assert doc["format"] == "facesketch.landmarks" and doc["version"] == 1
    assert set(doc["detection"]) >= {"confidence", "low_confidence", "timings_ms"}
    r = run("reconstruct", out, "--out", tmp_path / "face", "--no-texture")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "face" / "face.obj").is_file()


def test_cli_detect_with_initial_file(tmp_path, detector):
    doc = json.loads((EXAMPLE / "sketch_landmarks.json").read_text())
    doc["points"] = [[x + 12, y + 9] for x, y in doc["points"]]
    doc["image"]["path"] = str(EXAMPLE / "sketch.png")
    init = tmp_path / "init.json"
    init.write_text(json.dumps(doc))
    out = tmp_path / "lm.json"
    r = run("detect", EXAMPLE / "sketch.png", "--out", out, "--initial", init)
    assert r.returncode == 0, r.stderr
    found = json.loads(out.read_text())
    assert found["detection"]["initialisation"] == "points"
    assert error_iod(found["points"], truth_of(EXAMPLE / "sketch_landmarks.json")) < 0.05


def _write(native, path: Path, img: np.ndarray) -> Path:
    images.write_image(np.ascontiguousarray(img, np.float32), str(path))
    return path


@pytest.mark.parametrize("case, words", [
    ("text", ["not a PNG, JPEG, TIFF or WebP image"]),
    ("missing", ["no such"]),
    ("blank", ["blank"]),
    ("black", ["not a line drawing"]),
    ("tiny", ["40x40", "64"]),
    ("huge", ["8200x80", "8192"]),
])
def test_cli_detect_refuses_bad_input_with_one_line_and_status_2(tmp_path, native, detector,
                                                                 case, words):
    if case == "text":
        src = tmp_path / "notes.png"
        src.write_text("this is not a picture\n")
    elif case == "missing":
        src = tmp_path / "nope.png"
    elif case == "blank":
        src = _write(native, tmp_path / "blank.png", np.ones((300, 300, 1)))
    elif case == "black":
        src = _write(native, tmp_path / "black.png", np.zeros((300, 300, 3)))
    elif case == "tiny":
        src = _write(native, tmp_path / "tiny.png", np.full((40, 40, 1), 0.5))
    else:
        src = _write(native, tmp_path / "huge.png", np.ones((80, 8200, 1)))
    out = tmp_path / "lm.json"
    r = run("detect", src, "--out", out)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert src.name in lines[0], lines[0]
    for w in words:
        assert w in lines[0], lines[0]
    assert not out.exists() and not list(tmp_path.glob(".tmp-*"))


def test_cli_detect_flags_ink_that_is_not_a_face(tmp_path, native, detector):
    rng = np.random.default_rng(3)
    img = np.ones((512, 512, 1))
    for _ in range(20):  # random straight scribbles, 3 px wide
        (x0, y0), (x1, y1) = rng.uniform(20, 490, (2, 2))
        t = np.linspace(0, 1, 800)
        xs, ys = (x0 + t * (x1 - x0)).astype(int), (y0 + t * (y1 - y0)).astype(int)
        for d in (-1, 0, 1):
            img[np.clip(ys + d, 0, 511), xs, 0] = 0.0
    src = _write(native, tmp_path / "scribbles.png", img)
    out = tmp_path / "lm.json"
    r = run("detect", src, "--out", out)
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    assert doc["detection"]["low_confidence"] is True, doc["detection"]
    assert "LOW CONFIDENCE" in r.stdout


def test_cli_detect_never_replaces_devices_or_links(tmp_path, detector):
    r = run("detect", EXAMPLE / "sketch.png", "--out", "/dev/null")
    assert r.returncode == 0, r.stderr
    assert Path("/dev/null").is_char_device()
    target = tmp_path / "target.json"
    target.write_text("{}")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    r = run("detect", EXAMPLE / "sketch.png", "--out", link)
    assert r.returncode == 0, r.stderr
    assert link.is_symlink() and json.loads(target.read_text())["format"] == "facesketch.landmarks"


def test_cli_detect_initial_file_must_match_the_sketch_size(tmp_path, detector):
    doc = json.loads((EXAMPLE / "sketch_landmarks.json").read_text())
    doc["image"] = {"width": 512, "height": 512}
    doc["points"] = [[x / 2, y / 2] for x, y in doc["points"]]
    init = tmp_path / "init512.json"
    init.write_text(json.dumps(doc))
    r = run("detect", EXAMPLE / "sketch.png", "--out", tmp_path / "lm.json", "--initial", init)
    assert r.returncode == 2 and "512x512" in r.stderr and "1024x1024" in r.stderr, r.stderr
    assert not (tmp_path / "lm.json").exists()


def test_a_drawn_neck_is_retried_from_a_face_shaped_box(tmp_path, native, detector):
    """Two neck lines from the jaw to the bottom edge make the ink box far taller than a face;
    the detector retries from face-shaped boxes inside it."""
    img = images.read_image(str(EXAMPLE / "sketch.png")).copy()
    for x0, x1 in ((360, 380), (660, 640)):
        for y in range(700, 1024):
            x = int(x0 + (x1 - x0) * (y - 700) / 324)
            img[y, x - 1:x + 2] = 0.0
    doc = detector.detect(_write(native, tmp_path / "neck.png", img))
    assert error_iod(doc["points"], truth_of(EXAMPLE / "sketch_landmarks.json")) < 0.05
    assert not doc["detection"]["low_confidence"]


def test_grey_paper_and_pencil_lines_are_read_like_ink(tmp_path, native, detector):
    img = images.read_image(str(EXAMPLE / "sketch.png"))
    grey = 0.55 + 0.2 * img  # lines at 55 %, paper at 75 % luminance
    src = _write(native, tmp_path / "pencil.png", grey)
    doc = detector.detect(src)
    assert error_iod(doc["points"], truth_of(EXAMPLE / "sketch_landmarks.json")) < 0.05
    assert not doc["detection"]["low_confidence"]


def test_cli_detect_out_must_be_a_file(tmp_path, detector):
    r = run("detect", EXAMPLE / "sketch.png", "--out", tmp_path)
    assert r.returncode == 2 and "is a directory" in r.stderr


# ---------------------------------------------------------------- the model file
def test_info_reports_the_detector(model_dir, detector):
    r = run("info", "--json", "--model", model_dir)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)["detector"]
    assert d["trained"] is True and d["training_images"] >= 100 and d["shape_modes"] >= 5


def test_detector_survives_a_save_and_load(tmp_path, native, model, detector):
    f = tmp_path / "model.fsm"
    model.save(str(f))
    back = native.load_statistical_model(str(f))
    assert back.has_detector
    img = images.read_image(EXAMPLE / "sketch.png")
    a = np.asarray(native.LandmarkDetector(back.detector).detect(img).points)
    b = np.asarray(detector.native.detect(img).points)
    assert np.array_equal(a, b)


def test_a_model_without_detector_is_refused_clearly(native, model_dir):
    from facesketch.core import detect

    m = native.load_statistical_model(str(model_dir / "model.fsm"))  # a private copy
    m.detector = native.ActiveShapeModel()
    assert not m.has_detector
    with pytest.raises(detect.DetectorMissing, match="no landmark detector"):
        detect.Detector(statistical_model=m)
