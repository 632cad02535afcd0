"""The committed example (data/example): the landmark file and the sketch it points to."""

from pathlib import Path

from facesketch.core import images  # noqa: E402
import numpy as np
import pytest

from facesketch.core import landmark_file

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "data" / "example"


@pytest.fixture(scope="module")
def lf():
    return landmark_file.read(EXAMPLE / "sketch_landmarks.json")


def test_landmark_file_parses(lf):
    assert lf.points.shape == (83, 2)
    assert lf.placed == 83
    assert lf.camera_in_file
    assert lf.projection == "perspective"
    assert lf.focal_length_px == pytest.approx(0.7 * 1024 * 650 / 200)
    assert tuple(lf.principal_point) == (512.0, 512.0)
    assert (lf.width, lf.height) == (1024, 1024)


def test_points_inside_image(lf):
    assert np.isfinite(lf.points).all()
    assert (lf.points[:, 0] > 0).all() and (lf.points[:, 0] < lf.width).all()
    assert (lf.points[:, 1] > 0).all() and (lf.points[:, 1] < lf.height).all()


def test_sketch_image(lf, native):
    path = lf.resolved_image_path()
    assert path is not None and path.name == "sketch.png"
    assert path.is_file()
    assert path.stat().st_size < 150_000
    img = np.asarray(images.read_image(str(path)))
    assert img.shape[:2] == (1024, 1024)
    grey = img[..., :3].mean(axis=-1) if img.ndim == 3 and img.shape[2] >= 3 else \
        img.reshape(1024, 1024, -1)[..., 0]
    # a line drawing: mostly pure white paper, some black ink
    assert (grey > 0.99).mean() > 0.9
    assert (grey < 0.5).sum() > 2000
