"""Render a face OBJ as a pen-sketch line drawing (runs inside Blender).

    blender --background --factory-startup --python-exit-code 1 \
        --python tools/blender/render_sketch.py -- \
        --obj FACE.obj --out SKETCH.png --size 1024 --distance-mm 650 --focal-px 2329.6 \
        [--landmark-vertices IDS.json --landmarks-out LANDMARKS.json] [--grayscale]

The OBJ is in the model frame (mm, +Y up, face toward +Z). It is imported into Blender's Z-up,
face-toward -Y frame, (x, y, z)_model -> (x, -z, y)_blender, scaled mm -> m. A perspective
camera sits on the face's viewing axis, D mm in front of the model origin, looking at it; the
sensor and lens are set so the focal length is exactly F pixels and the principal point is the
image centre. The fill is pure white (a white emission material on a white world, Standard view
transform) and Freestyle draws the silhouette, border, crease and contour edges in black.

With --landmarks-out the listed template vertices (a JSON list of 83 vertex ids) are projected
with the same camera (bpy_extras.object_utils.world_to_camera_view) and written as a FaceSketch
landmark file (INTERFACE.md): pixels, origin top-left, y down.
"""

import argparse
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bpy  # noqa: E402
from fs_scene import MM, clear_scene, import_obj  # noqa: E402
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Vector



