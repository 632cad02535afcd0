"""Scene helpers shared by the headless Blender scripts in tools/blender (runs inside Blender)."""

import bpy

#: Model millimetres to Blender metres.
MM = 0.001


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
    for poly in obj.data.polygons:
        poly.use_smooth = True
    return obj
