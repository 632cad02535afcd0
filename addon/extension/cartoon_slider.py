"""FaceSketch Cartoon as a realism <-> cartoon slider (issue 17): the human solve as the basis,
the shape key "Cartoon" whose 0..1 value is Eq. 5's blend weight, corrective in-between keys
driven from its value (facesketch.core.cartoon_keys), and the material mixing the textures at
0 and 1 by the same value. An animator keyframes the Cartoon key; glTF export writes every key
as a morph target."""

import bpy
import numpy as np

from . import blender_data as bd
from facesketch.core import blender_logic as bl
from facesketch.core import cartoon_keys as ck

#: The material's nodes: the textures at slider 0 and 1, and their mix.
TEXTURE_0_NODE = "FaceSketch Texture 0"
MIX_NODE = "FaceSketch Cartoon Mix"
#: The driver variable (the Cartoon key's value) in every FaceSketch driver.
VAR = "cartoon"


def clear_keys(obj) -> None:
    """Remove the object's shape keys (and with their Key datablock the drivers on them)."""
    if obj is not None and obj.type == 'MESH' and obj.data.shape_keys is not None:
        obj.shape_key_clear()


def _key_positions(kb, vertices_mm) -> None:
    kb.data.foreach_set("co", bl.model_to_blender(vertices_mm).astype(np.float32).ravel())


def _drive(fcurve, key_id, expression) -> None:
    """A scripted driver of the Cartoon key's value (simple expression: no Python needed)."""
    d = fcurve.driver
    d.type = 'SCRIPTED'
    while d.variables:
        d.variables.remove(d.variables[0])
    v = d.variables.new()
    v.name = VAR
    v.type = 'SINGLE_PROP'
    v.targets[0].id_type = 'KEY'
    v.targets[0].id = key_id
    v.targets[0].data_path = f'key_blocks["{ck.KEY_NAME}"].value'
    d.expression = expression


def has_keys(obj) -> bool:
    """Whether the object carries the slider (its Cartoon shape key)."""
    return (obj is not None and obj.type == 'MESH' and obj.data.shape_keys is not None
            and ck.KEY_NAME in obj.data.shape_keys.key_blocks)


def set_keys(obj, keys: "ck.CartoonKeys", value: float) -> None:
    """Give the mesh object the keys: Basis (the human solve), Cartoon (value ``value``) and the
    correctives, each driven by the hat function of the Cartoon value."""
    clear_keys(obj)
    bd.set_mesh_vertices(obj.data, keys.basis)
    obj.shape_key_add(name="Basis", from_mix=False)
    kb = obj.shape_key_add(name=ck.KEY_NAME, from_mix=False)
    _key_positions(kb, keys.basis + keys.cartoon)
    kb.slider_min, kb.slider_max = 0.0, 1.0
    kb.value = float(value)
    key_id = obj.data.shape_keys
    for c in keys.correctives:
        cb = obj.shape_key_add(name=c.name, from_mix=False)
        _key_positions(cb, keys.basis + c.offset)
        _drive(cb.driver_add("value"), key_id, ck.hat_expression(VAR, c.lo, c.weight, c.hi))
    obj.data.update()


def add_driven_keys(obj, basis_mm, keys: "ck.CartoonKeys", key_id, offset=None) -> None:
    """Append the slider's keys (Cartoon and the correctives) to a mesh that has its Basis (and
    maybe other keys, e.g. the head's 57 expressions): each key = ``basis_mm`` + its offset
    (``offset(o)``: the #V by 3 mm offset for this mesh from the keys' own, default as is),
    driven by the Cartoon value of the shape-key datablock ``key_id`` (the slider cartoon's):
    Cartoon itself follows the value, each corrective the hat of it, the drivers the face's
    keys have (set_keys), so one slider moves the face, its head and the head's parts."""
    offset = offset or (lambda o: o)
    basis_mm = np.asarray(basis_mm, np.float64)
    kb = obj.shape_key_add(name=ck.KEY_NAME, from_mix=False)
    _key_positions(kb, basis_mm + offset(keys.cartoon))
    kb.slider_min, kb.slider_max = 0.0, 1.0
    _drive(kb.driver_add("value"), key_id, VAR)
    for c in keys.correctives:
        cb = obj.shape_key_add(name=c.name, from_mix=False)
        cb.value = 0.0  # its driver sets it (Blender 5 adds a key at value 1)
        _key_positions(cb, basis_mm + offset(c.offset))
        _drive(cb.driver_add("value"), key_id, ck.hat_expression(VAR, c.lo, c.weight, c.hi))
    obj.data.update()