def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    p = argparse.ArgumentParser(prog="render_sketch.py")
    p.add_argument("--obj", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--size", type=int, default=1024)
    p.add_argument("--distance-mm", type=float, required=True)
    p.add_argument("--focal-px", type=float, required=True)
    p.add_argument("--line-px", type=float, default=2.0, help="Freestyle line thickness in pixels")
    p.add_argument("--crease-deg", type=float, default=140.0, help="Freestyle crease angle")
    p.add_argument("--smooth-px", type=float, default=8.0,
                   help="Bezier smoothing error of the strokes in pixels (0: none)")
    p.add_argument("--grayscale", action="store_true", help="write an 8-bit grayscale PNG")
    p.add_argument("--mark-loops", help="JSON file: closed loops of vertex ids (e.g. the lip "
                   "border and brow outlines) drawn as lines along the mesh's shortest edge paths")
    p.add_argument("--landmark-vertices", help="JSON file: list of the 83 template vertex ids")
    p.add_argument("--landmarks-out", help="write the projected landmarks to this file")
    a = p.parse_args(argv)
    if bool(a.landmark_vertices) != bool(a.landmarks_out):
        p.error("--landmark-vertices and --landmarks-out go together")
    return a


def read_obj_vertices(path):
    """The OBJ's own vertex list (model frame, mm), to check the importer kept the order."""
    verts = []
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.startswith("v "):
                _, x, y, z = line.split()[:4]
                verts.append((float(x), float(y), float(z)))
    return verts


def check_vertex_order(obj, src):
    me = obj.data
    if len(me.vertices) != len(src):
        raise RuntimeError(f"importer changed the vertex count: {len(me.vertices)} != {len(src)}")
    worst = 0.0
    for v, (x, y, z) in zip(me.vertices, src):
        e = (Vector((x * MM, -z * MM, y * MM)) - v.co).length
        worst = max(worst, e)
    if worst > 1e-6:
        raise RuntimeError(f"importer changed the vertex order or frame (max {worst / MM:.4f} mm)")
    return worst / MM


def mark_loops(obj, loops):
    """Mark the shortest edge path between consecutive ids of each closed loop (Freestyle marks)."""
    import heapq

    me = obj.data
    adj = [[] for _ in me.vertices]
    edge_of = {}
    for e in me.edges:
        a, b = e.vertices
        w = (me.vertices[a].co - me.vertices[b].co).length
        adj[a].append((b, w))
        adj[b].append((a, w))
        edge_of[(min(a, b), max(a, b))] = e

    def path(s, t):
        dist = {s: 0.0}
        prev = {}
        heap = [(0.0, s)]
        while heap:
            d, u = heapq.heappop(heap)
            if u == t:
                break
            if d > dist[u]:
                continue
            for v, w in adj[u]:
                nd = d + w
                if nd < dist.get(v, math.inf):
                    dist[v] = nd
                    prev[v] = u
                    heapq.heappush(heap, (nd, v))
        if t not in dist:
            raise RuntimeError(f"no edge path between vertices {s} and {t}")
        out = [t]
        while out[-1] != s:
            out.append(prev[out[-1]])
        return out[::-1]

    count = 0
    for loop in loops:
        closed = loop.get("closed", True) if isinstance(loop, dict) else True
        ids = [int(i) for i in (loop["vertices"] if isinstance(loop, dict) else loop)]
        pairs = list(zip(ids, ids[1:] + ids[:1])) if closed else list(zip(ids, ids[1:]))
        for s, t in pairs:
            p = path(s, t)
            for a, b in zip(p, p[1:]):
                edge_of[(min(a, b), max(a, b))].use_freestyle_mark = True
                count += 1
    return count


def white_material(obj):
    mat = bpy.data.materials.new("sketch_white")
    mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs["Color"].default_value = (1, 1, 1, 1)
    em.inputs["Strength"].default_value = 1.0
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(em.outputs["Emission"], out.inputs["Surface"])
    obj.data.materials.clear()
    obj.data.materials.append(mat)


def white_world(scene):
    world = bpy.data.worlds.new("sketch_world")
    world.use_nodes = True
    bg = world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (1, 1, 1, 1)
    bg.inputs["Strength"].default_value = 1.0
    scene.world = world


def add_camera(scene, size, distance_mm, focal_px):
    cam_data = bpy.data.cameras.new("sketch_camera")
    cam_data.type = "PERSP"
    cam_data.sensor_fit = "HORIZONTAL"
    cam_data.sensor_width = 36.0
    cam_data.lens = focal_px * cam_data.sensor_width / size
    cam_data.shift_x = cam_data.shift_y = 0.0
    cam_data.clip_start = 0.01
    cam_data.clip_end = 100.0
    cam = bpy.data.objects.new("sketch_camera", cam_data)
    scene.collection.objects.link(cam)
    # model +Z (towards the viewer) is Blender -Y: the camera sits at (0, -D, 0) looking along +Y,
    # with its up axis along +Z.
    cam.location = (0.0, -distance_mm * MM, 0.0)
    cam.rotation_euler = (math.radians(90.0), 0.0, 0.0)
    scene.camera = cam
    return cam


def setup_render(scene, size, line_px, crease_deg, smooth_px):
    r = scene.render
    r.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 1
    scene.cycles.use_denoising = False
    scene.cycles.max_bounces = 0
    r.resolution_x = r.resolution_y = size
    r.resolution_percentage = 100
    r.pixel_aspect_x = r.pixel_aspect_y = 1.0
    r.film_transparent = False
    r.use_freestyle = True
    r.line_thickness_mode = "ABSOLUTE"
    r.line_thickness = 1.0
    vs = scene.view_settings
    vs.view_transform = "Standard"
    vs.look = "None"
    vs.exposure = 0.0
    vs.gamma = 1.0
    scene.display_settings.display_device = "sRGB"

    vl = scene.view_layers[0]
    fs = vl.freestyle_settings
    fs.mode = "EDITOR"
    fs.crease_angle = math.radians(crease_deg)
    fs.use_culling = False
    fs.use_smoothness = True
    ls = fs.linesets[0] if len(fs.linesets) else fs.linesets.new("sketch")
    ls.select_by_visibility = True
    ls.visibility = "VISIBLE"
    ls.select_by_edge_types = True
    ls.select_silhouette = True
    ls.select_border = True
    ls.select_crease = True
    ls.select_contour = True
    ls.select_external_contour = False
    ls.select_suggestive_contour = False
    ls.select_ridge_valley = False
    ls.select_material_boundary = False
    ls.select_edge_mark = True
    lsty = ls.linestyle
    lsty.color = (0.0, 0.0, 0.0)
    lsty.alpha = 1.0
    lsty.thickness = line_px
    lsty.thickness_position = "CENTER"
    lsty.caps = "ROUND"
    lsty.chaining = "PLAIN"
    lsty.use_same_object = True
    # smooth the polyline strokes of the coarse mesh (marked feature paths zigzag otherwise)
    geo = lsty.geometry_modifiers.new("smooth", "BEZIER_CURVE")
    geo.error = smooth_px
    # a light pen taper at the stroke ends
    mod = lsty.thickness_modifiers.new("taper", "ALONG_STROKE")
    mod.mapping = "CURVE"
    mod.blend = "MULTIPLY"
    mod.value_min = 0.45
    mod.value_max = 1.0
    curve = mod.curve
    pts = curve.curves[0].points
    pts[0].location = (0.0, 0.0)
    pts[1].location = (1.0, 0.0)
    pts.new(0.12, 1.0)
    pts.new(0.88, 1.0)
    curve.update()


def project_landmarks(scene, cam, obj, ids, size):
    me = obj.data
    mw = obj.matrix_world
    pts = []
    for i in ids:
        co = mw @ me.vertices[i].co
        ndc = world_to_camera_view(scene, cam, co)  # x, y in 0..1 from bottom-left; z = depth
        if ndc.z <= 0:
            raise RuntimeError(f"landmark vertex {i} is behind the camera")
        pts.append([ndc.x * size, (1.0 - ndc.y) * size])
    return pts


def main():
    a = parse_args()
    t0 = time.perf_counter()
    clear_scene()
    scene = bpy.context.scene
    src = read_obj_vertices(a.obj)
    obj = import_obj(os.path.abspath(a.obj), validate=False)
    err = check_vertex_order(obj, src)
    if a.mark_loops:
        with open(a.mark_loops, encoding="utf-8") as f:
            n = mark_loops(obj, json.load(f))
        print(f"render_sketch: marked {n} feature edges")
    white_material(obj)
    white_world(scene)
    cam = add_camera(scene, a.size, a.distance_mm, a.focal_px)
    setup_render(scene, a.size, a.line_px, a.crease_deg, a.smooth_px)

    out = os.path.abspath(a.out)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    im = scene.render.image_settings
    im.file_format = "PNG"
    im.color_mode = "BW" if a.grayscale else "RGB"
    im.color_depth = "8"
    im.compression = 100
    scene.render.filepath = out
    t1 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    t2 = time.perf_counter()
    print(f"render_sketch: wrote {out} ({a.size} px, lens {cam.data.lens:.4f} mm on "
          f"{cam.data.sensor_width} mm sensor, import check {err:.2e} mm, "
          f"render {t2 - t1:.2f} s, total {t2 - t0:.2f} s)")

    if a.landmarks_out:
        with open(a.landmark_vertices, encoding="utf-8") as f:
            ids = [int(i) for i in json.load(f)]
        if len(ids) != 83:
            raise RuntimeError(f"{a.landmark_vertices}: expected 83 vertex ids, got {len(ids)}")
        pts = project_landmarks(scene, cam, obj, ids, a.size)
        doc = {"format": "facesketch.landmarks", "version": 1,
               "image": {"width": a.size, "height": a.size, "path": os.path.basename(out)},
               "camera": {"model": "perspective", "focal_length_px": float(a.focal_px),
                          "principal_point": [a.size / 2.0, a.size / 2.0]},
               "points": [[round(x, 3), round(y, 3)] for x, y in pts]}
        lo = os.path.abspath(a.landmarks_out)
        os.makedirs(os.path.dirname(lo), exist_ok=True)
        tmp = lo + ".tmp"
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=1)
            f.write("\n")
        os.replace(tmp, lo)
        print(f"render_sketch: wrote {lo} (83 landmarks)")


main()
