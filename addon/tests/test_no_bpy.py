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
        "import facesketch.core as core\n"
        "for m in pkgutil.iter_modules(core.__path__):\n"
        "    importlib.import_module('facesketch.core.' + m.name)\n"
        "assert 'bpy' not in sys.modules\n"
        "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_every_core_module_is_importable_here():
    import facesketch.core as core

    names = [m.name for m in pkgutil.iter_modules(core.__path__)]
    assert {"template", "landmarks83", "makehuman", "ict", "dataset", "cli"} <= set(names)
    for n in names:
        importlib.import_module("facesketch.core." + n)
