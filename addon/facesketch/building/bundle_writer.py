"""Writing the runtime model bundle (model building): ``build-model`` makes
``<model dir>/bundle`` from the built model, the dataset's textures, the project tables and the
head assets. The layout is :mod:`facesketch.core.bundle`'s (its constants), which also reads it.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from ..core import bundle as _bundle
from ..core import expressions as _expressions
from ..core import head as _head
from ..core.paths import data_dir as _data_dir
from . import dataset as _dataset
from . import expression_table as _expression_table
from . import head_assets as _head_assets
from . import makehuman as _mh
from . import model_folder as _folder


def _summary(subjects: list[dict]) -> dict:
    train = [s for s in subjects if s["split"] == "train"]
    held = [s for s in subjects if s["split"] == "heldout"]
    return {
        "train": len(train), "heldout": len(held),
        "female": sum(s["gender"] == "female" for s in train),
        "male": sum(s["gender"] == "male" for s in train),
        "by_ethnicity": {e: sum(s["ethnicity"] == e for s in train)
                         for e in ("european", "african", "asian")},
        "age_years": {"min": round(min(s["age_years"] for s in train), 1),
                      "max": round(max(s["age_years"] for s in train), 1)} if train else {},
        "heldout_female": sum(s["gender"] == "female" for s in held),
        "heldout_male": sum(s["gender"] == "male" for s in held),
    }


def _write_head(tmp: Path, data: Path | None, subjects: list[dict], progress=None) -> dict:
    """The head assets (format version 2) into ``tmp/head``; returns the manifest's head
    section. Skins: every non-"special suit" MakeHuman skin a subject can use."""
    import numpy as np


    data = Path(_data_dir(data))
    assets = _head_assets.build_assets(data, progress=progress)
    hd = tmp / _bundle.HEAD_DIR
    (hd / "parts").mkdir(parents=True)
    np.savez(hd / "head.npz", **assets["head"])
    parts = {}
    for name, p in assets["parts"].items():
        arrays = {k: v for k, v in p.items() if isinstance(v, np.ndarray)}
        arrays["format_version"] = np.array([_head.ASSET_VERSION], np.int64)
        rel = f"{_bundle.HEAD_DIR}/parts/{name}.npz"
        np.savez(tmp / rel, **arrays)
        parts[name] = rel
    for rel, src in assets["textures"].items():
        (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, tmp / rel)
    skins: dict[str, list[str]] = {}
    for s in subjects:
        for bracket, _w in s["skin"]["brackets"]:
            key = f"{bracket}_{s['skin']['ethnicity']}_{s['skin']['gender']}"
            if key in skins:
                continue
            eth = next(k for k, v in _dataset.SKIN_RACE.items() if v == s["skin"]["ethnicity"])
            paths = []
            for variant in (1, 2):
                src = _dataset.skin_image_path(data, bracket, eth, s["skin"]["gender"], variant)
                rel = f"{_bundle.HEAD_DIR}/skins/{key}/{src.name}"
                if rel not in paths:
                    (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(src, tmp / rel)
                    paths.append(rel)
            skins[key] = paths
    t0 = __import__("time").perf_counter()
    table = _expression_table.build_expression_table(_mh.get_template(data), assets["head"]["hm08"],
                                                data_dir=data)
    _expressions.save_table(tmp / _bundle.EXPRESSIONS_FILE, table)
    if progress:
        progress(f"  expressions: {len(table.names)} on {len(assets['head']['hm08'])} vertices, "
                 f"{__import__('time').perf_counter() - t0:.1f} s")
    files = {p.relative_to(tmp).as_posix(): p.stat().st_size
             for p in sorted(hd.rglob("*")) if p.is_file()}
    return {"version": _head.ASSET_VERSION, "files": files, "parts": parts, "skins": skins,
            "info": assets["info"]}


def _size_calibration(model_file: Path, train_vertices: Path, progress=None) -> dict:
    """The calibrated size prior and uncertainty scales of the model
    (building/size_calibration.py, issue 14), leave-one-out on the training subjects."""
    import numpy as np

    from ..core import known_size as _known_size
    from ..core import native as _native
    from ..core import surfaces as _surfaces
    from . import size_calibration

    fs = _native.load()
    model = fs.load_statistical_model(str(model_file), detector=False)
    entry = size_calibration.fit(fs, model)
    entry["surface_scale"] = round(size_calibration.fit_surface(
        fs, model, np.load(train_vertices), _surfaces.LINEAR_NOISE_MM2), 6)
    # Never write a bundle the runtime would refuse to open (ModelBundle.open checks the same).
    _known_size.check_calibration(entry, f"{model_file}: fitted size_calibration")
    if progress:
        progress(f"size calibration: factor {entry['factor']:.4f} (bias before "
                 f"{100 * entry['bias_before']:+.2f}%), log std {entry['log_std']:.4f}; "
                 f"uncertainty scales: landmarks {entry['posterior_scale']:.3f}, surface "
                 f"{entry['surface_scale']:.3f}")
    return entry


def write(model_dir: os.PathLike | str, project_data: os.PathLike | str,
          out: os.PathLike | str | None = None, data: os.PathLike | str | None = None,
          head: bool = True, progress=None) -> Path:
    """Make the bundle of a built model directory (``model.fsm``, ``mean_texture.png``,
    ``dataset/``) into ``out`` (default ``<model_dir>/bundle``), replacing it atomically.
    ``head``: also build the head assets from the open data ``data`` (default
    ``$FACESKETCH_DATA``, else ../shared/data)."""
    folder = _folder.of(model_dir)
    project_data = Path(project_data)
    out = Path(out) if out else folder.bundle_dir
    subjects_doc = folder.subjects_doc()
    subjects = subjects_doc["subjects"]
    train = [s for s in subjects if s["split"] == "train"]
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    (tmp / _bundle.TEXTURE_DIR).mkdir(parents=True)
    try:
        shutil.copyfile(folder.model_file, tmp / _bundle.MODEL_FILE)
        shutil.copyfile(folder.mean_texture_file, tmp / _bundle.MEAN_TEXTURE)
        for name in _bundle.TABLES:
            shutil.copyfile(project_data / name, tmp / name)
        (tmp / _bundle.CREDITS).write_text(_bundle.CREDITS_TEXT, encoding="utf-8")
        entries = []
        for s in train:
            # subjects beyond the build's texture_count share a textured subject's file
            rel = f"{_bundle.TEXTURE_DIR}/{Path(s['texture']).name}"
            if not (tmp / rel).is_file():
                shutil.copyfile(folder.dataset_file(s["texture"]), tmp / rel)
            entry = {"subject_id": s["subject_id"], "gender": s["gender"],
                     "ethnicity": s["ethnicity"], "texture": rel}
            if "skin" in s and "tone" in s:
                entry["skin"] = s["skin"]
                entry["tone"] = s["tone"]
            entries.append(entry)
        head_doc = _write_head(tmp, data, train, progress) if head else None
        files = {p.relative_to(tmp).as_posix(): p.stat().st_size
                 for p in sorted(tmp.rglob("*")) if p.is_file()
                 and not p.relative_to(tmp).as_posix().startswith(_bundle.HEAD_DIR + "/")}
        doc = {"format": _bundle.FORMAT, "version": _bundle.VERSION, "files": files,
               "subjects": entries,
               "summary": _summary(subjects),
               "texture_size": subjects_doc.get("settings", {}).get("texture_size")}
        if head_doc is not None:
            doc["head"] = head_doc
        doc["size_calibration"] = _size_calibration(folder.model_file,
                                                    folder.vertices_file("train"), progress)
        (tmp / _bundle.MANIFEST).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
        old = out.with_name(f".{out.name}.old-{os.getpid()}")
        if out.exists():
            os.replace(out, old)
        os.replace(tmp, out)
        if old.exists():
            shutil.rmtree(old)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out
