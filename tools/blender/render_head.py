"""Render a head output (``reconstruct --output head``) in Cycles (CPU): the head with its parts,
in several views and expressions, in one Blender run (runs inside Blender).

    blender --background --factory-startup --python-exit-code 1 \
        --python tools/blender/render_head.py -- \
        --dir HEAD_DIR --out PREFIX [--views front,three_quarter,smile,blink,jawOpen] \
        [--size 384] [--samples 24]

HEAD_DIR holds head.obj (+ .mtl, texture), parts/*.obj and expressions.npz (names, deltas
[57, V, 3] mm in head.obj's vertex order). Each view writes PREFIX_<view>.png:

* ``front``, ``three_quarter``: the neutral head, straight on and turned 35 degrees;
* ``smile`` (mouthSmile_L + mouthSmile_R), ``blink`` (eyeBlink_L + eyeBlink_R),
  ``jawOpen``: front views with those expressions at weight 1, applied as shape keys made from
  expressions.npz (basis + delta, in Blender's frame). The parts take theirs from
  parts/expressions.npz (the lashes close with the lids, the lower teeth and the tongue follow
  the jaw); without it the eyebrows and eyelashes follow the head's deltas (inverse-distance
  mean of their 4 nearest head vertices) and the eyes, teeth and tongue stay.

Only the head is rendered, not face.obj (the head's face region is the face: both would
z-fight). The OBJs are in the model frame (mm, +Y up, facing +Z), imported into Blender's Z-up,
facing -Y frame (fs_scene.import_obj). Materials are built here: the skin as in render_face.py
(soft dielectric, subsurface only when the render is denoised), the parts textured from their
map_Kd, the alpha cards (eyes' cornea, brows, lashes) with the PNG's alpha. A soft key/fill/rim
area-light rig follows the camera, a neutral grey background.
"""

import argparse
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_scene import MM, bsdf_input, clear_scene, node_tree, principled  # noqa: E402
from fs_scene import area_light, mtl_maps, set_subsurface  # noqa: E402
from mathutils import Vector  # noqa: E402

#: the expressions of the expression views (ARKit names at weight 1)
EXPRESSIONS = {"smile": ("mouthSmile_L", "mouthSmile_R"),
               "blink": ("eyeBlink_L", "eyeBlink_R"),
               "jawOpen": ("jawOpen",)}
VIEWS = ("front", "three_quarter") + tuple(EXPRESSIONS)
PARTS = ("eyes", "eyebrows", "eyelashes", "teeth", "tongue")
#: the parts that follow the head's expression deltas (the lashes close with the lids)
FOLLOW = ("eyebrows", "eyelashes")
#: Principled settings per part (as the add-on's blender_head.PART_SHADING)
PART_SHADING = {
    "eyes": {"Roughness": 0.08, "Specular": 0.5},
    "eyebrows": {"Roughness": 0.7, "Specular": 0.2},
    "eyelashes": {"Roughness": 0.6, "Specular": 0.2},
    "teeth": {"Roughness": 0.3, "Specular": 0.4},
    "tongue": {"Roughness": 0.4, "Specular": 0.4},
}
#: subsurface radius scale of the skin (m), as render_face.py
SKIN_SSS_SCALE_M = 0.004


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    p = argparse.ArgumentParser(prog="render_head.py")
    p.add_argument("--dir", required=True)
    p.add_argument("--out", required=True, help="prefix: writes PREFIX_<view>.png")
    p.add_argument("--views", default=",".join(VIEWS))
    p.add_argument("--size", type=int, default=384)
    p.add_argument("--samples", type=int, default=24)
    a = p.parse_args(argv)
    a.views = [v for v in a.views.split(",") if v]
    bad = [v for v in a.views if v not in VIEWS]
    if bad:
        p.error(f"unknown views {bad} (choose from {', '.join(VIEWS)})")
    return a


def obj_vertices_mm(path):
    """The OBJ's ``v`` lines (model frame, mm) in file order."""
    rows = []
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.startswith("v "):
                rows.append(line.split()[1:4])
    return np.asarray(rows, np.float64)


