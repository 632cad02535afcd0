"""bpy datablock helpers: meshes from arrays, images from pixels, the textured skin material,
and the Blender-version differences they hide (nothing here knows FaceSketch's objects)."""

import bpy
import numpy as np

from . import blender_versions as _versions
from .errors import FaceSketchError
from facesketch.core import blender_logic as bl


# ---------------------------------------------------------------- Blender version differences
#: ``MeshPolygon.loop_total`` is read-only since Blender 3.6 (the face sizes follow from
#: ``loop_start``); before, it has to be written too.
LOOP_TOTAL_WRITABLE = not bpy.types.MeshPolygon.bl_rna.properties["loop_total"].is_readonly

#: The node-tree differences (BSDF socket names, ``use_nodes``) live in blender_versions, which
#: tools/blender shares.
BSDF_INPUT_NAMES = _versions.BSDF_INPUT_NAMES
bsdf_input = _versions.bsdf_input
node_tree = _versions.node_tree


# ---------------------------------------------------------------- meshes, images, materials
def build_mesh(name, vertices_mm, triangles, uv):
    return mesh_from_arrays(name, bl.mesh_arrays(vertices_mm, triangles, uv))


def mesh_from_arrays(name, arrays):
    """A new mesh from bl.mesh_arrays-style arrays (co, loops, loop starts, loop totals, uvs;
    polygons of any size), smooth-shaded, with one UV layer."""
    co, loops, starts, totals, uvs = arrays
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(co) // 3)
    mesh.vertices.foreach_set("co", co)
    mesh.loops.add(len(loops))
    mesh.loops.foreach_set("vertex_index", loops)
    mesh.polygons.add(len(starts))
    mesh.polygons.foreach_set("loop_start", starts)
    if LOOP_TOTAL_WRITABLE:  # Blender < 3.6; later versions derive it from loop_start
        mesh.polygons.foreach_set("loop_total", totals)
    mesh.uv_layers.new(name="UVMap").data.foreach_set("uv", uvs)
    mesh.polygons.foreach_set("use_smooth", np.ones(len(starts), bool))
    mesh.update(calc_edges=True)
    mesh.validate(verbose=False)
    return mesh


def set_positions(mesh, co) -> None:
    """Write the vertex positions (Blender frame, flat #V*3): through the ``position`` attribute
    (Blender 3.5+), ~100x faster than ``vertices.foreach_set("co")`` (0.005 ms vs 0.3-0.5 ms for
    4,000 vertices)."""
    attr = mesh.attributes.get("position")
    if attr is not None and attr.data_type == 'FLOAT_VECTOR' and attr.domain == 'POINT':
        attr.data.foreach_set("vector", co)
    else:
        mesh.vertices.foreach_set("co", co)


def set_mesh_vertices(mesh, vertices_mm) -> None:
    """The mesh's vertices from model-frame millimetres (#V by 3)."""
    set_positions(mesh, bl.model_to_blender(vertices_mm).astype(np.float32).ravel())
    mesh.update()


def mesh_vertices_mm(mesh) -> np.ndarray:
    a = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", a)
    return bl.blender_to_model(a.reshape(-1, 3))


def mesh_triangles(mesh) -> list:
    return [tuple(p.vertices) for p in mesh.polygons]


def image_from_array(name, img, pack=True):
    """A packed image datablock holding ``img`` (H x W x 3, top row first, sRGB 0..1)."""
    h, w = img.shape[:2]
    return image_from_pixels(name, w, h, bl.image_to_blender_pixels(img), pack)


def image_from_pixels(name, w, h, flat, pack=True, in_place=False):
    """The image ``name`` (made or reused, w x h) holding ``flat`` (Image.pixels order, RGBA).
    ``pack=False`` leaves packing to the caller (``pack_image``): packing encodes a PNG, the
    slow part (~65 ms at 1024²). An image packed before (its source is then FILE) is made anew,
    so undo brings back the old one, unless ``in_place`` (live update, not an undo step)."""
    im = bpy.data.images.get(name)
    reusable = ('GENERATED', 'FILE') if in_place else ('GENERATED',)
    if im is not None and (tuple(im.size) != (w, h) or im.source not in reusable or
                           (im.source == 'FILE' and im.packed_file is None)):
        bpy.data.images.remove(im)
        im = None
    if im is None:
        im = bpy.data.images.new(name, w, h, alpha=False)
    if im.colorspace_settings.name != 'sRGB':
        im.colorspace_settings.name = 'sRGB'
    im.pixels.foreach_set(flat)
    im.update()
    if pack:
        im.pack()
    return im


