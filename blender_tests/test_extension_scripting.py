"""Blender scenario: headless scripting, as a studio's regression scripts do it.

* the runtime wheel for this Python, pip-installed into a folder next to this Blender's Python,
  gives ``import facesketch``: docs/examples/headless_api.py (detect + reconstruct with settings,
  from a file and from an array) runs in a separate process of this Python;
* the installed extension's operators run with explicit arguments:
  docs/examples/blender_batch.py runs in this Blender and saves a .blend, reopened and checked.
"""

import os
import runpy
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
from fs_addon_util import EXAMPLE, Checks, install_extension  # noqa: E402

c = Checks(f"headless scripting on Blender {bpy.app.version_string}")
tmp, fs = install_extension()
examples = Path(os.environ["FACESKETCH_TEST_TMP"]) / "tests"
abi = f"cp{sys.version_info[0]}{sys.version_info[1]}"
wheels = sorted((tmp / "wheels").glob(f"facesketch-*-{abi}-{abi}-manylinux*.whl"))
c.check(len(wheels) == 1, f"one {abi} wheel in {tmp / 'wheels'}: {wheels}")
python = sys.executable if os.environ.get("FACESKETCH_TEST_MODE") == "module" else None
bundle = Path(fs.package.__file__).resolve().parent / "model"
if wheels and python:
    site = tmp / "site"
    r = subprocess.run([python, "-m", "pip", "install", "--no-deps", "--no-index", "--target",
                        str(site), str(wheels[0])], capture_output=True, text=True)
    c.equal(r.returncode, 0, "pip install of the wheel: " + r.stderr.strip()[-300:])
    env = dict(os.environ, PYTHONPATH=str(site))
    r = subprocess.run([python, str(examples / "headless_api.py"), str(EXAMPLE / "sketch.png"),
                        str(bundle), str(tmp / "api_out")], capture_output=True, text=True, env=env)
    print(r.stdout)
    c.equal(r.returncode, 0, "headless_api.py: " + r.stderr.strip()[-500:])
    for f in ("meshik/face.obj", "meshik/face_texture.png", "meshik/report.json", "rbf/face.obj"):
        c.check((tmp / "api_out" / f).is_file(), f"headless_api.py wrote no {f}")
elif not python:
    # A Blender binary embeds its Python: the wheel part runs on the bpy-module rows.
    print(f"note: {sys.executable} is Blender's own binary; the pip part runs on the bpy rows")

blend = tmp / "batch.blend"
sys.argv = ["blender_batch.py", "--", str(EXAMPLE / "sketch.png"), str(blend)]
runpy.run_path(str(examples / "blender_batch.py"), run_name="__main__")
c.check(blend.is_file(), "blender_batch.py saved no .blend")
bpy.ops.wm.open_mainfile(filepath=str(blend))
face = bpy.data.objects.get("FaceSketch Face")
c.check(face is not None and len(face.data.vertices) == 2041, "the saved .blend holds the face")
c.equal(bpy.context.scene.facesketch.ethnicity, "AFRICAN", "the explicit settings were kept")
c.finish()