def to_blender(mm):
    """Model frame (mm, +Y up, facing +Z) -> Blender (m, Z up, facing -Y): (x, -z, y) / 1000."""
    mm = np.asarray(mm, np.float64)
    return np.stack([mm[..., 0], -mm[..., 2], mm[..., 1]], axis=-1) * MM


def material(name, tex_path, alpha, shading, skin, subsurface):
    mat = bpy.data.materials.new(name)
    nt = node_tree(mat, enable=True)
    bsdf = principled(nt)
    if bsdf is None:
        bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
        out = next((n for n in nt.nodes if n.type == "OUTPUT_MATERIAL"), None) or \
            nt.nodes.new("ShaderNodeOutputMaterial")
        nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    if tex_path:
        img = nt.nodes.new("ShaderNodeTexImage")
        img.image = bpy.data.images.load(tex_path, check_existing=True)
        img.interpolation = "Linear"
        nt.links.new(img.outputs["Color"], bsdf.inputs["Base Color"])
        if alpha:
            img.image.alpha_mode = "STRAIGHT"
            nt.links.new(img.outputs["Alpha"], bsdf.inputs["Alpha"])
    else:
        bsdf.inputs["Base Color"].default_value = (0.8, 0.65, 0.55, 1.0)
    bsdf_input(bsdf, "Metallic").default_value = 0.0
    for sock in ("Coat", "Sheen", "Transmission"):
        bsdf_input(bsdf, sock).default_value = 0.0
    if skin:
        bsdf_input(bsdf, "Roughness").default_value = 0.5
        bsdf_input(bsdf, "Specular").default_value = 0.35
        set_subsurface(bsdf, SKIN_SSS_SCALE_M if subsurface else 0.0)
    else:
        set_subsurface(bsdf, 0.0)
        for sock, value in shading.items():
            bsdf_input(bsdf, sock).default_value = value
    return mat


def import_part(path, name):
    """Import one OBJ as fs_scene.import_obj does (transform baked, smooth) beside the meshes
    already imported, and name it."""
    before = set(bpy.data.objects)
    bpy.ops.wm.obj_import(filepath=path, forward_axis="NEGATIVE_Z", up_axis="Y",
                          global_scale=MM, validate_meshes=False)
    new = [o for o in bpy.data.objects if o not in before and o.type == "MESH"]
    if len(new) != 1:
        raise RuntimeError(f"{path}: expected one mesh object, got {len(new)}")
    obj = new[0]
    for o in bpy.context.scene.objects:
        o.select_set(o == obj)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.transform_apply(location=True, rotation=True, scale=True)
    me = obj.data
    me.polygons.foreach_set("use_smooth", [True] * len(me.polygons))
    me.update()
    obj.name = name
    return obj


def add_keys(obj, names, deltas_b, basis_b):
    """Shape keys ``names`` on ``obj``: basis + delta (both in Blender's frame, [n, V, 3])."""
    obj.shape_key_add(name="Basis", from_mix=False)
    for n, d in zip(names, deltas_b):
        kb = obj.shape_key_add(name=n, from_mix=False)
        kb.data.foreach_set("co", (basis_b + d).astype(np.float32).ravel())
        kb.value = 0.0
    obj.data.update()


