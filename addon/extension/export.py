"""What Export writes and where: the face (or the head and its parts) and the cartoon, laid out
life size, and the OBJ exporter's missing textures."""

from pathlib import Path

import bpy
from mathutils import Matrix

from . import blender_data as bd
from . import cartoon_slider
from . import head_objects
from facesketch.core import blender_logic as bl


#: The exporters behind Export (glTF and FBX are add-ons a user can disable).
EXPORTERS = {"GLTF": ("export_scene", "gltf", ".glb"), "FBX": ("export_scene", "fbx", ".fbx"),
             "OBJ": ("wm", "obj_export", ".obj")}


def written_path(path: Path, fmt) -> Path:
    """The file the ``fmt`` exporter writes for ``path``: the exporters add their extension
    when ``path`` has none of theirs (glTF: .glb unless .glb/.gltf), so Export passes, and
    reports, this path."""
    ext = EXPORTERS[fmt][2]
    ok = (".glb", ".gltf") if fmt == "GLTF" else (ext,)
    return path if path.suffix.lower() in ok else path.with_name(path.name + ext)


def exporter_available(fmt) -> bool:
    module, name, _ext = EXPORTERS[fmt]
    try:
        getattr(getattr(bpy.ops, module), name).get_rna_type()
    except (AttributeError, KeyError):
        return False
    return True


def export_objects(scene):
    """What Export writes: the face, then its cartoon (whichever exist); with Output: Head and
    a head built, the head and its parts instead of the face (and the cartoon head and its
    parts instead of the cartoon, when Make Cartoon built one)."""
    first = [bpy.data.objects.get(bl.FACE_OBJECT)]
    second = [bpy.data.objects.get(bl.CARTOON_OBJECT)]
    if scene.facesketch.output == 'HEAD':
        first = head_objects.head_objects(scene) or first
        second = head_objects.head_objects(scene, cartoon=True) or second
    return [o for o in first + second
            if o is not None and o.type == 'MESH' and o.name in scene.objects]


def export_layout(objects) -> list:
    """World matrices for export: life size (1 unit = 1 m, no scale), the face at the origin
    and the cartoon beside it (CARTOON_GAP face widths to the right)."""
    out = []
    x = 0.0
    for k, o in enumerate(objects):
        if o.parent is not None and o.parent in objects:  # a head part: where its head is
            out.append(out[objects.index(o.parent)].copy())
            continue
        if k:
            w = max(o.dimensions.x / max(o.matrix_world.to_scale().x, 1e-9), 0.05)
            x += bl.CARTOON_GAP * w
        out.append(Matrix.Translation((x, 0.0, 0.0)))
    return out


def obj_textures(obj_path: Path, objects) -> list:
    """Blender's OBJ exporter writes no texture for a packed (generated) image: write each
    object's texture as a PNG beside the OBJ (``<stem>_texture.png``, the cartoon's
    ``<stem>_cartoon_texture.png``; a slider cartoon's mixed at the Cartoon key's current
    value) and point its material in the MTL at it (map_Kd, with Kd white so viewers that
    multiply do not darken it). Returns the files' names."""
    from facesketch.core import images

    mtl = obj_path.with_suffix(".mtl")
    if not mtl.is_file():
        return []
    maps = {}
    written = []
    for o in objects:
        im = bd.material_image(o)
        mat = o.data.materials[0] if o.data.materials else None
        if im is None or mat is None:
            continue
        part = "" if o.name == bl.FACE_OBJECT else "_" + bpy.path.clean_name(
            o.name.replace("FaceSketch ", "")).lower()
        png = obj_path.with_name(f"{obj_path.stem}{part}_texture.png")
        mixed = cartoon_slider.texture_at_value(o)  # a slider cartoon: at its current value
        images.write_image(bd.image_to_array(im) if mixed is None else mixed, png)
        written.append(png.name)
        for name in {mat.name, mat.name.replace(" ", "_"), bpy.path.clean_name(mat.name)}:
            maps[name] = png.name
    lines, out, current = mtl.read_text(encoding="utf-8").splitlines(), [], None

    def close():
        if current in maps:
            out.append(f"map_Kd {maps[current]}")

    for line in lines:
        word = line.split(maxsplit=1)
        key = word[0] if word else ""
        if key == "newmtl":
            close()
            current = word[1].strip() if len(word) > 1 else ""
        elif current in maps and key == "map_Kd":
            continue
        elif current in maps and key == "Kd":
            line = "Kd 1.000000 1.000000 1.000000"
        out.append(line)
    close()
    mtl.write_text("\n".join(out) + "\n", encoding="utf-8")
    return written
