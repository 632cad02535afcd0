"""Render the add-on's head (Output: Head) of the example in Cycles, front and 3/4 (not a test:
a picture to look at; run_scenario.py runs it like a scenario):

    python blender_tests/run_scenario.py --blender bpy-4.5 --exe VENV/bin/python \\
        --zip build/facesketch-extension.zip blender_tests/render_addon_head.py

Writes $FACESKETCH_HEAD_RENDER (default /tmp/head_blender)_front.png and _34.png;
FACESKETCH_HEAD_RENDER_SIZE (default 512) and _SAMPLES (default 24).
"""

import math
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
from mathutils import Vector  # noqa: E402
from fs_addon_util import Checks, install_addon, reconstruct_example  # noqa: E402

OUT = os.environ.get("FACESKETCH_HEAD_RENDER", "/tmp/head_blender")
SIZE = int(os.environ.get("FACESKETCH_HEAD_RENDER_SIZE", "512"))
SAMPLES = int(os.environ.get("FACESKETCH_HEAD_RENDER_SAMPLES", "24"))
#: >1: a close-up of the eyes (to check the brow and lash cards and the eyes in the sockets)
ZOOM = float(os.environ.get("FACESKETCH_HEAD_RENDER_ZOOM", "1"))

c = Checks("render head")
tmp, fs = install_addon(texture_size=1024)
scene = bpy.context.scene
scene.facesketch.output = 'HEAD'
reconstruct_example(c)
head = bpy.data.objects["FaceSketch Head"]
keep = {head} | set(head.children)
for o in scene.objects:
    if o not in keep:
        o.hide_render = True

corners = [o.matrix_world @ Vector(v) for o in [head] for v in o.bound_box]
lo = Vector([min(p[i] for p in corners) for i in range(3)])
hi = Vector([max(p[i] for p in corners) for i in range(3)])
centre = (lo + hi) / 2
height = hi.z - lo.z


def area_light(name, energy, size, location, target, color=(1, 1, 1)):
    data = bpy.data.lights.new(name, "AREA")
    data.energy, data.size, data.color = energy, size, color
    lamp = bpy.data.objects.new(name, data)
    scene.collection.objects.link(lamp)
    lamp.location = location
    lamp.rotation_euler = (target - Vector(location)).to_track_quat("-Z", "Y").to_euler()
    return lamp


world = bpy.data.worlds.new("grey")
nt = fs.blender_data.node_tree(world, enable=True)
bg = next(n for n in nt.nodes if n.type == "BACKGROUND")
bg.inputs["Color"].default_value = (0.18, 0.18, 0.18, 1)
scene.world = world
r = scene.render
r.engine = "CYCLES"
cy = scene.cycles
cy.device = "CPU"
cy.samples = SAMPLES
cy.max_bounces = 6
cy.transparent_max_bounces = 16   # the eyebrow and lash cards, the cornea
cy.caustics_reflective = cy.caustics_refractive = False
try:
    cy.use_denoising = True
    cy.denoiser = "OPENIMAGEDENOISE"
except (AttributeError, TypeError):
    cy.use_denoising = False
r.resolution_x = r.resolution_y = SIZE
r.resolution_percentage = 100
scene.view_settings.view_transform = "Filmic" if "Filmic" in [
    e.identifier for e in scene.view_settings.bl_rna.properties["view_transform"].enum_items] \
    else "AgX"
cam_data = bpy.data.cameras.new("portrait")
cam_data.lens, cam_data.sensor_width, cam_data.clip_start = 85.0, 36.0, 0.01
cam = bpy.data.objects.new("portrait", cam_data)
scene.collection.objects.link(cam)
scene.camera = cam
fov = 2 * math.atan(18.0 / 85.0)
lights = []
for view, yaw_deg in (("front", 0.0), ("34", 35.0)):
    for lamp in lights:
        bpy.data.objects.remove(lamp)
    yaw = math.radians(yaw_deg)
    look = Vector((centre.x, centre.y, centre.z + (0.02 if ZOOM <= 1 else 0.1) * height))
    dist = height * 1.15 / 2 / math.tan(fov / 2) / ZOOM
    direction = Vector((math.sin(yaw), -math.cos(yaw), 0.0))
    cam.location = look + direction * dist
    cam.rotation_euler = (look - cam.location).to_track_quat("-Z", "Y").to_euler()

    def around(deg, elev, rr):
        ang = yaw + math.radians(deg)
        return look + Vector((math.sin(ang) * math.cos(math.radians(elev)),
                              -math.cos(ang) * math.cos(math.radians(elev)),
                              math.sin(math.radians(elev)))) * rr

    lights = [area_light("key", 80.0, 0.6, around(-40, 30, 1.0), look, (1.0, 0.97, 0.92)),
              area_light("fill", 30.0, 0.9, around(50, 5, 1.0), look, (0.92, 0.96, 1.0)),
              area_light("rim", 45.0, 0.4, look + Vector((0.0, 0.8, 0.5)), look)]
    r.filepath = f"{OUT}_{view}.png"
    bpy.ops.render.render(write_still=True)
    c.check(Path(r.filepath).is_file(), f"no {r.filepath}")
    print(f"wrote {r.filepath}", flush=True)
c.finish()