def main():
    a = parse_args()
    t0 = time.perf_counter()
    clear_scene()
    scene = bpy.context.scene
    folder = os.path.abspath(a.dir)
    head_path = os.path.join(folder, "head.obj")

    # ---- the head (its vertex order is expressions.npz's)
    head = import_part(head_path, "head")
    n = len(head.data.vertices)
    want = to_blender(obj_vertices_mm(head_path))
    got = np.empty(n * 3, np.float32)
    head.data.vertices.foreach_get("co", got)
    if len(want) != n or np.abs(got.reshape(-1, 3) - want).max() > 1e-5:
        raise RuntimeError(f"{head_path}: the import changed the vertex order "
                           "(expressions.npz would not apply)")
    basis = got.reshape(-1, 3).astype(np.float64)

    parts = {}
    for kind in PARTS:
        p = os.path.join(folder, "parts", f"{kind}.obj")
        if os.path.isfile(p):
            parts[kind] = (import_part(p, kind), p)
        else:
            print(f"render_head: no {p} (rendered without it)")

    # ---- the expressions used by the views, as shape keys
    needed = sorted({e for v in a.views for e in EXPRESSIONS.get(v, ())})
    if needed:
        npz = np.load(os.path.join(folder, "expressions.npz"))
        names = [str(x) for x in npz["names"]]
        missing = [e for e in needed if e not in names]
        if missing:
            raise RuntimeError(f"expressions.npz has no {missing}")
        deltas = np.asarray(npz["deltas"], np.float64)[[names.index(e) for e in needed]]
        if deltas.shape[1] != n:
            raise RuntimeError(f"expressions.npz: {deltas.shape[1]} vertices, head.obj {n}")
        # mm model-frame deltas -> Blender's frame (a linear map: same as the positions')
        deltas_b = to_blender(deltas)
        add_keys(head, needed, deltas_b, basis)
        part_npz = os.path.join(folder, "parts", "expressions.npz")
        pz = np.load(part_npz) if os.path.isfile(part_npz) else None
        for kind in (PARTS if pz is not None else FOLLOW):
            if kind not in parts:
                continue
            pobj = parts[kind][0]
            pv = np.empty(len(pobj.data.vertices) * 3, np.float32)
            pobj.data.vertices.foreach_get("co", pv)
            pv = pv.reshape(-1, 3).astype(np.float64)
            if pz is not None and kind in pz.files and [str(x) for x in pz["names"]] == names \
                    and pz[kind].shape[1] == len(pv):
                # the CLI's parts/expressions.npz (the proxy rule on the head's deltas)
                sel = [names.index(e) for e in needed]
                add_keys(pobj, needed, to_blender(np.asarray(pz[kind], np.float64)[sel]), pv)
                continue
            d2 = ((pv[:, None, :] - basis[None, :, :]) ** 2).sum(-1)
            nn = np.argsort(d2, axis=1)[:, :4]
            w = 1.0 / (np.sqrt(np.take_along_axis(d2, nn, 1)) + 1e-4)
            w /= w.sum(1, keepdims=True)
            pd = (deltas_b[:, nn, :] * w[None, :, :, None]).sum(2)
            add_keys(pobj, needed, pd, pv)

    # ---- render settings (before the materials: subsurface needs the denoiser)
    r = scene.render
    r.engine = "CYCLES"
    cy = scene.cycles
    cy.device = "CPU"
    cy.samples = a.samples
    cy.use_adaptive_sampling = True
    cy.max_bounces = 4
    cy.diffuse_bounces = 2
    cy.glossy_bounces = 1
    cy.transmission_bounces = 0
    cy.transparent_max_bounces = 12   # the brow and lash cards, the cornea
    cy.caustics_reflective = cy.caustics_refractive = False
    try:
        cy.use_denoising = True
        cy.denoiser = "OPENIMAGEDENOISE"
    except (AttributeError, TypeError):  # a Cycles built without OpenImageDenoise (Debian's)
        cy.use_denoising = False
    r.resolution_x = r.resolution_y = a.size
    r.resolution_percentage = 100
    r.film_transparent = False
    for transform, look in (("Filmic", "Medium Contrast"), ("AgX", "AgX - Medium Contrast")):
        try:  # Filmic (Blender < 4.0, and 4.x's legacy name) or AgX
            scene.view_settings.view_transform = transform
        except TypeError:
            continue
        try:
            scene.view_settings.look = look
        except TypeError:
            pass
        break
    im = r.image_settings
    im.file_format = "PNG"
    im.color_mode = "RGB"
    im.color_depth = "8"

    # ---- materials
    kd, _alpha = mtl_maps(head_path)
    skin = material("head_skin", kd, False, {}, True, cy.use_denoising)
    head.data.materials.clear()
    head.data.materials.append(skin)
    for kind, (pobj, p) in parts.items():
        kd, alpha = mtl_maps(p)
        mat = material(f"part_{kind}", kd, alpha, PART_SHADING[kind], False, False)
        pobj.data.materials.clear()
        pobj.data.materials.append(mat)

    # ---- camera and lights
    corners = [head.matrix_world @ Vector(c) for c in head.bound_box]
    lo = Vector([min(c[i] for c in corners) for i in range(3)])
    hi = Vector([max(c[i] for c in corners) for i in range(3)])
    height = hi.z - lo.z
    cam_data = bpy.data.cameras.new("portrait")
    cam_data.lens = 85.0
    cam_data.sensor_width = 36.0
    cam_data.sensor_fit = "HORIZONTAL"
    cam_data.clip_start = 0.01
    cam = bpy.data.objects.new("portrait", cam_data)
    scene.collection.objects.link(cam)
    scene.camera = cam
    fov = 2 * math.atan(cam_data.sensor_width / 2 / cam_data.lens)
    world = bpy.data.worlds.new("grey")
    bg = next(nd for nd in node_tree(world, enable=True).nodes if nd.type == "BACKGROUND")
    bg.inputs["Color"].default_value = (0.18, 0.18, 0.18, 1)
    bg.inputs["Strength"].default_value = 1.0
    scene.world = world

    out_prefix = os.path.abspath(a.out)
    os.makedirs(os.path.dirname(out_prefix), exist_ok=True)
    keyed = [head] + [parts[k][0] for k in PARTS if k in parts]
    lights = []
    t1 = time.perf_counter()
    times = []
    for view in a.views:
        on = set(EXPRESSIONS.get(view, ()))
        for obj in keyed:
            if obj.data.shape_keys is not None:
                for kb in obj.data.shape_keys.key_blocks[1:]:
                    kb.value = 1.0 if kb.name in on else 0.0
        for lamp in lights:
            bpy.data.objects.remove(lamp, do_unlink=True)
        yaw = math.radians(35.0 if view == "three_quarter" else 0.0)
        # the head from the crown to the chin (the neck below it is cut off at the frame's edge)
        look = Vector(((lo.x + hi.x) / 2, (lo.y + hi.y) / 2, hi.z - 0.40 * height))
        extent = 0.80 * height
        dist = extent / 2 / math.tan(fov / 2) + (hi.y - lo.y) * 0.5
        direction = Vector((math.sin(yaw), -math.cos(yaw), 0.0))
        cam.location = look + direction * dist
        cam.rotation_euler = (look - cam.location).to_track_quat("-Z", "Y").to_euler()

        def around(deg, elev, rr, yaw=yaw, look=look):
            ang = yaw + math.radians(deg)
            return look + Vector((math.sin(ang) * math.cos(math.radians(elev)),
                                  -math.cos(ang) * math.cos(math.radians(elev)),
                                  math.sin(math.radians(elev)))) * rr

        lights = [area_light(scene, "key", 50.0, 0.7, around(-40, 30, 1.0), look,
                             (1.0, 0.97, 0.92)),
                  area_light(scene, "fill", 18.0, 1.0, around(50, 5, 1.0), look,
                             (0.92, 0.96, 1.0)),
                  area_light(scene, "rim", 35.0, 0.5, look + Vector((0.0, 0.8, 0.5)), look)]
        r.filepath = f"{out_prefix}_{view}.png"
        ts = time.perf_counter()
        bpy.ops.render.render(write_still=True)
        times.append(time.perf_counter() - ts)
        if not os.path.isfile(r.filepath):
            raise RuntimeError(f"no {r.filepath}")
    t2 = time.perf_counter()
    print(f"render_head: wrote {out_prefix}_{{{','.join(a.views)}}}.png ({a.size} px, "
          f"{a.samples} samples, parts {','.join(parts)}, denoise {cy.use_denoising}, renders "
          f"{' '.join(f'{x:.1f}' for x in times)} s, setup {t1 - t0:.1f} s, "
          f"total {t2 - t0:.1f} s)")


main()
