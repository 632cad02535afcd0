"""Shared helpers of the add-on scenarios (not a test itself: CTest registers test_*.py only).

``install_addon()`` builds the add-on zip with ``tools/facesketch package-addon`` into a temp
folder, installs it with bpy.ops.preferences.addon_install into a private script directory
(preferences > file paths > scripts, so parallel tests never share one), enables it and checks
that the installed copy, not the checkout on PYTHONPATH, is the one in use.
"""

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import bpy

REPO = Path(__file__).resolve().parent.parent
EXAMPLE = REPO / "data" / "example"
PY = os.environ.get("FACESKETCH_PYTHON", "/usr/bin/python3.11")


class Checks:
    def __init__(self, name):
        self.name = name
        self.errors = []

    def check(self, cond, what):
        if not cond:
            self.errors.append(what)
            print(f"FAIL: {self.name}: {what}", flush=True)
        return cond

    def equal(self, a, b, what):
        return self.check(a == b, f"{what}: {a!r} != {b!r}")

    def finish(self):
        if self.errors:
            print(f"FAIL: {self.name}: {len(self.errors)} check(s) failed: " + "; ".join(self.errors))
            sys.stdout.flush()
            sys.exit(1)
        print(f"ok: {self.name}")


def build_zip(tmp):
    out = Path(tmp) / "facesketch_addon.zip"
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO / "addon")
    r = subprocess.run([PY, "-m", "facesketch.core.cli", "package-addon", "--out", str(out)],
                       env=env, capture_output=True, text=True)
    if r.returncode != 0:
        print(f"FAIL: package-addon: {r.stderr.strip()}")
        sys.exit(1)
    print(r.stdout.strip())
    return out


def install_addon(texture_size=256):
    tmp = tempfile.mkdtemp(prefix="facesketch-blender-")
    zip_path = build_zip(tmp)
    scripts = Path(tmp) / "scripts"
    (scripts / "addons").mkdir(parents=True)
    bpy.context.preferences.filepaths.script_directory = str(scripts)
    bpy.utils.refresh_script_paths()
    # The checkout's add-on folder is on PYTHONPATH under CTest: hide it so the zip is tested.
    addon_src = str(REPO / "addon")
    sys.path[:] = [p for p in sys.path if os.path.realpath(p) != os.path.realpath(addon_src)]
    for m in [m for m in sys.modules if m == "facesketch" or m.startswith("facesketch.")]:
        del sys.modules[m]
    r = bpy.ops.preferences.addon_install(filepath=str(zip_path), target='PREFS', overwrite=True)
    if r != {'FINISHED'}:
        print(f"FAIL: addon_install returned {r}")
        sys.exit(1)
    r = bpy.ops.preferences.addon_enable(module="facesketch")
    import facesketch

    if r != {'FINISHED'} or not hasattr(bpy.ops, "facesketch") or \
            not Path(facesketch.__file__).resolve().is_relative_to(scripts.resolve()):
        print(f"FAIL: addon_enable returned {r}; facesketch from {getattr(facesketch, '__file__', None)}")
        sys.exit(1)
    prefs = bpy.context.preferences.addons["facesketch"].preferences
    prefs.texture_size = texture_size
    print(f"add-on installed from {zip_path} into {scripts}")
    return Path(tmp), facesketch


def counts():
    return (len(bpy.data.objects), len(bpy.data.collections), len(bpy.data.images),
            len(bpy.data.meshes), len(bpy.data.materials))


def reconstruct_example(c):
    """import_sketch + place_landmarks + load_landmarks + reconstruct of the bundled example."""
    s = bpy.context.scene.facesketch
    s.gender, s.ethnicity = "FEMALE", "EUROPEAN"
    c.equal(bpy.ops.facesketch.import_sketch(filepath=str(EXAMPLE / "sketch.png")), {'FINISHED'},
            "import_sketch")
    c.equal(bpy.ops.facesketch.place_landmarks(), {'FINISHED'}, "place_landmarks")
    c.equal(bpy.ops.facesketch.load_landmarks(filepath=str(EXAMPLE / "sketch_landmarks.json")),
            {'FINISHED'}, "load_landmarks")
    c.equal(bpy.ops.facesketch.reconstruct(), {'FINISHED'}, "reconstruct")
