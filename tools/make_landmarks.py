#!/usr/bin/env python3
"""Build data/template.json and data/landmarks83.json from the open data, and draw
docs/landmarks83.png (front and side view of the template with the 83 landmarks).

Run from the repository root:  /usr/bin/python3.11 tools/make_landmarks.py [--data DIR]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "build" / "python"))

import numpy as np  # noqa: E402

from facesketch.core import landmarks83 as L  # noqa: E402
from facesketch.building import template as T  # noqa: E402
from facesketch.building.landmark_picker import build_landmarks83  # noqa: E402
from facesketch.core.paths import data_dir  # noqa: E402

COLOURS = {"eye_left": "tab:blue", "eye_right": "tab:cyan", "brow_left": "tab:brown",
           "brow_right": "tab:orange", "nose": "tab:green", "mouth": "tab:red",
           "outline": "tab:purple"}


def render(t, entries, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    v, f = t.vertices, t.triangles
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True) + 1e-12
    light = np.array([0.3, 0.4, 1.0]) / np.linalg.norm([0.3, 0.4, 1.0])
    fig, axes = plt.subplots(1, 2, figsize=(16, 10), gridspec_kw={"width_ratios": [1.25, 1]})
    ks = np.array([e["template_vertex"] for e in entries])
    for ax, (i, j, depth, title) in zip(axes, [(0, 1, 2, "front (+Z toward viewer)"),
                                               (2, 1, 0, "side (subject's left, +X)")]):
        order = np.argsort(v[f, depth].mean(axis=1))  # painter's algorithm
        shade = 0.55 + 0.45 * np.clip(np.abs(fn @ light), 0, 1)
        polys = v[f[order]][:, :, [i, j]]
        cols = np.repeat(shade[order, None], 3, axis=1) * np.array([0.93, 0.88, 0.84])
        ax.add_collection(PolyCollection(polys, facecolors=cols, edgecolors=(0.5, 0.5, 0.5, 0.35),
                                         linewidths=0.25))
        vis = np.ones(len(ks), bool) if depth == 2 else v[ks, 0] >= -1e-6
        for region, _ in L.REGIONS:
            sel = np.array([e["region"] == region for e in entries]) & vis
            ax.scatter(v[ks[sel], i], v[ks[sel], j], s=18, c=COLOURS[region], label=region,
                       zorder=3, edgecolors="k", linewidths=0.3)
        for n, k in enumerate(ks):
            if vis[n]:
                ax.annotate(str(n), (v[k, i], v[k, j]), xytext=(2, 2), textcoords="offset points",
                            fontsize=5.5, zorder=4)
        ax.set_xlim(v[:, i].min() - 5, v[:, i].max() + 5)
        ax.set_ylim(v[:, j].min() - 5, v[:, j].max() + 5)
        ax.set_aspect("equal")
        ax.set_title(title)
        ax.set_xlabel("xz"[i // 2] + " (mm)")
        ax.set_ylabel("y (mm)")
    axes[0].legend(loc="upper left", fontsize=7, markerscale=1.2)
    fig.suptitle("FaceSketch template: 83 landmarks (BU-3DFE layout), index = position in "
                 "data/landmarks83.json")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", help="open data directory (default $FACESKETCH_DATA or ../shared/data)")
    ap.add_argument("--no-figure", action="store_true", help="skip docs/landmarks83.png")
    args = ap.parse_args(argv)
    data = data_dir(args.data)
    t = T.build_template(data)
    entries = build_landmarks83(t, data)
    (REPO / "data").mkdir(exist_ok=True)
    T.save_template_json(t, REPO / "data" / "template.json")
    L.save_landmarks83_json(entries, REPO / "data" / "landmarks83.json")
    print(f"wrote {REPO / 'data' / 'template.json'} ({len(t.hm08_vertices)} vertices)")
    print(f"wrote {REPO / 'data' / 'landmarks83.json'} ({len(entries)} landmarks)")
    if not args.no_figure:
        render(t, entries, REPO / "docs" / "landmarks83.png")
        print(f"wrote {REPO / 'docs' / 'landmarks83.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
