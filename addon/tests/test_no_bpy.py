"""The Python layer must import and work without Blender's bpy."""

import importlib
import pkgutil
import subprocess
import sys

from conftest import ADDON


def test_core_imports_without_bpy():
    code = (
        "import sys, importlib, pkgutil\n"
        f"sys.path.insert(0, {str(ADDON)!r})\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'bpy' or name.startswith('bpy.'):\n"
        "            raise ImportError('bpy is blocked in this test')\n"
        "sys.meta_path.insert(0, Block())\n"
        "for pkg in ('core', 'building', 'evaluation'):\n"
        "    p = importlib.import_module('facesketch.' + pkg)\n"
        "    for m in pkgutil.iter_modules(p.__path__):\n"
        "        importlib.import_module(f'facesketch.{pkg}.' + m.name)\n"
        "assert 'bpy' not in sys.modules\n"
        "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_every_module_is_importable_here():
    """The runtime (core), model building and evaluation, each in its package (issue 11)."""
    expect = {"core": {"landmarks83", "cli", "pipeline", "options", "surfaces", "bundle"},
              "building": {"template", "makehuman", "ict", "dataset", "sketches", "bundle_writer"},
              "evaluation": {"evaluate", "detect_eval", "bench"}}
    for pkg, want in expect.items():
        p = importlib.import_module("facesketch." + pkg)
        names = [m.name for m in pkgutil.iter_modules(p.__path__)]
        assert want <= set(names), (pkg, want - set(names))
        for n in names:
            importlib.import_module(f"facesketch.{pkg}.{n}")
