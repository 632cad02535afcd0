"""The Blender-version differences of node trees, in one place for the extension and for the
headless scripts in tools/blender (which load this file by path: they run inside Blender's own
Python without the extension installed). Imports nothing of the extension and no ``bpy`` at
import time; the functions take Blender objects."""

#: Principled BSDF inputs renamed in Blender 4.0: the 4.0+ name first, then the 3.x name.
BSDF_INPUT_NAMES = {
    "Specular": ("Specular IOR Level", "Specular"),
    "Subsurface": ("Subsurface Weight", "Subsurface"),
    "Transmission": ("Transmission Weight", "Transmission"),
    "Coat": ("Coat Weight", "Clearcoat"),
    "Coat Roughness": ("Coat Roughness", "Clearcoat Roughness"),
    "Sheen": ("Sheen Weight", "Sheen"),
    "Emission": ("Emission Color", "Emission"),
}


def bsdf_input(node, name):
    """The input socket ``name`` of a Principled BSDF under this Blender's name for it
    (BSDF_INPUT_NAMES); KeyError if it has none."""
    for n in BSDF_INPUT_NAMES.get(name, (name,)):
        sock = node.inputs.get(n)
        if sock is not None:
            return sock
    raise KeyError(f"{node.name}: no input {name!r}")


def node_tree(idblock, enable=False):
    """The node tree a material or world shades with, or None. ``enable`` switches its nodes
    on first: ``use_nodes`` before Blender 5.0, which deprecates it (a 5.0+ material or world
    always uses its node tree)."""
    import bpy

    if bpy.app.version >= (5, 0, 0):
        return idblock.node_tree
    if enable:
        idblock.use_nodes = True
    return idblock.node_tree if idblock.use_nodes else None
