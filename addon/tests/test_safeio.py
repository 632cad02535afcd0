"""safeio.check_input_file: the one existence-and-size check of the files the runtime reads
(mesh, landmark and material files), and the readers that go through it."""

import pytest

from facesketch.core import safeio


def test_check_input_file_accepts_a_small_file(tmp_path):
    f = tmp_path / "a.json"
    f.write_bytes(b"x" * 10)
    assert safeio.check_input_file(str(f), "landmark file", 10) == f


@pytest.mark.parametrize("case, message", [
    ("missing", "no such landmark file"),
    ("directory", "is a directory, not a landmark file"),
    ("large", "11 bytes is too large for a landmark file (at most 10)"),
])
def test_check_input_file_refuses_naming_the_path(tmp_path, case, message):
    f = tmp_path / "in.json"
    if case == "directory":
        f.mkdir()
    elif case == "large":
        f.write_bytes(b"x" * 11)
    with pytest.raises(ValueError) as exc:
        safeio.check_input_file(f, "landmark file", 10)
    assert str(exc.value) == f"{f}: {message}"


def test_check_input_file_article(tmp_path):
    with pytest.raises(ValueError, match=r"is a directory, not an image file$"):
        safeio.check_input_file(tmp_path, "image file", 10)
    with pytest.raises(ValueError, match=r"too large for an OBJ file \(at most 1\)$"):
        (tmp_path / "a.obj").write_text("v 0 0 0\n")
        safeio.check_input_file(tmp_path / "a.obj", "OBJ file", 1)


@pytest.mark.parametrize("reader, what", [
    ("landmark_file", "landmark file"),
    ("meshfile", "mesh file"),
])
def test_readers_refuse_through_the_check(tmp_path, monkeypatch, reader, what):
    import importlib

    mod = importlib.import_module(f"facesketch.core.{reader}")
    read = mod.read if reader == "landmark_file" else mod.load_mesh
    f = tmp_path / "in.obj"
    with pytest.raises(ValueError, match=f"no such {what}"):
        read(f)
    f.mkdir()
    with pytest.raises(ValueError, match=f"is a directory, not a {what}"):
        read(f)
    f.rmdir()
    f.write_bytes(b"v 0 0 0\n" * 4)
    monkeypatch.setattr(mod, "MAX_FILE_BYTES", 16)
    with pytest.raises(ValueError, match=f"32 bytes is too large for a {what}"):
        read(f)


def test_material_file_size_is_checked(tmp_path, monkeypatch):
    from facesketch.core import cartoon

    (tmp_path / "face.obj").write_text("mtllib face.mtl\nv 0 0 0\n")
    (tmp_path / "face.mtl").write_text("newmtl m\nmap_Kd tex.png\n")
    monkeypatch.setattr(cartoon, "MAX_MTL_BYTES", 8)
    with pytest.raises(ValueError, match=r"face\.mtl: \d+ bytes is too large for a material file"):
        cartoon.texture_beside(tmp_path / "face.obj")
