"""Shared helpers of the Blender scenarios (not a test itself: CTest registers test_*.py only).

Scenarios run through run_scenario.py, in a temp folder holding the extension zip and copies of
their inputs, with Blender's user folders in that temp folder. ``install_extension()`` installs
the zip with Blender's own extension installer into the "user_default" repository, enables it,
and from then on fails the scenario if anything under the checkout is opened (a Python audit
hook) or imported. ``REPO`` here is the copy of the inputs (same layout as the checkout's
``data/``), never the checkout.
"""

import os
import sys
import types
from pathlib import Path

import bpy

# Outside run_scenario.py (test_render_sketches.py tests the checkout's renderer) these fall
# back to the checkout, and nothing is forbidden.
REPO = Path(os.environ.get("FACESKETCH_TEST_INPUTS", Path(__file__).resolve().parent.parent))
EXAMPLE = REPO / "data" / "example"
ZIP = Path(os.environ.get("FACESKETCH_TEST_ZIP", "facesketch-extension.zip"))
FORBIDDEN = (os.path.realpath(os.environ["FACESKETCH_FORBIDDEN_ROOT"]) + os.sep
             if os.environ.get("FACESKETCH_FORBIDDEN_ROOT") else None)
REPOSITORY = "user_default"
MODULE = f"bl_ext.{REPOSITORY}.facesketch"
_touched: list[str] = []


def _audit(event, args):
    if event in ("open", "os.listdir", "os.scandir", "import") and args:
        p = args[0]
        if isinstance(p, (str, bytes, os.PathLike)):
            try:
                rp = os.path.realpath(os.fsdecode(p))
            except (TypeError, ValueError):
                return
            if FORBIDDEN and rp.startswith(FORBIDDEN) and len(_touched) < 20:
                _touched.append(f"{event} {rp}")


def forbid_checkout():
    """From now on, record every file opened or listed under the checkout."""
    sys.addaudithook(_audit)


def checkout_use() -> list[str]:
    """What was read from the checkout: audited opens, and modules imported from there."""
    if not FORBIDDEN:
        return []
    mods = [f"module {m.__name__} from {f}" for m in list(sys.modules.values())
            if (f := getattr(m, "__file__", None)) and os.path.realpath(f).startswith(FORBIDDEN)]
    return _touched + mods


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
        used = checkout_use()
        if used:
            self.errors.append("read from the checkout: " + "; ".join(used[:5]))
        if self.errors:
            print(f"FAIL: {self.name}: {len(self.errors)} check(s) failed: " + "; ".join(self.errors))
            sys.stdout.flush()
            os._exit(1)
        print(f"ok: {self.name}", flush=True)
        # The audit hook stays installed until the interpreter is torn down, and bpy's teardown
        # calling into it crashes (SIGSEGV): end the process here, as the result is known.
        sys.stderr.flush()
        os._exit(0)


def install_extension(texture_size=256, enable=True):
    """Install the zip as an extension (Blender's installer), enable it; returns (tmp, fs): fs
    has ``core`` (the facesketch runtime), ``package`` (the glue) and the glue's modules
    ``operators``, ``handlers``, ``scene``, ``faces``, ``blender_data``, ``export``,
    ``preferences``."""
    forbid_checkout()
    r = bpy.ops.extensions.package_install_files(filepath=str(ZIP), repo=REPOSITORY,
                                                 enable_on_install=enable)
    if r != {'FINISHED'}:
        print(f"FAIL: package_install_files returned {r}")
        sys.exit(1)
    if not enable:
        return Path(os.environ["FACESKETCH_TEST_TMP"]), None
    if MODULE not in bpy.context.preferences.addons or not hasattr(bpy.ops, "facesketch"):
        print(f"FAIL: {MODULE} is not enabled after install")
        sys.exit(1)
    import importlib

    glue = importlib.import_module(MODULE)
    import facesketch.core

    ext_root = Path(os.environ["BLENDER_USER_EXTENSIONS"]).resolve()
    for what, f in (("glue", glue.__file__), ("runtime", facesketch.__file__)):
        if not Path(f).resolve().is_relative_to(ext_root):
            print(f"FAIL: the {what} was imported from {f}, not from the installed extension")
            sys.exit(1)
    prefs = bpy.context.preferences.addons[MODULE].preferences
    prefs.texture_size = texture_size
    glue_modules = ("operators", "handlers", "scene", "faces", "blender_data", "export",
                    "preferences")
    fs = types.SimpleNamespace(core=facesketch.core, package=glue, **{
        m: importlib.import_module(f"{MODULE}.{m}") for m in glue_modules})
    print(f"extension installed from {ZIP} (Blender {bpy.app.version_string}, "
          f"Python {sys.version.split()[0]})")
    return Path(os.environ["FACESKETCH_TEST_TMP"]), fs


#: The scenarios written for the add-on zip use this name.
install_addon = install_extension


class Recorder:
    """A stand-in for a panel's UILayout: records labels as ("label", text), props as
    ("prop", attribute) and template_list calls as ("template_list", collection) in ``log``, and
    every prop call in full as (owner's name, attribute, text) in ``props``."""

    def __init__(self, log, props=None):
        self.log = log
        self.props = props if props is not None else []

    def __getattr__(self, name):
        def call(*a, **k):
            if name == "label":
                self.log.append(("label", k.get("text", "")))
            elif name == "prop":
                self.log.append(("prop", a[1]))
                self.props.append((getattr(a[0], "name", ""), a[1], k.get("text")))
            elif name == "template_list":
                self.log.append(("template_list", a[3]))
            return Recorder(self.log, self.props) if name != "operator" else type("Op", (), {})()
        return call


def counts():
    return (len(bpy.data.objects), len(bpy.data.collections), len(bpy.data.images),
            len(bpy.data.meshes), len(bpy.data.materials))


def drag_and_release(fs, empty, dx):
    """Move a landmark empty by dx (m, x) and run the live re-solve a drag runs, then the drag's
    end (handlers.live_step with the throttle's clocks wound back; timers do not fire in
    background mode)."""
    sess = fs.core.session.get()
    empty.location.x += dx
    bpy.context.view_layer.update()
    if not sess.throttle.pending:
        fs.handlers.landmarks_changed(bpy.context.scene)
    sess.throttle.last_run = -1e9
    fs.handlers.live_step()
    sess.throttle.last_change = -1e9  # the drag ends
    fs.handlers.live_step()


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



def captured(call):
    """call()'s result and what it printed, as lines (stdout and stderr, at the file
    descriptors: a background Blender prints an operator's reports there, and the glTF
    exporter's log handler writes to the streams it was made with)."""
    import tempfile

    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with tempfile.TemporaryFile(mode="w+") as f:
        os.dup2(f.fileno(), 1)
        os.dup2(f.fileno(), 2)
        try:
            r = call()
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
        f.seek(0)
        text = f.read()
    print(text)
    return r, text.splitlines()
