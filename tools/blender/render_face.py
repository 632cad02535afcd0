"""Render a textured face OBJ as a portrait (runs inside Blender, Cycles CPU).

    blender --background --factory-startup --python-exit-code 1 \
        --python tools/blender/render_face.py -- \
        --obj FACE.obj --out IMAGE.png [--size 512] [--samples 16] [--view front|three_quarter]

The OBJ is in the model frame (mm, +Y up, face toward +Z) and is imported into Blender's Z-up,
face-toward -Y frame, (x, y, z) -> (x, -z, y), scaled mm -> m. Its material comes from the .mtl
(map_Kd); if the importer did not connect the texture, a Principled BSDF with an Image Texture
of the map_Kd file is built here. Smooth shading, soft three-point area lighting, a neutral grey
background, and a camera framing the face's bounding box.
"""

import argparse
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bpy  # noqa: E402
from fs_scene import (area_light, bsdf_input, clear_scene, import_obj, mtl_maps,  # noqa: E402
                      node_tree, principled, set_subsurface)
from mathutils import Vector  # noqa: E402

#: Subsurface radius scale of the skin (m): red scatters ~4 mm, green and blue less.
SKIN_SSS_SCALE_M = 0.004


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    p = argparse.ArgumentParser(prog="render_face.py")
    p.add_argument("--obj", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--size", type=int, default=512)
    p.add_argument("--samples", type=int, default=16)
    p.add_argument("--view", choices=("front", "three_quarter"), default="front")
    return p.parse_args(argv)


def has_texture(mat):
    nt = node_tree(mat) if mat else None
    if nt is None:
        return False
    for node in nt.nodes:
        if node.type == "BSDF_PRINCIPLED" and node.inputs["Base Color"].is_linked:
            src = node.inputs["Base Color"].links[0].from_node
            if src.type == "TEX_IMAGE" and src.image is not None:
                return True
    return False


def plain_material(name):
    """A new material whose node tree has a Principled BSDF (the default one)."""
    mat = bpy.data.materials.new(name)
    nt = node_tree(mat, enable=True)
    bsdf = principled(nt)
    if bsdf is None:
        bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
        out = next((n for n in nt.nodes if n.type == "OUTPUT_MATERIAL"), None) or \
            nt.nodes.new("ShaderNodeOutputMaterial")
        nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    return mat, nt, bsdf


def textured_material(tex_path):
    mat, nt, bsdf = plain_material("face_textured")
    img = nt.nodes.new("ShaderNodeTexImage")
    img.image = bpy.data.images.load(tex_path, check_existing=True)
    img.interpolation = "Linear"
    nt.links.new(img.outputs["Color"], bsdf.inputs["Base Color"])
    return mat


def skin_tuning(mat, subsurface=True):
    """Soft skin on every Principled BSDF, whatever the .mtl said: dielectric, roughness 0.5, a
    low, broad specular, no coat, sheen or transmission and, with ``subsurface``, a little
    subsurface scattering (a few millimetres: the face is at real scale)."""
    for node in node_tree(mat).nodes:
        if node.type == "BSDF_PRINCIPLED":
            bsdf_input(node, "Metallic").default_value = 0.0
            bsdf_input(node, "Roughness").default_value = 0.5
            bsdf_input(node, "Specular").default_value = 0.35
            bsdf_input(node, "Coat").default_value = 0.0
            bsdf_input(node, "Sheen").default_value = 0.0
            bsdf_input(node, "Transmission").default_value = 0.0
            set_subsurface(node, SKIN_SSS_SCALE_M if subsurface else 0.0)


def import_face(path):
    obj = import_obj(path)
    mat = obj.data.materials[0] if len(obj.data.materials) else None
    how = "from the .mtl"
    if not has_texture(mat):
        tex = mtl_maps(path)[0]
        if tex:
            mat = textured_material(tex)
            how = f"built for {os.path.basename(tex)}"
        else:
            mat, _nt, bsdf = plain_material("face_plain")
            bsdf.inputs["Base Color"].default_value = (0.8, 0.65, 0.55, 1.0)
            how = "plain (no texture found)"
        obj.data.materials.clear()
        obj.data.materials.append(mat)
    return obj, mat, how


def main():
    a = parse_args()
    t0 = time.perf_counter()
    clear_scene()
    scene = bpy.context.scene
    obj, mat, how = import_face(os.path.abspath(a.obj))

    corners = [obj.matrix_world @ Vector(c) for c in obj.bound_box]
    lo = Vector([min(c[i] for c in corners) for i in range(3)])
    hi = Vector([max(c[i] for c in corners) for i in range(3)])
    centre = (lo + hi) / 2
    height = hi.z - lo.z
    width = hi.x - lo.x

    # camera: 85 mm-ish portrait lens, framing the face with a margin
    cam_data = bpy.data.cameras.new("portrait")
    cam_data.lens = 85.0
    cam_data.sensor_width = 36.0
    cam_data.sensor_fit = "HORIZONTAL"
    cam_data.clip_start = 0.01
    fov = 2 * math.atan(cam_data.sensor_width / 2 / cam_data.lens)
    extent = max(height, width) * 1.18
    dist = extent / 2 / math.tan(fov / 2) + (hi.y - lo.y) * 0.5
    yaw = math.radians(35.0 if a.view == "three_quarter" else 0.0)
    # subject's left is +X; the camera swings toward it, staying on the eye-height plane
    look = Vector((centre.x, centre.y, centre.z))
    direction = Vector((math.sin(yaw), -math.cos(yaw), 0.0))
    cam = bpy.data.objects.new("portrait", cam_data)
    scene.collection.objects.link(cam)
    cam.location = look + direction * dist
    cam.rotation_euler = (look - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam

    # soft three-point light around the camera direction
    def around(deg, elev, r):
        ang = yaw + math.radians(deg)
        return look + Vector((math.sin(ang) * math.cos(math.radians(elev)),
                              -math.cos(ang) * math.cos(math.radians(elev)),
                              math.sin(math.radians(elev)))) * r

    area_light(scene, "key", 60.0, 0.6, around(-40, 30, 0.9), look, (1.0, 0.97, 0.92))
    area_light(scene, "fill", 22.0, 0.9, around(50, 5, 0.9), look, (0.92, 0.96, 1.0))
    area_light(scene, "rim", 35.0, 0.4, look + Vector((0.0, 0.7, 0.45)), look)

    world = bpy.data.worlds.new("grey")
    bg = next(n for n in node_tree(world, enable=True).nodes if n.type == "BACKGROUND")
    bg.inputs["Color"].default_value = (0.18, 0.18, 0.18, 1)
    bg.inputs["Strength"].default_value = 1.0
    scene.world = world

    r = scene.render
    r.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = a.samples
    scene.cycles.use_adaptive_sampling = True
    scene.cycles.max_bounces = 3
    scene.cycles.diffuse_bounces = 2
    scene.cycles.glossy_bounces = 1
    scene.cycles.transmission_bounces = 0
    scene.cycles.transparent_max_bounces = 0
    scene.cycles.caustics_reflective = scene.cycles.caustics_refractive = False
    try:
        scene.cycles.use_denoising = True
        scene.cycles.denoiser = "OPENIMAGEDENOISE"
    except (AttributeError, TypeError):  # a Cycles built without OpenImageDenoise (Debian's)
        scene.cycles.use_denoising = False
    # subsurface scattering speckles at these few samples unless the render is denoised
    skin_tuning(mat, subsurface=scene.cycles.use_denoising)
    r.resolution_x = r.resolution_y = a.size
    r.resolution_percentage = 100
    r.film_transparent = False
    scene.view_settings.view_transform = "Filmic"
    scene.view_settings.look = "Medium Contrast"
    im = r.image_settings
    im.file_format = "PNG"
    im.color_mode = "RGB"
    im.color_depth = "8"
    out = os.path.abspath(a.out)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    r.filepath = out
    t1 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    t2 = time.perf_counter()
    sss = ", subsurface" if scene.cycles.use_denoising else ""
    print(f"render_face: wrote {out} ({a.size} px, {a.samples} samples, {a.view}, material "
          f"{how}{sss}, render {t2 - t1:.2f} s, total {t2 - t0:.2f} s)")


main()
