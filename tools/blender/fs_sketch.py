"""Pen-sketch line drawing of a face mesh: the pieces shared by render_sketch.py (one face) and
render_sketches.py (a batch in one process). Runs inside Blender.

The drawing: a white emission material on a white world (Standard view transform), so Cycles
renders pure white, and Freestyle draws the visible silhouette, border, crease and contour edges
plus the edge-marked feature paths (brows, lip border) in black, ``line_px`` wide, Bezier
smoothed with an error of ``smooth_px`` pixels, with a light pen taper at the stroke ends.

The camera is perspective, on the face's viewing axis D mm in front of the model origin, with
the sensor and lens set so the focal length is exactly F pixels and the principal point is the
image centre. Model frame (mm, +Y up, face toward +Z) -> Blender (m, Z up, face toward -Y):
(x, y, z) -> (x, -z, y) * 0.001 (fs_scene.import_obj).
"""

from __future__ import annotations

import heapq
import json
import math
import os

import bpy
import numpy as np
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Matrix

from fs_scene import MM, node_tree

#: Names of the data blocks this module creates.
MATERIAL_NAME = "sketch_white"
WORLD_NAME = "sketch_world"
CAMERA_NAME = "sketch_camera"
LINESET_NAME = "sketch"
#: Sensor width of the sketch camera (mm); the lens follows from the focal length in pixels.
SENSOR_WIDTH_MM = 36.0


def read_obj_vertices(path: str) -> list[tuple[float, float, float]]:
    """The OBJ's own vertex list (model frame, mm), to check the importer kept the order."""
    verts = []
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.startswith("v "):
                _, x, y, z = line.split()[:4]
                verts.append((float(x), float(y), float(z)))
    return verts


def check_vertex_order(obj, src) -> float:
    """Max distance (mm) between the imported vertices and the OBJ's own list mapped to the
    Blender frame; raises RuntimeError when the importer changed the count, order or frame."""
    me = obj.data
    if len(me.vertices) != len(src):
        raise RuntimeError(f"importer changed the vertex count: {len(me.vertices)} != {len(src)}")
    co = np.empty(len(me.vertices) * 3, np.float64)
    me.vertices.foreach_get("co", co)
    s = np.asarray(src, np.float64).reshape(-1, 3)
    expect = np.column_stack([s[:, 0], -s[:, 2], s[:, 1]]) * MM
    worst = float(np.linalg.norm(co.reshape(-1, 3) - expect, axis=1).max()) if len(s) else 0.0
    if worst > 1e-6:
        raise RuntimeError(f"importer changed the vertex order or frame (max {worst / MM:.4f} mm)")
    return worst / MM


def mark_loops(obj, loops) -> int:
    """Freestyle-mark the shortest edge path between consecutive ids of each loop.

    ``loops``: a list of ``{"vertices": [ids], "closed": bool}`` (closed by default) or of plain
    id lists (closed). Returns the number of edges marked."""
    me = obj.data
    adj = [[] for _ in me.vertices]
    edge_of = {}
    for e in me.edges:
        a, b = e.vertices
        w = (me.vertices[a].co - me.vertices[b].co).length
        adj[a].append((b, w))
        adj[b].append((a, w))
        edge_of[(min(a, b), max(a, b))] = e.index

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
    marked = []
    for loop in loops:
        closed = loop.get("closed", True) if isinstance(loop, dict) else True
        ids = [int(i) for i in (loop["vertices"] if isinstance(loop, dict) else loop)]
        pairs = list(zip(ids, ids[1:] + ids[:1])) if closed else list(zip(ids, ids[1:]))
        for s, t in pairs:
            p = path(s, t)
            for a, b in zip(p, p[1:]):
                marked.append(edge_of[(min(a, b), max(a, b))])
                count += 1
    set_freestyle_edge_marks(me, marked)
    return count