def pack_image(name, data=None) -> bool:
    """Pack the named image into the .blend (so it is saved with it): ``data``, the image's
    pixels as a PNG file's bytes, is copied in (fast); without it Blender encodes the pixels.
    False if the image is gone."""
    im = bpy.data.images.get(name)
    if im is None:
        return False
    if data is not None:
        im.pack(data=data, data_len=len(data))
    else:
        im.pack()
    return True


def image_to_array(im, rgb=True) -> np.ndarray:
    """The pixels Blender holds (packed or loaded), top row first; H x W x 3, or every channel
    with ``rgb=False``."""
    w, h = im.size
    if w == 0 or h == 0 or len(im.pixels) != w * h * im.channels:
        raise FaceSketchError(f"image '{im.name}' has no pixels (missing file?)")
    flat = np.empty(w * h * im.channels, np.float32)
    im.pixels.foreach_get(flat)
    return bl.blender_pixels_to_image(flat, w, h, im.channels, rgb=rgb)


#: The name (and label) of the Image Texture node of FaceSketch's materials.
TEXTURE_NODE = "FaceSketch Texture"


def image_material(name, image):
    """The material ``name`` (made or reused) with a Principled BSDF wired to the output and an
    Image Texture node (TEXTURE_NODE) holding ``image``, left of it and not linked yet.
    Returns (material, node tree, BSDF node, texture node)."""
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    nt = node_tree(mat, enable=True)
    bsdf = next((n for n in nt.nodes if n.type == 'BSDF_PRINCIPLED'), None)
    if bsdf is None:
        bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
        out = next((n for n in nt.nodes if n.type == 'OUTPUT_MATERIAL'), None) or \
            nt.nodes.new("ShaderNodeOutputMaterial")
        nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    tex = nt.nodes.get(TEXTURE_NODE) or nt.nodes.new("ShaderNodeTexImage")
    tex.name = tex.label = TEXTURE_NODE
    tex.location = (bsdf.location.x - 320, bsdf.location.y)
    tex.image = image
    tex.interpolation = 'Linear'
    return mat, nt, bsdf, tex


def textured_material(name, image):
    """A skin material: ``image`` as the base colour (image_material), skin_shading."""
    mat, nt, bsdf, tex = image_material(name, image)
    nt.links.new(tex.outputs["Color"], bsdf_input(bsdf, "Base Color"))
    skin_shading(bsdf)
    return mat


def set_material(obj, mat) -> None:
    """``mat`` in the mesh object's first material slot (added when it has none)."""
    if not obj.data.materials:
        obj.data.materials.append(mat)
    elif obj.data.materials[0] != mat:
        obj.data.materials[0] = mat


#: Skin: soft subsurface scattering (red scatters furthest), a broad, weak highlight.
SKIN = {"Roughness": 0.55, "Specular": 0.25, "Metallic": 0.0, "Subsurface": 0.2,
        "Coat": 0.0, "Sheen": 0.0, "Transmission": 0.0}
SKIN_SUBSURFACE_RADIUS = (1.0, 0.35, 0.2)
SKIN_SUBSURFACE_SCALE_M = 0.004


def skin_shading(bsdf) -> None:
    for name, value in SKIN.items():
        try:
            bsdf_input(bsdf, name).default_value = value
        except KeyError:
            pass
    for name, value in (("Subsurface Radius", SKIN_SUBSURFACE_RADIUS),
                        ("Subsurface Scale", SKIN_SUBSURFACE_SCALE_M)):
        sock = bsdf.inputs.get(name)
        if sock is not None:
            sock.default_value = value
    if hasattr(bsdf, "subsurface_method"):
        bsdf.subsurface_method = 'RANDOM_WALK'


def material_image(obj):
    """The image of the first Image Texture node in the object's materials, or None."""
    for slot in obj.material_slots:
        nt = node_tree(slot.material) if slot.material is not None else None
        if nt is None:
            continue
        for n in nt.nodes:
            if n.type == 'TEX_IMAGE' and n.image is not None:
                return n.image
    return None
