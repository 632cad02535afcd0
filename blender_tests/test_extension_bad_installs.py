"""Blender scenario: bad installs give an add-on error that names the problem, and Blender, the
extension's registration and other add-ons keep working.

* wrong Python ABI: a zip whose only wheel is for another Python (the real zip minus this
  Python's wheel): Blender's installer refuses it, naming both Pythons;
* a broken runtime (the compiled core deleted from the installed wheel): the extension enables
  with preferences and a sidebar panel naming the problem and no operators; a restarted
  Blender starts and says it again;
* missing bundle: the extension's model/ folder removed: Reconstruct reports the missing
  bundle.json, nothing is added to the scene;
* truncated bundle: model.fsm cut short: the report names model.fsm and says truncated;
* corrupt bundle: model.fsm of the right size with flipped bytes: the report names the file.
"""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
from fs_addon_util import EXAMPLE, MODULE, REPOSITORY, ZIP, Checks, counts, install_extension  # noqa: E402

c = Checks(f"extension bad installs on Blender {bpy.app.version_string}")
abi = f"cp{sys.version_info[0]}{sys.version_info[1]}"
tmp = Path(os.environ["FACESKETCH_TEST_TMP"])


def other_blender_still_works(where):
    n = len(bpy.data.objects)
    c.equal(bpy.ops.mesh.primitive_cube_add(), {'FINISHED'}, f"{where}: adding a cube")
    c.equal(len(bpy.data.objects), n + 1, f"{where}: the cube is there")
    bpy.data.objects.remove(bpy.context.active_object)
    c.equal(bpy.ops.preferences.addon_disable(module="io_anim_bvh"), {'FINISHED'}, f"{where}: disable bvh")
    c.equal(bpy.ops.preferences.addon_enable(module="io_anim_bvh"), {'FINISHED'}, f"{where}: enable bvh")


def uninstall():
    bpy.ops.preferences.addon_disable(module=MODULE)
    idx = [r.module for r in bpy.context.preferences.extensions.repos].index(REPOSITORY)
    c.equal(bpy.ops.extensions.package_uninstall(repo_index=idx, pkg_id="facesketch"),
            {'FINISHED'}, "uninstall")
    for m in [m for m in sys.modules if m == MODULE or m.startswith(MODULE + ".")]:
        del sys.modules[m]


def expect_error(name, call, words):
    before = counts()
    try:
        r = call()
        msg = ""
    except RuntimeError as exc:  # bpy.ops raises RuntimeError for an ERROR report
        r, msg = {'CANCELLED'}, str(exc)
    c.equal(r, {'CANCELLED'}, f"{name}: result")
    for w in words:
        c.check(w in msg, f"{name}: report {msg!r} does not say {w!r}")
    c.equal(counts(), before, f"{name}: the scene changed")


# ---- 1. wrong ABI: the zip without this Python's wheel. Blender's installer refuses it,
# naming both Python versions; nothing is installed and Blender keeps working.
wrong = tmp / "facesketch-other-abi.zip"
with zipfile.ZipFile(ZIP) as src, zipfile.ZipFile(wrong, "w", zipfile.ZIP_DEFLATED) as dst:
    for item in src.infolist():
        if item.filename.startswith("wheels/") and f"-{abi}-" in item.filename:
            continue
        data = src.read(item.filename)
        if item.filename == "blender_manifest.toml":
            lines = [ln for ln in data.decode().splitlines() if f"-{abi}-" not in ln]
            data = ("\n".join(lines) + "\n").encode()
        dst.writestr(item, data)
try:
    r, msg = bpy.ops.extensions.package_install_files(filepath=str(wrong), repo=REPOSITORY,
                                                      enable_on_install=True), ""
except RuntimeError as exc:
    r, msg = {'CANCELLED'}, str(exc)
ver = f"{sys.version_info[0]}.{sys.version_info[1]}"
c.check(r != {'FINISHED'} and "Python" in msg and ver in msg,
        f"wrong ABI: install {r}, message {msg!r} does not name Python {ver}")
c.check(MODULE not in bpy.context.preferences.addons, "wrong ABI: enabled anyway")
other_blender_still_works("wrong ABI")

# ---- 1b. a broken runtime (the compiled core gone from the installed wheel), as Blender finds
# it at its next start: Blender starts, the extension enables with preferences and a sidebar
# panel naming the problem and no operators, and other add-ons work. (A running Python keeps a
# loaded extension module, so the check runs in a new Blender process with these user folders.)
tmp_, fs = install_extension()
import facesketch  # noqa: E402 - the installed runtime

for so in Path(facesketch.__file__).resolve().parent.glob("_core*.so"):
    so.unlink()
bpy.ops.wm.save_userpref()
probe = tmp / "probe.py"
probe.write_text(
    "import bpy, os, sys\n"
    f"g = sys.modules.get({MODULE!r})\n"
    "p = getattr(getattr(g, 'fallback', None), 'PROBLEM', '')\n"
    "ok = 'facesketch._core' in p and f'{sys.version_info[0]}.{sys.version_info[1]}' in p\n"
    "ok = ok and not hasattr(bpy.types, 'FACESKETCH_OT_reconstruct')\n"
    "ok = ok and hasattr(bpy.types, 'FACESKETCH_PT_unavailable')\n"
    "ok = ok and bpy.ops.mesh.primitive_cube_add() == {'FINISHED'}\n"
    "print('PROBLEM:', p, 'ok' if ok else 'FAILED', flush=True)\n"
    "os._exit(0 if ok else 3)\n")
if os.environ.get("FACESKETCH_TEST_MODE") == "binary":
    cmd = [bpy.app.binary_path, "--background", "--python-exit-code", "1", "--python", str(probe)]
else:
    # Blender as a module starts from factory settings (and wm.read_userpref crashes it): it
    # enables the installed extension as a script does.
    cmd = [sys.executable, "-c", "import bpy, runpy; "
                                 f"bpy.ops.preferences.addon_enable(module={MODULE!r}); "
                                 f"runpy.run_path({str(probe)!r})"]
rr = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=os.environ)
out = (rr.stdout + rr.stderr).strip()
print(out[-800:])
c.equal(rr.returncode, 0, "broken runtime: the restarted Blender (" + out[-300:] + ")")
# Repair: reinstall from the zip (the running session keeps its loaded core).
uninstall()

# ---- 2..4: the real zip with a damaged bundle
tmp_, fs = install_extension()
bundle = Path(fs.package.__file__).resolve().parent / "model"
ops = bpy.ops.facesketch
c.equal(ops.import_sketch(filepath=str(EXAMPLE / "sketch.png")), {'FINISHED'}, "import_sketch")
c.equal(ops.load_landmarks(filepath=str(EXAMPLE / "sketch_landmarks.json")), {'FINISHED'}, "load_landmarks")

model = bundle / "model.fsm"
good = model.read_bytes()
# corrupt: same size, flipped bytes in the middle
bad = bytearray(good)
for k in range(len(bad) // 2, len(bad) // 2 + 64):
    bad[k] ^= 0xFF
model.write_bytes(bytes(bad))
fs.core.session.reset()
expect_error("corrupt bundle", lambda: ops.reconstruct(), ["model.fsm"])
# truncated
model.write_bytes(good[: len(good) // 3])
fs.core.session.reset()
expect_error("truncated bundle", lambda: ops.reconstruct(), ["model.fsm", "truncated"])
# missing
model.write_bytes(good)
shutil.rmtree(bundle)
fs.core.session.reset()
expect_error("missing bundle", lambda: ops.reconstruct(), ["bundle"])
other_blender_still_works("missing bundle")
uninstall()
c.finish()
