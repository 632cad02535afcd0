"""``tools/facesketch package-addon --out FILE.zip``: the installable add-on zip (bpy-free).

The zip holds one folder, ``facesketch/``: the package (core + the Blender UI modules), the
compiled ``_facesketch`` module copied into it (``native.load`` finds it there), the project data
it needs in ``facesketch/data/`` (landmarks83.json, template.json, cartoon/*, example/*) and
``data/build_info.json`` recording the model folder of the checkout it was built from. The model
itself (43 MB plus the dataset textures) is not copied: the add-on preference *Model* points at
it, and when empty the add-on uses $FACESKETCH_MODEL, else the recorded folder.
``blender_manifest.toml`` makes the same folder a Blender 4.2+ extension.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

from .paths import PACKAGE_DIR, REPO_DIR, model_dir

UI_MODULES = ("__init__.py", "properties.py", "preferences.py", "operators.py", "panels.py",
              "handlers.py")
DATA_FILES = ("landmarks83.json", "template.json")
DATA_DIRS = ("cartoon", "example")

MANIFEST = """schema_version = "1.0.0"
id = "facesketch"
version = "{version}"
name = "FaceSketch"
tagline = "A textured 3D face from landmarks on a 2D face sketch"
maintainer = "FaceSketch developers"
type = "add-on"
blender_version_min = "4.2.0"
license = ["SPDX:GPL-3.0-or-later"]
platforms = ["linux-x64"]
tags = ["Mesh", "Modeling"]

[permissions]
files = "Reads sketches, landmark files, CS-faces and the FaceSketch model"
"""


def native_module(native_dir: str | os.PathLike | None = None) -> Path:
    dirs = [native_dir, os.environ.get("FACESKETCH_NATIVE_DIR"), REPO_DIR / "build" / "python"]
    for d in dirs:
        if d and Path(d).is_dir():
            found = sorted(Path(d).glob("_facesketch*.so")) + sorted(Path(d).glob("_facesketch*.pyd"))
            if found:
                return found[0]
    raise FileNotFoundError("the compiled module _facesketch*.so is not built (looked in "
                            + ", ".join(str(d) for d in dirs if d) + "): run ./setup.sh")


def _version() -> str:
    text = (PACKAGE_DIR / "__init__.py").read_text()
    ns: dict = {}
    start = text.index("bl_info")
    end = text.index("}", start) + 1
    exec(text[start:end], ns)  # noqa: S102 - our own literal dict
    return ".".join(str(v) for v in ns["bl_info"]["version"])


def build_zip(out: str | os.PathLike, native_dir=None, model=None) -> dict:
    """Write the zip atomically; returns a summary (files, size)."""
    out = Path(out)
    so = native_module(native_dir)
    data = REPO_DIR / "data"
    for name in DATA_FILES:
        if not (data / name).is_file():
            raise FileNotFoundError(f"{data / name}: project data file missing")
    missing = [m for m in UI_MODULES if not (PACKAGE_DIR / m).is_file()]
    if missing:
        raise FileNotFoundError(f"{PACKAGE_DIR}: add-on modules missing: {', '.join(missing)}")
    entries: list[tuple[str, Path | bytes]] = []
    for m in UI_MODULES:
        entries.append((f"facesketch/{m}", PACKAGE_DIR / m))
    for p in sorted((PACKAGE_DIR / "core").glob("*.py")):
        entries.append((f"facesketch/core/{p.name}", p))
    entries.append((f"facesketch/{so.name}", so))
    for name in DATA_FILES:
        entries.append((f"facesketch/data/{name}", data / name))
    for d in DATA_DIRS:
        for p in sorted((data / d).rglob("*")):
            if p.is_file() and "__pycache__" not in p.parts:
                entries.append((f"facesketch/data/{p.relative_to(data).as_posix()}", p))
    info = {"model_dir": str(Path(model_dir(model)).resolve()), "built_from": str(REPO_DIR)}
    entries.append(("facesketch/data/build_info.json", (json.dumps(info, indent=1) + "\n").encode()))
    entries.append(("facesketch/blender_manifest.toml", MANIFEST.format(version=_version()).encode()))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".tmp-{out.name}")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for arc, src in entries:
            if isinstance(src, bytes):
                z.writestr(arc, src)
            else:
                z.write(src, arc)
    os.replace(tmp, out)
    return {"zip": str(out.resolve()), "files": len(entries), "bytes": out.stat().st_size,
            "native_module": str(so), "model_dir": info["model_dir"]}
