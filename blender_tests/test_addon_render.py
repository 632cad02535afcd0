"""Blender scenario: the add-on's result renders headlessly (Cycles CPU, 128x128, 4 samples) and
the face is visible: enough non-background pixels inside the face's projected box."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from bpy_extras.object_utils import world_to_camera_view  # noqa: E402
from mathutils import Vector  # noqa: E402
from fs_addon_util import Checks, install_addon, reconstruct_example  # noqa: E402

c = Checks("addon render")
tmp, facesketch = install_addon()
scene = bpy.context.scene
reconstruct_example(c)
face = bpy.data.objects["FaceSketch Face"]
for o in list(scene.objects):  # only the face and what we add below
    if o != face:
        o.hide_render = True

bb = [face.matrix_world @ Vector(v) for v in face.bound_box]
centre = sum(bb, Vector()) / 8.0
height = max(v.z for v in bb) - min(v.z for v in bb)
cam_data = bpy.data.cameras.new("cam")
cam_data.type = 'ORTHO'
cam_data.ortho_scale = 1.6 * height
cam = bpy.data.objects.new("cam", cam_data)
scene.collection.objects.link(cam)
cam.location = centre + Vector((0.0, -1.0, 0.0))
cam.rotation_euler = (np.pi / 2, 0.0, 0.0)
scene.camera = cam
light_data = bpy.data.lights.new("key", 'SUN')
light_data.energy = 3.0
light = bpy.data.objects.new("key", light_data)
light.rotation_euler = (np.radians(60), 0.0, np.radians(-20))
scene.collection.objects.link(light)
world = bpy.data.worlds.new("bg")
world.use_nodes = True
world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
scene.world = world
scene.render.engine = 'CYCLES'
scene.cycles.device = 'CPU'
scene.cycles.samples = 4
scene.cycles.use_denoising = False
scene.render.resolution_x = scene.render.resolution_y = 128
scene.render.resolution_percentage = 100
scene.render.film_transparent = False
out = tmp / "render.png"
scene.render.filepath = str(out)
bpy.ops.render.render(write_still=True)
c.check(out.is_file(), "no render written")
img = bpy.data.images.load(str(out))
w, h = img.size
px = np.empty(w * h * 4, np.float32)
img.pixels.foreach_get(px)
rgb = px.reshape(h, w, 4)[..., :3]
lit = rgb.max(axis=2) > 0.03
# expected area: the face's bounding box projected into the camera
pts = [world_to_camera_view(scene, cam, v) for v in bb]
x0, x1 = int(min(p.x for p in pts) * w), int(np.ceil(max(p.x for p in pts) * w))
y0, y1 = int(min(p.y for p in pts) * h), int(np.ceil(max(p.y for p in pts) * h))
inside = lit[max(y0, 0):y1, max(x0, 0):x1].mean()
outside = (lit.sum() - lit[max(y0, 0):y1, max(x0, 0):x1].sum()) / max(1, lit.size - (y1 - y0) * (x1 - x0))
print(f"render {w}x{h}: face box x {x0}..{x1}, y {y0}..{y1}; lit inside {inside:.2f}, outside {outside:.3f}; "
      f"mean colour {rgb[lit].mean(axis=0) if lit.any() else None}")
c.check(inside > 0.5, f"the face covers only {inside:.2f} of its box")
c.check(outside < 0.02, f"{outside:.3f} of the pixels outside the face box are not background")
c.finish()
