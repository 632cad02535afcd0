"""What the extension registers when its runtime cannot load: the add-on preferences and a
sidebar panel that name the problem, and nothing else (bpy only, no facesketch import)."""

import sys
from pathlib import Path

import bpy

PROBLEM = "the FaceSketch runtime is not available"
ADDON_ID = __package__


def missing_runtime_message(exc) -> str:
    """Why ``import facesketch`` failed, with the wheels this extension carries."""
    here = Path(__file__).resolve().parent
    wheels = sorted(p.name for p in (here / "wheels").glob("*.whl")) if (here / "wheels").is_dir() else []
    abi = f"cp{sys.version_info[0]}{sys.version_info[1]}"
    have = sorted({w.split("-")[2] for w in wheels if w.count("-") >= 4})
    if wheels and abi not in have:
        return (f"this FaceSketch build has no runtime for Blender's Python "
                f"{sys.version_info[0]}.{sys.version_info[1]} ({abi}); it carries "
                f"{', '.join(have)} only: install the FaceSketch extension built for this Blender")
    return (f"the FaceSketch runtime (the facesketch wheel for {abi}) is not installed ({exc}); "
            "reinstall the FaceSketch extension")


def _draw_problem(layout):
    col = layout.column()
    words, line = PROBLEM.split(), ""
    lines = []
    for w in words:
        if len(line) + len(w) + 1 > 60 and line:
            lines.append(line)
            line = w
        else:
            line = f"{line} {w}".strip()
    if line:
        lines.append(line)
    for i, t in enumerate(lines):
        col.label(text=t, icon='ERROR' if i == 0 else 'BLANK1')


class FACESKETCH_AP_unavailable(bpy.types.AddonPreferences):
    bl_idname = ADDON_ID

    def draw(self, context):
        _draw_problem(self.layout)


class FACESKETCH_PT_unavailable(bpy.types.Panel):
    bl_label = "FaceSketch"
    bl_idname = "FACESKETCH_PT_unavailable"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "FaceSketch"

    def draw(self, context):
        _draw_problem(self.layout)


_CLASSES = (FACESKETCH_AP_unavailable, FACESKETCH_PT_unavailable)


def register():
    for c in _CLASSES:
        bpy.utils.register_class(c)


def unregister():
    for c in reversed(_CLASSES):
        bpy.utils.unregister_class(c)