def set_freestyle_edge_marks(me, edge_ids) -> None:
    """Freestyle-mark the edges ``edge_ids`` of mesh ``me`` (the others keep their marks).
    Blender 5.0 moved the marks from ``MeshEdge.use_freestyle_mark`` to the boolean edge
    attribute ``freestyle_edge``."""
    if not edge_ids:
        return
    if "use_freestyle_mark" in bpy.types.MeshEdge.bl_rna.properties:
        for i in edge_ids:
            me.edges[i].use_freestyle_mark = True
        return
    attr = me.attributes.get("freestyle_edge")
    if attr is None:
        attr = me.attributes.new("freestyle_edge", "BOOLEAN", "EDGE")
    flags = np.zeros(len(me.edges), bool)
    attr.data.foreach_get("value", flags)
    flags[np.asarray(edge_ids, np.int64)] = True
    attr.data.foreach_set("value", flags)
    me.update()


def white_material(obj, mat=None):
    """Give ``obj`` a pure white emission material (``mat`` when given, else a new one);
    returns the material."""
    if mat is None:
        mat = bpy.data.materials.new(MATERIAL_NAME)
        nt = node_tree(mat, enable=True)
        nt.nodes.clear()
        em = nt.nodes.new("ShaderNodeEmission")
        em.inputs["Color"].default_value = (1, 1, 1, 1)
        em.inputs["Strength"].default_value = 1.0
        out = nt.nodes.new("ShaderNodeOutputMaterial")
        nt.links.new(em.outputs["Emission"], out.inputs["Surface"])
    obj.data.materials.clear()
    obj.data.materials.append(mat)
    return mat


def white_world(scene):
    """A pure white world background."""
    world = bpy.data.worlds.new(WORLD_NAME)
    bg = next(n for n in node_tree(world, enable=True).nodes if n.type == "BACKGROUND")
    bg.inputs["Color"].default_value = (1, 1, 1, 1)
    bg.inputs["Strength"].default_value = 1.0
    scene.world = world
    return world


def add_camera(scene, size: int, distance_mm: float, focal_px: float):
    """The sketch camera (see set_camera), linked to the scene and made the scene camera."""
    cam_data = bpy.data.cameras.new(CAMERA_NAME)
    cam_data.type = "PERSP"
    cam_data.sensor_fit = "HORIZONTAL"
    cam_data.sensor_width = SENSOR_WIDTH_MM
    cam_data.shift_x = cam_data.shift_y = 0.0
    cam_data.clip_start = 0.01
    cam_data.clip_end = 100.0
    cam = bpy.data.objects.new(CAMERA_NAME, cam_data)
    scene.collection.objects.link(cam)
    scene.camera = cam
    set_camera(cam, size, distance_mm, focal_px)
    return cam


def set_camera(cam, size: int, distance_mm: float, focal_px: float) -> None:
    """Focal length ``focal_px`` pixels for a ``size``-pixel-wide image, principal point at the
    image centre; the camera sits ``distance_mm`` in front of the model origin on the viewing
    axis. Model +Z (towards the viewer) is Blender -Y: the camera sits at (0, -D, 0) looking
    along +Y, with its up axis along +Z."""
    cam.data.lens = focal_px * cam.data.sensor_width / size
    cam.location = (0.0, -distance_mm * MM, 0.0)
    cam.rotation_euler = (math.radians(90.0), 0.0, 0.0)


def setup_render(scene, size: int, line_px: float, crease_deg: float, smooth_px: float):
    """Cycles (pure white fill) + Freestyle line set and line style; returns the line set.
    set_style() changes the per-drawing parameters afterwards."""
    r = scene.render
    r.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 1
    scene.cycles.use_denoising = False
    scene.cycles.max_bounces = 0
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
    fs.use_culling = False
    fs.use_smoothness = True
    ls = fs.linesets[0] if len(fs.linesets) else fs.linesets.new(LINESET_NAME)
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
    lsty.thickness_position = "CENTER"
    lsty.caps = "ROUND"
    lsty.chaining = "PLAIN"
    lsty.use_same_object = True
    # smooth the polyline strokes of the coarse mesh (marked feature paths zigzag otherwise)
    if "smooth" not in lsty.geometry_modifiers:
        lsty.geometry_modifiers.new("smooth", "BEZIER_CURVE")
    # a light pen taper at the stroke ends
    if "taper" not in lsty.thickness_modifiers:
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
    set_style(scene, size, line_px, crease_deg, smooth_px)
    return ls


