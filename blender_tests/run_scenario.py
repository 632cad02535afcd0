"""Run one Blender scenario against the built extension zip, as an artist's machine would.

    python run_scenario.py --blender NAME --exe PATH [--binary] [--ui] SCENARIO.py

Everything happens in a fresh temp folder: the zip, the scenario scripts and their inputs
(the example sketch, its landmarks, a CS-face) are copied there; Blender's user config, scripts
and extensions folders point there (BLENDER_USER_*), HOME too, and no FaceSketch or Python path
variable of the checkout is passed on. The scenario installs the zip with Blender's extension
installer (fs_addon_util.install_extension) and fails when anything is opened from the checkout.

``--exe`` is a Python with the ``bpy`` module (a venv of tools/requirements/bpy-*.txt) or, with
``--binary``, a Blender executable (run with --background, or in a window under Xvfb with --ui).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
#: Test inputs copied out of the checkout (relative to the repository).
INPUTS = ("data/example", "data/cartoon/toon", "data/cartoon/goblin", "data/landmarks83.json")
#: Variables that could point a Blender at the checkout.
DROPPED = ("PYTHONPATH", "PYTHONHOME", "FACESKETCH_MODEL", "FACESKETCH_DATA", "FACESKETCH_NATIVE_DIR",
           "FACESKETCH_BUILD_DIR", "FACESKETCH_PYTHON", "BLENDER_USER_SCRIPTS", "BLENDER_SYSTEM_SCRIPTS")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--blender", required=True, help="name of this Blender in the matrix")
    ap.add_argument("--exe", required=True)
    ap.add_argument("--binary", action="store_true", help="--exe is a Blender executable")
    ap.add_argument("--ui", action="store_true", help="a real window under Xvfb (binary only)")
    ap.add_argument("--zip", required=True, help="the built extension zip")
    ap.add_argument("--wheels", help="folder of the built wheels (headless scripting scenario)")
    ap.add_argument("--keep", action="store_true", help="keep the temp folder")
    ap.add_argument("scenario")
    a = ap.parse_args(argv)
    zip_path = Path(a.zip)
    if not zip_path.is_file():
        print(f"FAIL: {zip_path}: the extension zip is not built (tools/facesketch package-addon)")
        return 1
    tmp = Path(tempfile.mkdtemp(prefix=f"facesketch-{a.blender}-"))
    try:
        tests = tmp / "tests"
        tests.mkdir()
        for p in list(HERE.glob("*.py")) + list((REPO / "docs" / "examples").glob("*.py")):
            shutil.copyfile(p, tests / p.name)
        inputs = tmp / "inputs"
        for rel in INPUTS:
            (inputs / rel).parent.mkdir(parents=True, exist_ok=True)
            if (REPO / rel).is_dir():
                shutil.copytree(REPO / rel, inputs / rel)
            else:
                shutil.copyfile(REPO / rel, inputs / rel)
        shutil.copyfile(zip_path, tmp / "facesketch-extension.zip")
        if a.wheels:
            shutil.copytree(a.wheels, tmp / "wheels")
        env = {k: v for k, v in os.environ.items() if k not in DROPPED}
        for k in ("config", "scripts", "extensions", "datafiles", "home"):
            (tmp / k).mkdir()
        env.update(BLENDER_USER_CONFIG=str(tmp / "config"), BLENDER_USER_SCRIPTS=str(tmp / "scripts"),
                   BLENDER_USER_EXTENSIONS=str(tmp / "extensions"),
                   BLENDER_USER_DATAFILES=str(tmp / "datafiles"), HOME=str(tmp / "home"),
                   FACESKETCH_TEST_TMP=str(tmp), FACESKETCH_TEST_BLENDER=a.blender,
                   FACESKETCH_TEST_ZIP=str(tmp / "facesketch-extension.zip"),
                   FACESKETCH_TEST_INPUTS=str(inputs), FACESKETCH_FORBIDDEN_ROOT=str(REPO),
                   FACESKETCH_TEST_MODE="binary" if a.binary else "module",
                   PYTHONDONTWRITEBYTECODE="1", PYTHONNOUSERSITE="1")
        if a.binary:  # Debian's Blender takes its Python home from the first python3 on PATH
            env["PATH"] = os.pathsep.join([str(Path(a.exe).resolve().parent), env.get("PATH", "")])
        script = tests / Path(a.scenario).name
        if a.binary:
            cmd = [a.exe, "--factory-startup", "--python-exit-code", "1", "--python", str(script)]
            if a.ui:
                cmd = ["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24"] + cmd
            else:
                cmd.insert(1, "--background")
        else:
            cmd = [a.exe, str(script)]
        print(f"{a.blender}: {' '.join(cmd)} (in {tmp})", flush=True)
        r = subprocess.run(cmd, cwd=tmp, env=env, stdin=subprocess.DEVNULL, timeout=900)
        return r.returncode
    finally:
        if a.keep:
            print(f"kept {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
