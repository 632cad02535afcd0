"""Screenshot of the FaceSketch sidebar with all panels, for docs/addon_sidebar.png.

Needs a display (not --background):
    PYTHONPATH=addon FACESKETCH_NATIVE_DIR=build/python BLENDER_USER_SCRIPTS=$(mktemp -d) \
    xvfb-run -a -s "-screen 0 1600x1500x24" blender --factory-startup \
        --python tools/blender/screenshot_sidebar.py -- [--out docs/addon_sidebar.png] \
        [--addon MODULE]

(EMPTY.blend: any saved file, so that no splash screen covers the view.) ``--addon``: the add-on's
module name (default ``facesketch``; ``bl_ext.user_default.facesketch`` for an installed 4.2+
extension). Runs the example workflow (sketch, landmarks, reconstruct, toon
CS-face), opens the sidebar on the FaceSketch tab, and takes the screenshot from a timer once the
UI is up, then quits.
"""

import importlib
import os
import sys
from pathlib import Path

import addon_utils
import bpy

REPO = Path(__file__).resolve().parents[2]
argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
OUT = Path(argv[argv.index("--out") + 1]) if "--out" in argv else REPO / "docs" / "addon_sidebar.png"
ADDON = argv[argv.index("--addon") + 1] if "--addon" in argv else "facesketch"
#: Region.active_panel_category (writable) picks the sidebar tab; Blender 3.4 does not have it.
HAS_PANEL_CATEGORY = "active_panel_category" in bpy.types.Region.bl_rna.properties


def setup():
    addon_utils.enable(ADDON, default_set=True)
    addon = bpy.context.preferences.addons.get(ADDON)
    if addon is not None and addon.preferences is not None:
        addon.preferences.texture_size = 512
    ex = REPO / "data" / "example"
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o)
    bpy.ops.facesketch.import_sketch(filepath=str(ex / "sketch.png"))
    bpy.ops.facesketch.place_landmarks()
    bpy.ops.facesketch.load_landmarks(filepath=str(ex / "sketch_landmarks.json"))
    bpy.ops.facesketch.reconstruct()
    bpy.ops.facesketch.import_cs_face(filepath=str(REPO / "data" / "cartoon" / "toon" / "face.obj"))


def view3d():
    for area in bpy.context.window.screen.areas:
        if area.type == 'VIEW_3D':
            return area
    return None


def prepare():
    try:
        setup()
        area = view3d()
        space = area.spaces.active
        space.show_region_ui = True
        space.shading.type = 'MATERIAL'
        if not HAS_PANEL_CATEGORY:
            # Blender 3.4 cannot select a sidebar tab: hide the other sidebar tabs (for this
            # screenshot only) so FaceSketch is the tab shown.
            for cls in list(bpy.types.Panel.__subclasses__()):
                if getattr(cls, "bl_space_type", "") == 'VIEW_3D' and \
                        getattr(cls, "bl_region_type", "") == 'UI' and \
                        getattr(cls, "bl_category", "") != "FaceSketch" and \
                        "bl_rna" in cls.__dict__:
                    try:
                        bpy.utils.unregister_class(cls)
                    except RuntimeError:
                        pass
        scene_mod = importlib.import_module(f"{ADDON}.scene")
        sketch = bpy.data.objects["FaceSketch Sketch"]
        scene_mod.front_view(bpy.context, sketch)
        space.region_3d.view_distance = 2.2 * sketch.empty_display_size
    except Exception as exc:  # noqa: BLE001
        import traceback
        traceback.print_exc()
        print(f"FAIL: screenshot setup: {exc}")
        os._exit(1)
    if HAS_PANEL_CATEGORY:
        # the tabs exist once the sidebar has been drawn
        bpy.app.timers.register(select_tab, first_interval=3.0)
    bpy.app.timers.register(shoot, first_interval=6.0)
    return None


def select_tab():
    try:
        area = view3d()
        for region in area.regions:
            if region.type == 'UI':
                region.active_panel_category = "FaceSketch"
        area.tag_redraw()
    except Exception as exc:  # noqa: BLE001
        print(f"FAIL: screenshot: selecting the FaceSketch tab: {exc}")
    return None


def shoot():
    try:
        area = view3d()
        with bpy.context.temp_override(area=area):
            bpy.ops.screen.screenshot_area(filepath=str(OUT))
        print(f"screenshot written to {OUT}")
    except Exception as exc:  # noqa: BLE001
        print(f"FAIL: screenshot: {exc}")
    sys.stdout.flush()
    os._exit(0)  # skip add-on teardown (sidebar panels of other tabs were unregistered)


bpy.app.timers.register(prepare, first_interval=1.0)
