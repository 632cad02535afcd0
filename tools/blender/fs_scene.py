"""Scene helpers shared by the headless Blender scripts in tools/blender (runs inside Blender)."""

import importlib.util
import os
from pathlib import Path

import bpy

#: Model millimetres to Blender metres.
MM = 0.001


def _load_versions():
    """The extension's bpy-free blender_versions module, loaded by path: the one table of the
    Blender-version differences (BSDF socket names, ``use_nodes``) for the add-on and these
    scripts, which run in Blender's own Python without the extension installed."""
    path = Path(__file__).resolve().parents[2] / "addon" / "extension" / "blender_versions.py"
    spec = importlib.util.spec_from_file_location("facesketch_blender_versions", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_versions = _load_versions()
BSDF_INPUT_NAMES = _versions.BSDF_INPUT_NAMES
bsdf_input = _versions.bsdf_input
node_tree = _versions.node_tree


def set_subsurface(node, scale_m):
    """Subsurface scattering on a Principled BSDF: Christensen-Burley (a diffusion profile: unlike
    random walk it needs no closed volume, the face is an open mask, and is far less noisy at a
    few samples), the node's radius (default (1, 0.2, 0.1)) times ``scale_m`` metres, coloured
    by the base colour; ``scale_m`` 0: none. Blender 4.0+ has a weight and a scale (Subsurface
    Weight, Subsurface Scale); in 3.x the one Subsurface input is both the radius multiplier and
    the mix towards Subsurface Color, so the small value alone gives the same."""
    node.subsurface_method = "BURLEY"
    if "Subsurface Scale" in node.inputs:
        node.inputs["Subsurface Weight"].default_value = 1.0 if scale_m > 0 else 0.0
        node.inputs["Subsurface Scale"].default_value = scale_m
    else:
        node.inputs["Subsurface"].default_value = scale_m


def principled(nt):
    """The node tree's Principled BSDF node, or None."""
    return next((n for n in nt.nodes if n.type == "BSDF_PRINCIPLED"), None)


def clear_scene():
    """Remove every object and the data blocks the scripts create."""
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o, do_unlink=True)
    for coll in (bpy.data.meshes, bpy.data.cameras, bpy.data.lights, bpy.data.materials):
        for block in list(coll):
            coll.remove(block)


def import_obj(path, validate=True):
    """Import a FaceSketch OBJ (model frame: mm, +Y up, facing +Z) into Blender's Z-up, facing −Y
    frame: forward −Z, up Y maps (x, y, z) → (x, −z, y). The import transform is baked into the
    vertices (local == world) and the mesh is smooth-shaded."""
    bpy.ops.wm.obj_import(filepath=path, forward_axis="NEGATIVE_Z", up_axis="Y",
                          global_scale=MM, validate_meshes=validate)
    objs = [o for o in bpy.context.scene.objects if o.type == "MESH"]
    if len(objs) != 1:
        raise RuntimeError(f"{path}: expected one mesh object, got {len(objs)}")
    obj = objs[0]
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    bpy.ops.object.transform_apply(location=True, rotation=True, scale=True)
    me = obj.data
    me.polygons.foreach_set("use_smooth", [True] * len(me.polygons))
    me.update()
    return obj


def area_light(scene, name, energy, size, location, target, color=(1, 1, 1)):
    """An area light at ``location`` aimed at ``target`` (a mathutils Vector)."""
    from mathutils import Vector

    data = bpy.data.lights.new(name, "AREA")
    data.energy = energy
    data.size = size
    data.color = color
    lamp = bpy.data.objects.new(name, data)
    scene.collection.objects.link(lamp)
    lamp.location = location
    lamp.rotation_euler = (target - Vector(location)).to_track_quat("-Z", "Y").to_euler()
    return lamp


def mtl_maps(obj_path):
    """(map_Kd path or None, has map_d) of the OBJ's mtllib."""
    folder = os.path.dirname(os.path.abspath(obj_path))
    mtl = None
    with open(obj_path, encoding="utf-8") as f:
        for line in f:
            if line.startswith("mtllib "):
                mtl = os.path.join(folder, line.split(None, 1)[1].strip())
                break
            if line.startswith("v "):
                break
    kd, alpha = None, False
    if mtl and os.path.isfile(mtl):
        with open(mtl, encoding="utf-8") as f:
            for line in f:
                w = line.split(None, 1)
                if len(w) == 2 and w[0] == "map_Kd":
                    kd = os.path.join(os.path.dirname(mtl), w[1].strip())
                elif len(w) == 2 and w[0] == "map_d":
                    alpha = True
    return (kd if kd and os.path.isfile(kd) else None), alpha
