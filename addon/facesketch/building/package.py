"""Wheels of the runtime library and the Blender extension zip (bpy-free).

``tools/facesketch package-wheels --out DIR`` writes one wheel per built Python ABI
(``build/python/core_modules.txt``, one ``cpXY=/path/_core...so`` line each): the ``facesketch``
package (pure Python), its compiled ``_core`` and the project's small data files, repaired and
tagged by auditwheel as manylinux (it fails if anything outside the manylinux system libraries
would be needed).

``tools/facesketch package-addon --out FILE.zip`` builds the Blender extension (4.2+): the glue
package ``addon/extension`` at the zip's root, ``blender_manifest.toml`` listing the wheels,
``wheels/`` and the runtime model bundle in ``model/`` with its credits. The zip is made and
checked by Blender's own extension tool (``blender --command extension build`` / ``validate``,
or the same script, ``blender_ext.py``, from a bpy wheel), so Blender accepts what it accepts.
"""

from __future__ import annotations

import base64
import csv
import glob
import hashlib
import io
import os
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from ..core.paths import PACKAGE_DIR, REPO_DIR

EXTENSION_SRC = REPO_DIR / "addon" / "extension"
#: The project's own data files the runtime reads (copied into the wheel's facesketch/data).
DATA_FILES = ("landmarks83.json", "template.json")
DATA_DIRS = ("cartoon", "example")
#: Test fixtures under DATA_DIRS that the runtime never reads.
DATA_EXCLUDE = ("example/heldout_sketches",)
#: The extension may not be larger than this (the extension issue's limit).
MAX_ZIP_BYTES = 100 * 1024 * 1024

MANIFEST = """schema_version = "1.0.0"
id = "facesketch"
version = "{version}"
name = "FaceSketch"
tagline = "A textured 3D face from landmarks on a 2D face sketch"
maintainer = "FaceSketch developers"
type = "add-on"
blender_version_min = "4.2.0"
license = ["SPDX:GPL-3.0-or-later"]
copyright = ["2026 FaceSketch developers"]
platforms = ["linux-x64"]
tags = ["Mesh", "Modeling"]
wheels = [
{wheels}
]

[permissions]
files = "Reads sketches, landmark files and CS-faces; writes exports"

[build]
paths_exclude_pattern = ["__pycache__/", "*.pyc"]
"""


class PackageError(RuntimeError):
    """Packaging failed (a tool missing or refusing the result); the message says why."""


def version() -> str:
    text = (PACKAGE_DIR / "__init__.py").read_text()
    m = re.search(r'^__version__ = "([^"]+)"', text, re.M)
    if not m:
        raise PackageError(f"{PACKAGE_DIR / '__init__.py'}: no __version__")
    return m.group(1)


# ------------------------------------------------------------------------------ wheels
def core_modules(build_dir: os.PathLike | str | None = None) -> dict[str, Path]:
    """``{"cp311": path, ...}``: the compiled _core modules CMake built."""
    build_dir = Path(build_dir) if build_dir else REPO_DIR / "build"
    listing = build_dir / "python" / "core_modules.txt"
    if not listing.is_file():
        raise PackageError(f"{listing}: not found; build first (./setup.sh)")
    mods = {}
    for line in listing.read_text().split():
        tag, _, path = line.partition("=")
        if not Path(path).name.startswith("_core."):
            raise PackageError(f"{listing}: {path} is not a _core module")
        if tag in mods:
            raise PackageError(f"{listing}: two modules for {tag}")
        if not Path(path).is_file():
            raise PackageError(f"{path}: listed in {listing} but not built")
        mods[tag] = Path(path)
    if not mods:
        raise PackageError(f"{listing}: lists no module")
    return mods


#: Subpackages of facesketch that are not the runtime (model building, evaluation and bench):
#: the wheels, and so the extension, leave them out.
NOT_SHIPPED = ("building", "evaluation")


