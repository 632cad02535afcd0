"""The Blender extension zip that package-addon built (build/facesketch-extension.zip): what an
artist's machine gets. Self-contained (bundle, wheels), no path of this machine, lean modules."""

import io
import json
import os
import re
import subprocess
import zipfile
from pathlib import Path

import pytest

from conftest import REPO, _require

BUILD = Path(os.environ.get("FACESKETCH_BUILD_DIR", REPO / "build"))
ZIP = BUILD / "facesketch-extension.zip"
ALLOWED_LIBS = ("libstdc++.so.6", "libm.so.6", "libgcc_s.so.1", "libc.so.6", "ld-linux-x86-64.so.2")


@pytest.fixture(scope="module")
def ext():
    if not ZIP.is_file():
        _require(f"{ZIP} not built (tools/facesketch package-addon --out {ZIP})")
    return zipfile.ZipFile(ZIP)


def test_size_and_layout(ext):
    assert ZIP.stat().st_size <= 100 * 2**20
    names = set(ext.namelist())
    for n in ("blender_manifest.toml", "__init__.py", "operators.py", "panels.py", "fallback.py",
              "preferences.py", "properties.py", "handlers.py", "LICENSE", "model/bundle.json",
              "model/model.fsm", "model/CREDITS.md", "model/mean_texture.png",
              "model/landmarks83.json", "model/template.json"):
        assert n in names, n
    doc = json.loads(ext.read("model/bundle.json"))
    for f, size in doc["files"].items():
        assert ext.getinfo(f"model/{f}").file_size == size, f
    assert len(doc["subjects"]) >= 10


def test_only_runtime_and_glue_ship(ext):
    """The extension holds the glue and the runtime wheels; model building and evaluation
    (facesketch.building, facesketch.evaluation) stay out (issue 11)."""
    glue = {n for n in ext.namelist() if n.endswith(".py")}
    assert {"operators.py", "scene.py", "faces.py", "blender_data.py", "export.py"} <= glue
    for w in [n for n in ext.namelist() if n.endswith(".whl")]:
        mods = {n for n in zipfile.ZipFile(io.BytesIO(ext.read(w))).namelist() if n.endswith(".py")}
        assert {"facesketch/core/pipeline.py", "facesketch/core/options.py",
                "facesketch/api.py"} <= mods, w
        extra = [n for n in mods if n.startswith(("facesketch/building/", "facesketch/evaluation/"))]
        assert not extra, (w, extra[:5])


def test_manifest_lists_one_manylinux_wheel_per_abi(ext):
    manifest = ext.read("blender_manifest.toml").decode()
    assert 'id = "facesketch"' in manifest and 'blender_version_min = "4.2.0"' in manifest
    listed = re.findall(r'"\./(wheels/[^"]+\.whl)"', manifest)
    assert listed and set(listed) == {n for n in ext.namelist() if n.endswith(".whl")}
    abis = [re.match(r"wheels/facesketch-[^-]+-(cp3\d+)-\1-manylinux_2_\d+_x86_64\.whl", w) for w in listed]
    assert all(abis), listed
    built = (BUILD / "python" / "core_modules.txt").read_text().split()
    assert sorted(m.group(1) for m in abis) == sorted(line.split("=")[0] for line in built)
    for line in manifest.splitlines():  # Blender's limit on permission reasons
        if line.startswith("files ="):
            assert len(line.split("=", 1)[1].strip().strip('"')) <= 64


def test_no_path_of_the_build_machine(ext, tmp_path):
    needles = [str(REPO.resolve()).encode(), str(Path.home()).encode() + b"/",
               str(BUILD.resolve()).encode()]

    def scan(zf, where):
        for info in zf.infolist():
            data = zf.read(info.filename)
            if info.filename.endswith(".whl"):
                scan(zipfile.ZipFile(io.BytesIO(data)), f"{where}/{info.filename}")
                continue
            for n in needles:
                assert n not in data, f"{where}/{info.filename} holds {n.decode()}"

    scan(ext, ZIP.name)


def test_shipped_modules_need_only_system_libraries(ext, tmp_path):
    for w in [n for n in ext.namelist() if n.endswith(".whl")]:
        whl = zipfile.ZipFile(io.BytesIO(ext.read(w)))
        sos = [n for n in whl.namelist() if n.endswith(".so") or ".so." in n]
        assert sos and all(n.startswith("facesketch/_core.") for n in sos), sos
        for n in sos:
            p = tmp_path / Path(n).name
            p.write_bytes(whl.read(n))
            out = subprocess.run(["readelf", "-d", str(p)], capture_output=True, text=True,
                                 check=True).stdout
            needed = re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", out)
            assert needed and all(lib in ALLOWED_LIBS for lib in needed), (w, needed)
            assert "RPATH" not in out and "RUNPATH" not in out
