"""addon/extension/blender_versions.py: the one table of Blender-version differences, bpy-free
(loaded by path here, as tools/blender/fs_scene.py loads it inside Debian's Blender)."""

import importlib.util

import pytest

from conftest import REPO

PATH = REPO / "addon" / "extension" / "blender_versions.py"


def _module():
    spec = importlib.util.spec_from_file_location("blender_versions_under_test", PATH)
    m = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m)
    return m


class _Node:
    def __init__(self, *inputs):
        self.name = "Principled BSDF"
        self.inputs = {n: f"socket {n}" for n in inputs}


def test_bsdf_input_finds_the_4x_and_the_3x_names():
    bv = _module()
    assert bv.bsdf_input(_Node("Specular IOR Level"), "Specular") == "socket Specular IOR Level"
    assert bv.bsdf_input(_Node("Specular"), "Specular") == "socket Specular"          # 3.x
    assert bv.bsdf_input(_Node("Clearcoat Roughness"), "Coat Roughness") \
        == "socket Clearcoat Roughness"
    assert bv.bsdf_input(_Node("Base Color"), "Base Color") == "socket Base Color"    # unrenamed
    with pytest.raises(KeyError, match="no input 'Sheen'"):
        bv.bsdf_input(_Node("Base Color"), "Sheen")


def test_one_table_for_the_extension_and_the_blender_scripts():
    """Neither blender_data.py nor tools/blender/fs_scene.py keeps a copy of the table."""
    for p in (REPO / "addon" / "extension" / "blender_data.py",
              REPO / "tools" / "blender" / "fs_scene.py"):
        text = p.read_text()
        assert "BSDF_INPUT_NAMES = {" not in text and "def bsdf_input" not in text, p
        assert "blender_versions" in text, p
    assert "import bpy\n" not in PATH.read_text().split('"""', 2)[2].split("def ")[0]
