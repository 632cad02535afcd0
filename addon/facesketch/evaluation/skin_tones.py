"""Does the chosen swatch set the skin? (issue 14, item 6)

For every gender x ethnicity x skin tone (2 x 3 x 10 = 60 combinations) the bundled example's
landmarks are reconstructed through the one pipeline entry point (``pipeline.run``) with a
texture, and the texture's forehead median (per-channel median sRGB over the forehead patch,
the patch the skin-tone bases were measured on) is compared with the swatch by CIEDE2000.
Goals: every combination within dE2000 <= 6 of its swatch, and the tones ordered by lightness
(L*) as the swatches are. Writes ``skin_tones.json`` and, with ``figure``, a 6 by 10 contact sheet
of the textures with their swatches.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core import landmark_file as _lf
from ..core import options as _options
from ..core import pipeline as _pipeline
from ..core import reconstruct as _reconstruct
from ..core import safeio as _safeio
from ..core import skin_tone as _tone
from ..core.paths import REPO_DIR

GOAL_DELTA_E = 6.0
EXAMPLE_LANDMARKS = REPO_DIR / "data" / "example" / "sketch_landmarks.json"


def measure(rec, landmarks: _lf.LandmarkFile, texture_size: int = 256) -> dict:
    """The 60 combinations: forehead median, its dE2000 to the swatch, and the order check."""
    means = np.asarray(rec.model.skin_tones.means)
    synth = rec.texture_synthesizer(texture_size)
    # An independent check beside the forehead (the patch the transfer matches): the face's skin
    # outside the feature regions (eyes, brows, nose, mouth), which the transfer does not match.
    skin_mask = synth.layout.interior & synth.layout.inside & ~synth.forehead_mask
    for region in ("eyes", "brows", "nose", "mouth"):
        skin_mask &= ~synth.region_mask(region)
    rows = []
    for gender in _options.GENDER.words:
        for ethnicity in _options.ETHNICITY.words:
            for tone in range(len(means)):
                settings = _reconstruct.Settings(gender=gender, ethnicity=ethnicity,
                                                 skin_tone=tone)
                out = _pipeline.run(rec, _pipeline.Request(landmarks, settings,
                                                           texture_size=texture_size))
                med = _tone.forehead_median(out.texture, synth.forehead_mask)
                skin = _tone.srgb_to_lab(_tone.forehead_median(out.texture, skin_mask))
                lab, sw = _tone.srgb_to_lab(med), _tone.srgb_to_lab(means[tone])
                rows.append({"gender": gender, "ethnicity": ethnicity, "tone": tone,
                             "forehead_rgb": [round(float(c), 4) for c in med],
                             "swatch_rgb": [round(float(c), 4) for c in means[tone]],
                             "forehead_L": round(float(lab[0]), 3),
                             "swatch_L": round(float(sw[0]), 3),
                             "delta_e2000": round(float(_tone.delta_e2000(lab, sw)), 3),
                             "skin_delta_e2000": round(float(_tone.delta_e2000(skin, sw)), 3),
                             "delta_e2000_without_transfer":
                                 out.report["texture"]["tone_transfer"]["delta_e2000_before"],
                             "_texture": out.texture})
    swatch_order = np.argsort(_tone.srgb_to_lab(means)[:, 0], kind="stable").tolist()
    ordered = []
    for gender in _options.GENDER.words:
        for ethnicity in _options.ETHNICITY.words:
            ls = [r["forehead_L"] for r in rows
                  if r["gender"] == gender and r["ethnicity"] == ethnicity]
            ordered.append(np.argsort(ls, kind="stable").tolist() == swatch_order)
    de = np.array([r["delta_e2000"] for r in rows])
    return {"texture_size": texture_size, "combinations": len(rows),
            "delta_e2000_max": round(float(de.max()), 3),
            "delta_e2000_median": round(float(np.median(de)), 3),
            "skin_delta_e2000_max": max(r["skin_delta_e2000"] for r in rows),
            "skin_delta_e2000_median": float(np.median([r["skin_delta_e2000"] for r in rows])),
            "within_goal": int((de <= GOAL_DELTA_E).sum()), "goal_delta_e2000": GOAL_DELTA_E,
            "without_transfer_max": max(r["delta_e2000_without_transfer"] for r in rows),
            "without_transfer_within_goal": sum(r["delta_e2000_without_transfer"] <= GOAL_DELTA_E
                                                for r in rows),
            "ordered_like_swatches": all(ordered), "rows": rows}


def contact_sheet(result: dict, path: Path) -> None:
    """6 rows (gender x ethnicity) by 10 tones: each texture with its swatch in the corner."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["rows"]
    n_tones = max(r["tone"] for r in rows) + 1
    groups = sorted({(r["gender"], r["ethnicity"]) for r in rows},
                    key=lambda g: (_options.GENDER.words.index(g[0]),
                                   _options.ETHNICITY.words.index(g[1])))
    fig, axes = plt.subplots(len(groups), n_tones, figsize=(1.3 * n_tones, 1.45 * len(groups)))
    for r in rows:
        ax = axes[groups.index((r["gender"], r["ethnicity"])), r["tone"]]
        img = np.asarray(r["_texture"])
        s = img.shape[0]
        img = img.copy()
        k = s // 5
        img[:k, :k] = np.asarray(r["swatch_rgb"])[None, None, :]
        ax.imshow(np.clip(img, 0, 1), interpolation="bilinear")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_xlabel(f"ΔE {r['delta_e2000']:.1f} (was {r['delta_e2000_without_transfer']:.1f})",
                      fontsize=7, labelpad=1)
        if r["tone"] == 0:
            ax.set_ylabel(f"{r['gender']}\n{r['ethnicity']}", fontsize=8)
        if groups.index((r["gender"], r["ethnicity"])) == 0:
            ax.set_title(f"tone {r['tone']}", fontsize=8)
    fig.suptitle("Skin tone: synthesised texture (swatch in the corner), ΔE2000 of the forehead "
                 f"median to the swatch: max {result['delta_e2000_max']:.2f} (without the tone "
                 f"transfer: max {result['without_transfer_max']:.1f})", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def evaluate(model=None, out: Path | None = None, figure: Path | None = None,
             texture_size: int = 256, progress=print) -> dict:
    """Measure, write ``out/skin_tones.json`` (and the figure), print the summary."""
    rec = _reconstruct.Reconstructor(model)
    result = measure(rec, _lf.read(EXAMPLE_LANDMARKS), texture_size)
    if figure is not None:
        contact_sheet(result, Path(figure))
    doc = {k: v for k, v in result.items() if k != "rows"}
    doc["rows"] = [{k: v for k, v in r.items() if not k.startswith("_")} for r in result["rows"]]
    if out is not None:
        _safeio.write_text(Path(out) / "skin_tones.json", json.dumps(doc, indent=1) + "\n")
    if progress:
        progress(f"skin tones: {doc['combinations']} combinations, forehead median dE2000 to "
                 f"the swatch: max {doc['delta_e2000_max']:.2f}, median "
                 f"{doc['delta_e2000_median']:.2f}; {doc['within_goal']} within "
                 f"{GOAL_DELTA_E:g} (without the transfer {doc['without_transfer_within_goal']}, "
                 f"max {doc['without_transfer_max']:.2f}); ordered like the swatches: "
                 f"{doc['ordered_like_swatches']}; the rest of the skin (cheeks, chin, temples; "
                 f"not matched): dE2000 median {doc['skin_delta_e2000_median']:.2f}, max "
                 f"{doc['skin_delta_e2000_max']:.2f}")
    return doc