def set_style(scene, size: int, line_px: float, crease_deg: float, smooth_px: float,
              sampling_px: float | None = None) -> None:
    """The per-drawing parameters: square image side, line width (pixels), Freestyle crease
    angle (degrees), Bezier smoothing error (pixels) and, when given, the stroke resampling
    step (pixels) of the line style's Sampling modifier, which runs before the smoothing
    (the factory line style's default, which render_sketch.py keeps, is 10 px)."""
    r = scene.render
    r.resolution_x = r.resolution_y = int(size)
    fs = scene.view_layers[0].freestyle_settings
    fs.crease_angle = math.radians(crease_deg)
    lsty = fs.linesets[0].linestyle
    lsty.thickness = line_px
    lsty.geometry_modifiers["smooth"].error = smooth_px
    if sampling_px is not None:
        mods = lsty.geometry_modifiers
        samp = next((m for m in mods if m.type == "SAMPLING"), None)
        if samp is None or mods.find(samp.name) > mods.find("smooth"):
            raise RuntimeError("the sketch line style has no Sampling modifier before the "
                               "Bezier smoothing")
        samp.sampling = sampling_px


def set_png_output(scene, path: str, grayscale: bool = True) -> None:
    """Write the render to ``path`` as an 8-bit PNG (grayscale or RGB)."""
    im = scene.render.image_settings
    im.file_format = "PNG"
    im.color_mode = "BW" if grayscale else "RGB"
    im.color_depth = "8"
    im.compression = 100
    scene.render.filepath = path


def model_rotation(yaw_deg: float, pitch_deg: float, roll_deg: float) -> Matrix:
    """The face rotation in the model frame: R = Rz(roll) @ Rx(pitch) @ Ry(yaw), right-handed,
    about the model origin. Yaw about model +Y (positive turns the face toward its left, image
    right), pitch about model +X (positive tips the forehead toward the camera), roll about the
    viewing axis model +Z (positive turns the face counter-clockwise in the image)."""
    return (Matrix.Rotation(math.radians(roll_deg), 3, "Z")
            @ Matrix.Rotation(math.radians(pitch_deg), 3, "X")
            @ Matrix.Rotation(math.radians(yaw_deg), 3, "Y"))


#: Model frame -> Blender frame: (x, y, z) -> (x, -z, y).
MODEL_TO_BLENDER = Matrix(((1.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0)))


def rotate_face(obj, yaw_deg: float, pitch_deg: float, roll_deg: float) -> None:
    """Apply model_rotation() to the mesh vertices (in the Blender frame, about the origin)."""
    if yaw_deg == 0.0 and pitch_deg == 0.0 and roll_deg == 0.0:
        return
    r = (MODEL_TO_BLENDER @ model_rotation(yaw_deg, pitch_deg, roll_deg)
         @ MODEL_TO_BLENDER.transposed())
    obj.data.transform(r.to_4x4())
    obj.data.update()


def project_landmarks(scene, cam, obj, ids, size: int) -> list[list[float]]:
    """Pixel positions (origin top-left, y down) of the mesh vertices ``ids`` in the camera."""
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


def landmark_doc(size: int, focal_px: float, image_path: str, pts) -> dict:
    """The landmark file of INTERFACE.md for a square ``size`` image drawn by the sketch camera."""
    return {"format": "facesketch.landmarks", "version": 1,
            "image": {"width": size, "height": size, "path": image_path},
            "camera": {"model": "perspective", "focal_length_px": float(focal_px),
                       "principal_point": [size / 2.0, size / 2.0]},
            "points": [[round(x, 3), round(y, 3)] for x, y in pts]}


def write_json(path: str, doc: dict) -> str:
    """Write ``doc`` atomically (temp file + rename); returns the absolute path."""
    lo = os.path.abspath(path)
    os.makedirs(os.path.dirname(lo), exist_ok=True)
    tmp = lo + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")
    os.replace(tmp, lo)
    return lo
