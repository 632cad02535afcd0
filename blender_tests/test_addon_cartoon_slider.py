"""Blender scenario: the realism <-> cartoon slider (issue 17).

With Cartoon > As slider on, make_cartoon builds FaceSketch Cartoon on the human solve with the
shape key "Cartoon" (value = the weight), corrective keys driven by its value and a material
Mix node of the textures at 0 and 1 driven by it too. At slider 0.5 the shape equals (within
0.3 mm) what make_cartoon builds at weight 0.5 without the slider; keyframing the key works;
OBJ export writes the texture mixed at the slider's value; glTF export carries "Cartoon" as a
morph target.
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bpy  # noqa: E402
import numpy as np  # noqa: E402
from fs_addon_util import REPO, Checks, Recorder, install_addon, reconstruct_example  # noqa: E402

c = Checks("addon cartoon slider")
tmp, fs = install_addon()
scene = bpy.context.scene
s = scene.facesketch
reconstruct_example(c)
c.equal(bpy.ops.facesketch.import_cs_face(filepath=str(REPO / "data" / "cartoon" / "goblin" / "face.obj")),
        {'FINISHED'}, "import_cs_face")
s.cartoon_mode, s.cartoon_color, s.cartoon_weight = "BLEND", "HSV", 0.5
c.check(not s.cartoon_as_shape_key, "the slider is on by default (make_cartoon bakes the weight)")
c.equal(bpy.ops.facesketch.make_cartoon(), {'FINISHED'}, "make_cartoon (baked, weight 0.5)")
toon = bpy.data.objects["FaceSketch Cartoon"]
c.check(toon.data.shape_keys is None, "a baked cartoon has shape keys")
baked = fs.blender_data.mesh_vertices_mm(toon.data)
baked_img = fs.blender_data.image_to_array(fs.blender_data.material_image(toon))

s.cartoon_as_shape_key = True
s.cartoon_weight = 0.3
c.equal(bpy.ops.facesketch.make_cartoon(), {'FINISHED'}, "make_cartoon (slider)")
toon = bpy.data.objects["FaceSketch Cartoon"]
keys = toon.data.shape_keys
if c.check(keys is not None, "no shape keys"):
    names = [k.name for k in keys.key_blocks]
    print(f"shape keys: {names}")
    c.check("Cartoon" in names, f"no Cartoon key in {names}")
    kb = keys.key_blocks["Cartoon"]
    c.check(abs(kb.value - 0.3) < 1e-6, f"Cartoon value {kb.value}, not the weight 0.3")
    drivers = {d.data_path: d for d in (keys.animation_data.drivers if keys.animation_data else [])}
    correctives = [n for n in names if n not in ("Basis", "Cartoon")]
    c.check(len(correctives) >= 2, f"correctives {correctives}")
    for n in correctives:
        c.check(f'key_blocks["{n}"].value' in drivers, f"{n} has no driver")

    def shape_at(v):
        kb.value = v
        bpy.context.view_layer.update()
        dg = bpy.context.evaluated_depsgraph_get()
        me = toon.evaluated_get(dg).to_mesh()
        a = np.empty(len(me.vertices) * 3, np.float32)
        me.vertices.foreach_get("co", a)
        toon.evaluated_get(dg).to_mesh_clear()
        return fs.core.blender_logic.blender_to_model(a.reshape(-1, 3))

    err = np.linalg.norm(shape_at(0.5) - baked, axis=1).max()
    print(f"slider 0.5 vs make_cartoon at 0.5: max {err:.4f} mm")
    c.check(err <= 0.3, f"slider at 0.5 is {err:.3f} mm from the baked weight-0.5 cartoon")
    c.check(np.linalg.norm(shape_at(0.0) - shape_at(1.0), axis=1).max() > 3.0,
            "the slider does not move the shape")
    # The material mix is driven by the same value.
    mat = toon.data.materials[0]
    nt = mat.node_tree
    mix = nt.nodes.get("FaceSketch Cartoon Mix")
    if c.check(mix is not None, "no Mix node"):
        fd = [d for d in (nt.animation_data.drivers if nt.animation_data else [])
              if d.data_path.startswith(f'nodes["{mix.name}"]')]
        c.check(len(fd) == 1, f"Mix factor drivers: {[d.data_path for d in fd]}")
        texs = [n for n in nt.nodes if n.type == 'TEX_IMAGE' and n.image is not None]
        c.equal(len(texs), 2, "textures in the mix")
        # The mix at 0.5 is the baked texture at 0.5 (HSV: within a few levels).
        t0 = fs.blender_data.image_to_array(nt.nodes["FaceSketch Texture 0"].image)
        t1 = fs.blender_data.image_to_array(nt.nodes["FaceSketch Texture"].image)
        d = np.abs(0.5 * (t0 + t1) - baked_img)
        print(f"texture mix at 0.5 vs the baked texture: mean {d.mean():.4f}, p99 "
              f"{np.percentile(d, 99):.4f}")
        c.check(np.percentile(d, 99) < 0.06, "texture mix far from the baked texture")
    # The Cartoon panel shows the slider itself (the key's value).
    import importlib

    panels = importlib.import_module(fs.package.__name__ + ".panels")
    rec = Recorder([])
    panels.FACESKETCH_PT_cartoon.draw(type("P", (), {"layout": rec})(), bpy.context)
    c.check(("Cartoon", "value", "Cartoon slider") in rec.props,
            f"no slider in the panel: {rec.props}")
    # An animator keyframes the slider.
    kb.value = 0.0
    c.check(kb.keyframe_insert("value", frame=1), "keyframe at 1")
    kb.value = 1.0
    c.check(kb.keyframe_insert("value", frame=24), "keyframe at 24")
    scene.frame_set(12)
    c.check(0.05 < kb.value < 0.95, f"keyframed value at frame 12: {kb.value}")
    # OBJ export writes the mixed texture at the slider's current value (not the one at 1).
    v = float(kb.value)
    objf = tmp / "slider.obj"
    c.equal(bpy.ops.facesketch.export_face(filepath=str(objf), format='OBJ'), {'FINISHED'},
            "export OBJ")
    png = tmp / "slider_cartoon_texture.png"
    if c.check(png.is_file(), f"no {png.name} beside the OBJ"):
        got = np.asarray(fs.core.images.read_image(png))[..., :3]
        want = (1.0 - v) * t0 + v * t1
        d = np.abs(got - want)
        print(f"OBJ cartoon texture at slider {v:.3f} vs the mix: mean {d.mean():.5f}, "
              f"max {d.max():.5f}; vs the texture at 1: mean {np.abs(got - t1).mean():.5f}")
        c.check(d.max() < 2.5 / 255, f"the OBJ texture is not the mix at {v:.3f}")
        c.check(np.abs(got - t1).mean() > 10 * d.mean(), "the OBJ texture is the one at 1")
    scene.frame_set(1)

gltf = tmp / "slider.gltf"
c.equal(bpy.ops.facesketch.export_face(filepath=str(gltf), format='GLTF'), {'FINISHED'},
        "export glTF")
if c.check(gltf.is_file(), "no .gltf"):
    doc = json.loads(gltf.read_text())
    targets = {m.get("name"): (m.get("extras") or {}).get("targetNames", [])
               for m in doc.get("meshes", [])}
    print(f"glTF morph targets: {targets}")
    c.check(any("Cartoon" in t for t in targets.values()), "no Cartoon morph target in the glTF")

# Off again: a baked cartoon, no keys left, the plain material.
s.cartoon_as_shape_key = False
c.equal(bpy.ops.facesketch.make_cartoon(), {'FINISHED'}, "make_cartoon (baked again)")
toon = bpy.data.objects["FaceSketch Cartoon"]
c.check(toon.data.shape_keys is None, "shape keys left on the baked cartoon")
c.check(toon.data.materials[0].node_tree.nodes.get("FaceSketch Cartoon Mix") is None,
        "Mix node left on the baked cartoon")
c.finish()