def _package_entries() -> list[tuple[str, Path]]:
    """(archive name, source) of the facesketch runtime: Python files (not NOT_SHIPPED) and
    project data."""
    entries = []
    for p in sorted(PACKAGE_DIR.rglob("*.py")):
        rel = p.relative_to(PACKAGE_DIR)
        if "__pycache__" not in p.parts and rel.parts[0] not in NOT_SHIPPED:
            entries.append((f"facesketch/{p.relative_to(PACKAGE_DIR).as_posix()}", p))
    data = REPO_DIR / "data"
    for name in DATA_FILES:
        if not (data / name).is_file():
            raise PackageError(f"{data / name}: project data file missing")
        entries.append((f"facesketch/data/{name}", data / name))
    for d in DATA_DIRS:
        for p in sorted((data / d).rglob("*")):
            rel = p.relative_to(data).as_posix()
            if p.is_file() and "__pycache__" not in p.parts and \
                    not any(rel.startswith(x + "/") for x in DATA_EXCLUDE):
                entries.append((f"facesketch/data/{rel}", p))
    return entries


def _record_line(name: str, payload: bytes) -> list[str]:
    digest = base64.urlsafe_b64encode(hashlib.sha256(payload).digest()).rstrip(b"=").decode()
    return [name, f"sha256={digest}", str(len(payload))]


def _write_plain_wheel(tag: str, so: Path, out_dir: Path) -> Path:
    """A PEP 427 wheel tagged ``linux_x86_64`` (auditwheel retags it)."""
    ver = version()
    name = f"facesketch-{ver}-{tag}-{tag}-linux_x86_64.whl"
    distinfo = f"facesketch-{ver}.dist-info"
    files: list[tuple[str, bytes]] = [(a, p.read_bytes()) for a, p in _package_entries()]
    files.append((f"facesketch/{so.name}", so.read_bytes()))
    files.append((f"{distinfo}/METADATA", (
        "Metadata-Version: 2.1\nName: facesketch\nVersion: " + ver + "\n"
        "Summary: A textured 3D face from a single 2D face sketch (runtime library)\n"
        "License: GPL-3.0-or-later\nRequires-Python: ==" + f"{tag[2]}.{tag[3:]}.*" + "\n"
        "Requires-Dist: numpy>=1.24\n").encode()))
    files.append((f"{distinfo}/WHEEL", (
        "Wheel-Version: 1.0\nGenerator: facesketch package\nRoot-Is-Purelib: false\n"
        f"Tag: {tag}-{tag}-linux_x86_64\n").encode()))
    rows = [_record_line(a, b) for a, b in files]
    rows.append([f"{distinfo}/RECORD", "", ""])
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    files.append((f"{distinfo}/RECORD", buf.getvalue().encode()))
    out = out_dir / name
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for arc, payload in files:
            info = zipfile.ZipInfo(arc, date_time=(2026, 1, 1, 0, 0, 0))
            info.external_attr = (0o755 if arc.endswith(".so") else 0o644) << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, payload)
    return out


def _auditwheel() -> list[str]:
    exe = Path(sys.executable).with_name("auditwheel")
    if exe.is_file():
        return [str(exe)]
    found = shutil.which("auditwheel")
    if not found:
        raise PackageError("auditwheel not found (setup.sh installs it into the dev venv)")
    return [found]


