"""The whole-image start of the landmark detector (issue 15, item 2): template_start places the
mean face where its contours best match the picture's ink, independent of the ink box, and
detect falls back on it when the ink-box search stays doubtful."""

import json

import numpy as np

from conftest import REPO

EXAMPLE = REPO / "data" / "example"


def _example():
    from facesketch.core import images

    img = images.read_image(str(EXAMPLE / "sketch.png"))[..., 0].astype(float)
    truth = np.array(json.loads((EXAMPLE / "sketch_landmarks.json").read_text())["points"])
    return img, truth


def _error(points, truth) -> float:
    from facesketch.core.detect import interocular

    return float(np.linalg.norm(np.asarray(points) - truth, axis=1).mean() / interocular(truth))


def _scanned(img, truth, seed=5):
    """The sketch as faint pencil inside a larger sheet whose paper darkens towards one corner,
    with scan noise: the noise and the dark corner make the ink box far larger than the face."""
    size, off = 1600, np.array([420, 300])
    sheet = np.ones((size, size))
    sheet[off[1]:off[1] + img.shape[0], off[0]:off[0] + img.shape[1]] = 1 - 0.5 * (1 - img)
    yy, xx = np.mgrid[0:size, 0:size] / size
    paper = 0.92 - 0.25 * np.clip(1.2 - xx - yy, 0, 1) ** 2
    pic = paper * sheet + np.random.default_rng(seed).normal(0, 0.03, sheet.shape)
    return np.clip(pic, 0, 1).astype(np.float32), truth + off


def _with_hair(img, truth, seed=3):
    """Dark strands falling over the forehead from above the drawing's top."""
    rng = np.random.default_rng(seed)
    out = img.copy()
    d = np.linalg.norm(truth[0:8].mean(0) - truth[8:16].mean(0))
    top = truth[16:36, 1].min()
    for _ in range(25):
        x0 = rng.uniform(truth[:, 0].min(), truth[:, 0].max())
        for t in np.linspace(0, 1, 400):
            x = int(x0 + 0.3 * d * t * np.sin(3 * t + x0))
            y = int(top - 1.3 * d + 1.1 * d * t)
            out[max(0, y):y + 1, max(0, x - 1):x + 2] = 0.0
    return out


def test_template_start_places_the_face_from_the_whole_picture(detector):
    from facesketch.core import detect

    img, truth = _example()
    model = detector.native.model
    assert _error(detect.template_start(model, img), truth) < 0.15
    # hair over the forehead moves the ink box's top, not the template's placement
    assert _error(detect.template_start(model, _with_hair(img, truth)), truth) < 0.15
    pic, moved = _scanned(img, truth)
    assert _error(detect.template_start(model, pic), moved) < 0.15
    assert detect.template_start(model, np.ones((300, 300), np.float32)) is None  # no contrast


def test_a_noisy_toned_scan_is_found_from_the_whole_image_start(detector, monkeypatch):
    from facesketch.core import detect

    img, truth = _example()
    pic, moved = _scanned(img, truth)
    doc = detector.detect_pixels(pic, "scan.png")
    d = doc["detection"]
    assert d["initialisation"] == "whole-image template", d
    assert _error(doc["points"], moved) < 0.06
    assert not d["low_confidence"]
    # without the template start the ink box (noise, the dark corner) decides: a failure,
    # flagged
    monkeypatch.setattr(detect, "template_start", lambda *a, **k: None)
    doc = detector.detect_pixels(pic, "scan.png")
    assert _error(doc["points"], moved) > 0.10 and doc["detection"]["low_confidence"]


def test_a_confident_first_result_never_runs_the_template(detector, monkeypatch):
    from facesketch.core import detect

    def refuse(*a, **k):
        raise AssertionError("template_start ran for a confident result")

    monkeypatch.setattr(detect, "template_start", refuse)
    img, truth = _example()
    doc = detector.detect_pixels(img.astype(np.float32), "sketch.png")
    assert doc["detection"]["initialisation"] == "ink"
    assert _error(doc["points"], truth) < 0.05