def set_mix_material(obj, name, image0, image1, key_id=None) -> None:
    """The object's material: image1 (the texture at slider 1) and image0 (at 0) mixed by a Mix
    node whose factor is driven by the Cartoon key's value (of ``key_id``, the shape-key
    datablock holding the slider; default the object's own)."""
    mat, nt, bsdf, tex1 = bd.image_material(name, image1)
    tex0 = nt.nodes.get(TEXTURE_0_NODE) or nt.nodes.new("ShaderNodeTexImage")
    tex0.name = tex0.label = TEXTURE_0_NODE
    tex0.image = image0
    tex0.interpolation = 'Linear'
    tex0.location = (tex1.location.x, tex1.location.y - 300)
    mix = nt.nodes.get(MIX_NODE)
    if mix is None:
        mix = nt.nodes.new("ShaderNodeMix")
        mix.name = mix.label = MIX_NODE
    mix.data_type = 'RGBA'
    mix.location = (bsdf.location.x - 160, bsdf.location.y)
    a, b = _mix_sockets(mix)
    nt.links.new(tex0.outputs["Color"], a)
    nt.links.new(tex1.outputs["Color"], b)
    out = next(s for s in mix.outputs if s.type == 'RGBA' and s.enabled)
    nt.links.new(out, bd.bsdf_input(bsdf, "Base Color"))
    bd.skin_shading(bsdf)
    factor = mix.inputs[0]
    factor.driver_remove("default_value")
    _drive(factor.driver_add("default_value"),
           obj.data.shape_keys if key_id is None else key_id, VAR)
    bd.set_material(obj, mat)


def _mix_sockets(mix):
    """The Mix node's colour inputs A and B (the RGBA pair of ShaderNodeMix)."""
    ins = [s for s in mix.inputs if s.type == 'RGBA']
    return ins[0], ins[1]


def texture_at_value(obj):
    """A slider cartoon's texture at its Cartoon key's current value s: (1 - s) texture0 +
    s texture1 (H by W by 3, the stored 0..1 values, as ``cartoon_keys.texture_end_points``
    defines the mix), what OBJ export writes; None for an object without the Mix node."""
    mat = obj.data.materials[0] if obj.type == 'MESH' and obj.data.materials else None
    nt = bd.node_tree(mat) if mat is not None else None
    mix = nt.nodes.get(MIX_NODE) if nt is not None else None
    if mix is None or not has_keys(obj):
        return None
    images = []
    for sock in _mix_sockets(mix):
        node = sock.links[0].from_node if sock.is_linked else None
        if node is None or node.type != 'TEX_IMAGE' or node.image is None:
            return None
        images.append(bd.image_to_array(node.image))
    s = float(obj.data.shape_keys.key_blocks[ck.KEY_NAME].value)
    return ((1.0 - s) * images[0] + s * images[1]).astype(np.float32)


def remove_mix(obj, name) -> None:
    """Back to the plain textured material (no Mix node, no second texture, no driver)."""
    mat = bpy.data.materials.get(name)
    nt = bd.node_tree(mat) if mat is not None else None
    if nt is None:
        return
    mix = nt.nodes.get(MIX_NODE)
    if mix is not None:
        mix.inputs[0].driver_remove("default_value")
        nt.nodes.remove(mix)
    tex0 = nt.nodes.get(TEXTURE_0_NODE)
    if tex0 is not None:
        nt.nodes.remove(tex0)