def build_wheels(out_dir: os.PathLike | str, build_dir=None, progress=None) -> list[Path]:
    """One manylinux wheel per built ABI in ``out_dir`` (old facesketch wheels there replaced)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for old in out_dir.glob("facesketch-*.whl"):
        old.unlink()
    wheels = []
    with tempfile.TemporaryDirectory(prefix="facesketch-wheel-") as tmp:
        for tag, so in sorted(core_modules(build_dir).items()):
            plain = _write_plain_wheel(tag, so, Path(tmp))
            env = dict(os.environ)  # auditwheel runs patchelf, which sits beside it in the venv
            env["PATH"] = os.pathsep.join([str(Path(_auditwheel()[0]).parent), env.get("PATH", "")])
            r = subprocess.run(_auditwheel() + ["repair", "--only-plat", "-w", str(out_dir), str(plain)],
                               capture_output=True, text=True, env=env)
            made = sorted(out_dir.glob(f"facesketch-{version()}-{tag}-{tag}-manylinux*.whl"))
            if r.returncode != 0 or not made:
                msg = (r.stderr or r.stdout).strip().splitlines()
                raise PackageError(f"auditwheel repair {plain.name}: " + (msg[-1] if msg else "failed"))
            wheels.append(made[-1])
            if progress:
                progress(f"wheel {made[-1].name} ({made[-1].stat().st_size // 1024} KiB)")
    return wheels


# --------------------------------------------------------------------------- extension
def extension_tool(blender: str | None = None) -> list[str]:
    """The command prefix of Blender's extension tool: ``blender --command extension`` of a
    Blender 4.2+, else ``blender_ext.py`` (the same code) from an installed bpy wheel."""
    cands = [blender, os.environ.get("FACESKETCH_BLENDER"), shutil.which("blender")]
    for b in cands:
        if not b or not Path(b).is_file():
            continue
        from .sketches import blender_env

        r = subprocess.run([b, "--version"], capture_output=True, text=True, env=blender_env(b))
        m = re.search(r"Blender (\d+)\.(\d+)", r.stdout)
        if m and (int(m.group(1)), int(m.group(2))) >= (4, 2):
            return ["env", f"PATH={blender_env(b)['PATH']}", b, "--factory-startup", "--command",
                    "extension"]
    venvs = os.environ.get("FACESKETCH_VENVS") or str(Path.home() / ".cache" / "facesketch" / "venvs")
    scripts = sorted(glob.glob(os.path.join(
        venvs, "*", "lib", "python3*", "site-packages", "bpy", "*", "scripts", "addons_core",
        "bl_pkg", "cli", "blender_ext.py")))
    if scripts:
        return [sys.executable, scripts[-1]]
    raise PackageError("no Blender extension tool: need Blender 4.2+ on PATH (or "
                       "$FACESKETCH_BLENDER), or a bpy wheel in a venv under $FACESKETCH_VENVS "
                       "(setup.sh makes them)")


def _bundle_dir(model) -> Path:
    from ..core import bundle as _bundle

    return _bundle.ModelBundle.open(_bundle.resolve(model)).root


def stage_extension(stage: Path, wheels: list[Path], model=None) -> None:
    """Lay out the extension's source folder: glue, manifest, wheels, model bundle, licences."""
    for p in sorted(EXTENSION_SRC.glob("*.py")):
        shutil.copyfile(p, stage / p.name)
    (stage / "wheels").mkdir()
    for w in wheels:
        shutil.copyfile(w, stage / "wheels" / w.name)
    shutil.copytree(_bundle_dir(model), stage / "model")
    shutil.copyfile(REPO_DIR / "LICENSE", stage / "LICENSE")
    listed = ",\n".join(f'  "./wheels/{w.name}"' for w in wheels)
    (stage / "blender_manifest.toml").write_text(MANIFEST.format(version=version(), wheels=listed))


def build_extension(out: os.PathLike | str, model=None, build_dir=None, blender=None,
                    progress=None) -> dict:
    """Build and validate the extension zip (atomically replaced). Returns a summary."""
    out = Path(out).resolve()
    tool = extension_tool(blender)
    wheels_dir = (Path(build_dir) if build_dir else REPO_DIR / "build") / "wheels"
    with tempfile.TemporaryDirectory(prefix="facesketch-ext-") as tmp:
        wheels = build_wheels(wheels_dir, build_dir, progress)
        stage = Path(tmp) / "facesketch"
        stage.mkdir()
        stage_extension(stage, wheels, model)
        built = Path(tmp) / out.name
        r = subprocess.run(tool + ["build", "--source-dir", str(stage), "--output-filepath",
                                   str(built)], capture_output=True, text=True)
        if r.returncode != 0 or not built.is_file():
            raise PackageError("extension build: " + (r.stderr or r.stdout).strip()[-2000:])
        r = subprocess.run(tool + ["validate", str(built)], capture_output=True, text=True)
        if r.returncode != 0:
            raise PackageError("extension validate: " + (r.stderr or r.stdout).strip()[-2000:])
        size = built.stat().st_size
        if size > MAX_ZIP_BYTES:
            raise PackageError(f"{out}: {size / 2**20:.1f} MiB is over the {MAX_ZIP_BYTES // 2**20} MiB limit")
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp_out = out.with_name(f".{out.name}.tmp-{os.getpid()}")
        shutil.copyfile(built, tmp_out)
        os.replace(tmp_out, out)
        with zipfile.ZipFile(out) as z:
            names = z.namelist()
    return {"zip": str(out), "bytes": size, "files": len(names),
            "wheels": [w.name for w in wheels], "tool": " ".join(tool[:2])}
