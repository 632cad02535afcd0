"""docs/cs_face_wrap.png: make-cs-face on the four test characters (tools/cs_face_test_meshes.py):
the character (its own topology, colours from its texture or material), the wrapped CS-face (the
template's 2,041 vertices, coloured from its transferred texture; 3/4 view too) and the texture.
Landmarks given (--landmarks: the construction's ground truth); docs/addon.md gives the numbers
of the automatic detection.

    build/venv/bin/python tools/make_cs_face_figure.py [OUT.png]
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "build" / "python"))
sys.path.insert(1, str(REPO / "tools"))
import cs_face_test_meshes as tm  # noqa: E402

from facesketch.core import meshfile, obj, png, wrap  # noqa: E402
from facesketch.core import nonrigid as nr  # noqa: E402


def _tri_colors(uvc, tex, fallback):
    if tex is None or uvc is None:
        return np.broadcast_to(np.asarray(fallback, float), (len(uvc) if uvc is not None else 1, 3))
    return wrap._bilinear(np.asarray(tex, np.float32), uvc.mean(1))


def _draw(ax, v, f, colors, yaw_deg=0.0):
    from matplotlib.collections import PolyCollection

    a = np.radians(yaw_deg)
    rot = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    p = v @ rot.T
    n = nr.tri_normals(p, f)
    light = np.array([0.3, 0.4, 1.0]) / np.linalg.norm([0.3, 0.4, 1.0])
    shade = np.clip(n @ light, 0, 1) * 0.75 + 0.25
    order = np.argsort(p[f].mean(1)[:, 2])
    keep = order[n[order, 2] > 0]
    cols = np.clip(np.asarray(colors)[keep] * shade[keep, None], 0, 1)
    ax.add_collection(PolyCollection(p[f[keep]][:, :, :2], facecolors=cols, edgecolors="none"))
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.axis("off")


def main(argv=None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from facesketch.core.paths import data_dir

    args = argv if argv is not None else sys.argv[1:]
    out = Path(args[0]) if args else REPO / "docs" / "cs_face_wrap.png"
    data = data_dir()
    wm = wrap.load_model()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for make in tm.ALL:
            m = make(data)
            path = tm.write(m, Path(tmp) / m.name)
            rep = wrap.make_cs_face(path, Path(tmp) / (m.name + "_cs"),
                                    path.parent / "truth.json", wrap_model=wm)
            v, _, _ = obj.read_obj(Path(tmp) / (m.name + "_cs") / "face.obj")
            tex = png.read_png(str(Path(tmp) / (m.name + "_cs") / "texture.png"))
            ch = meshfile.load_mesh(path)
            ch, _ = wrap.prepare_mesh(ch)
            rows.append((m, ch, v, tex, rep))
    fig, axes = plt.subplots(len(rows), 4, figsize=(16, 4.3 * len(rows)))
    for r, (m, ch, v, tex, rep) in enumerate(rows):
        cc = (_tri_colors(ch.corner_uv, ch.texture, ch.color) if ch.texture is not None
              else np.broadcast_to(ch.color, (len(ch.triangles), 3)))
        _draw(axes[r, 0], ch.vertices, ch.triangles, cc)
        lr = rep["landmark_residual_mm"]
        sd = rep["surface_distance_template_to_character_mm"]["covered"]
        axes[r, 0].set_title(f"{m.name}: {len(m.vertices)} vertices (its own topology)",
                             fontsize=10)
        tc = _tri_colors(wm.uv[wm.triangles], tex, (0.8, 0.8, 0.8))
        _draw(axes[r, 1], v, wm.triangles, tc)
        axes[r, 1].set_title(f"wrapped CS-face (2,041 vertices), front\nsurface distance mean "
                             f"{sd['mean']:.2f} mm, p95 {sd['p95']:.2f} mm", fontsize=10)
        _draw(axes[r, 2], v, wm.triangles, tc, yaw_deg=-35.0)
        axes[r, 2].set_title(f"3/4 view; landmarks given, residual mean {lr['mean']:.2f} mm, "
                             f"max {lr['max']:.2f}", fontsize=10)
        axes[r, 3].imshow(np.clip(tex, 0, 1))
        axes[r, 3].axis("off")
        axes[r, 3].set_title(f"texture.png ({rep['texture']['source']})", fontsize=10)
    fig.suptitle("make-cs-face: characters in other topologies wrapped as CS-faces "
                 "(ICT-FaceKit MIT and MakeHuman CC0 heads stylised, and a procedural head, "
                 "by tools/cs_face_test_meshes.py)", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.985))
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=70)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
