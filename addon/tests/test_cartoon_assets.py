"""The bundled CS-faces in data/cartoon (made by tools/make_cartoon_faces.py)."""

from facesketch.core import images  # noqa: E402
import colorsys
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from facesketch.core import obj

REPO = Path(__file__).resolve().parent.parent.parent
CARTOON = REPO / "data" / "cartoon"
NAMES = ("toon", "goblin", "anime", "chibi", "caricature", "elf")
FILES = ("face.obj", "face.mtl", "texture.png")


@pytest.fixture(scope="module")
def template(data_dir):
    from facesketch.building import template as T

    return T.build_template(data_dir)


def _read(name):
    return obj.read_obj(CARTOON / name / "face.obj")


def _normals(V, F):
    return np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])


@pytest.mark.parametrize("name", NAMES)
def test_files_exist_and_vertex_count(name):
    for f in FILES:
        assert (CARTOON / name / f).is_file(), f"{name}/{f} missing"
    assert (CARTOON / "LICENSE").is_file() and (CARTOON / "README.md").is_file()
    assert "map_Kd texture.png" in (CARTOON / name / "face.mtl").read_text()
    v, f, uv = _read(name)
    assert v.shape == (2041, 3)
    assert uv is not None and uv.shape == (2041, 2)
    assert np.isfinite(v).all()
    assert (CARTOON / name / "face.obj").stat().st_size < 400_000
    assert (CARTOON / name / "texture.png").stat().st_size < 300_000


@pytest.mark.parametrize("name", NAMES)
def test_topology_uv_orientation_symmetry_size(name, template):
    v, f, uv = _read(name)
    np.testing.assert_array_equal(f, template.triangles)
    np.testing.assert_allclose(uv, template.uv, atol=1e-5)
    n0 = _normals(template.vertices, f)
    n1 = _normals(v, f)
    assert ((n0 * n1).sum(axis=1) > 0).all(), "flipped triangles"
    area = np.linalg.norm(n1, axis=1) / np.linalg.norm(n0, axis=1)
    assert area.min() > 0.05
    mirrored = v[template.mirror] * np.array([-1.0, 1.0, 1.0])
    assert np.abs(mirrored - v).max() < 1e-3
    ext0 = np.linalg.norm(np.ptp(template.vertices, axis=0))
    ext1 = np.linalg.norm(np.ptp(v, axis=0))
    assert 0.8 < ext1 / ext0 < 1.2
    # A stylised shape, not the template itself.
    assert np.abs(v - template.vertices).max() > 5.0


@pytest.mark.parametrize("name", NAMES)
def test_textures(name, native):
    img = np.asarray(images.read_image(str(CARTOON / name / "texture.png")))
    assert img.shape[:2] == (512, 512) and img.shape[2] >= 3
    mean = img[..., :3].reshape(-1, 3).mean(axis=0)
    hue, sat, _ = colorsys.rgb_to_hsv(*mean)
    # Skin tones sit at hues ~0-50 degrees (reddish-orange); the CS-faces must be far from them.
    assert 75.0 <= hue * 360.0 <= 320.0, f"mean colour {mean} looks like skin"
    assert sat > 0.1
    # The features are painted (not a flat fill) and nothing is black at the chart border.
    assert img[..., :3].std(axis=(0, 1)).max() > 0.02
    border = np.concatenate([img[0], img[-1], img[:, 0], img[:, -1]])[:, :3]
    assert border.mean(axis=1).min() > 0.15


def test_textures_differ(native):
    a = np.asarray(images.read_image(str(CARTOON / "toon" / "texture.png")))
    b = np.asarray(images.read_image(str(CARTOON / "goblin" / "texture.png")))
    assert np.abs(a - b).mean() > 0.1


def test_regenerate_identical(tmp_path, data_dir, native):
    path = REPO / "tools" / "make_cartoon_faces.py"
    spec = importlib.util.spec_from_file_location("make_cartoon_faces", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("make_cartoon_faces", mod)
    spec.loader.exec_module(mod)
    assert mod.main(["--out", str(tmp_path), "--no-preview", "--quiet",
                     "--data", str(data_dir)]) == 0
    for name in NAMES:
        for f in FILES:
            assert (tmp_path / name / f).read_bytes() == (CARTOON / name / f).read_bytes(), \
                f"{name}/{f} differs when regenerated"


def test_every_style_is_distinct(native):
    # The style library (issue 17): no two bundled CS-faces share a look or a shape.
    import itertools

    tex = {n: np.asarray(images.read_image(str(CARTOON / n / "texture.png")))[..., :3]
           for n in NAMES}
    shape = {n: _read(n)[0] for n in NAMES}
    for a, b in itertools.combinations(NAMES, 2):
        assert np.abs(tex[a] - tex[b]).mean() > 0.05, f"{a} and {b} textures look alike"
        assert np.linalg.norm(shape[a] - shape[b], axis=1).max() > 8.0, f"{a} and {b} shapes"
