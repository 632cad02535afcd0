"""``tools/facesketch``: the command line (INTERFACE.md). bpy-free.

Exit status 0 on success; on bad input one line on stderr naming the file and the problem and
exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

from . import native as _native
from .paths import data_dir, model_dir


class CliError(Exception):
    """A user-facing error: printed as one line, exit status 2."""


def _model_paths(model: str | None) -> tuple[Path, Path]:
    d = Path(model_dir(model))
    f = d / "model.fsm" if d.is_dir() or not d.suffix else d
    if f.suffix == ".fsm":
        d = f.parent
    if not f.is_file():
        raise CliError(f"{f}: model file not found; build it with `tools/facesketch build-model`")
    return d, f


def model_summary(model: str | None = None) -> dict:
    """The ``info --json`` object (INTERFACE.md) for a built model."""
    fs = _native.load()
    d, f = _model_paths(model)
    m = fs.load_statistical_model(str(f))
    subjects_file = d / "dataset" / "subjects.json"
    if not subjects_file.is_file():
        raise CliError(f"{subjects_file}: dataset description not found; rebuild the model")
    subjects = json.loads(subjects_file.read_text())["subjects"]
    train = [s for s in subjects if s["split"] == "train"]
    held = [s for s in subjects if s["split"] == "heldout"]

    def pca_info(p) -> dict:
        return {"components": p.num_components, "dimension": p.dimension,
                "explained_variance": round(p.explained_variance, 6)}

    meta = json.loads(m.metadata_json or "{}")
    return {
        "template": {"vertices": m.num_vertices, "triangles": m.num_triangles,
                     "landmarks": len(m.landmark_vertices)},
        "subjects": {
            "train": len(train), "heldout": len(held),
            "female": sum(s["gender"] == "female" for s in train),
            "male": sum(s["gender"] == "male" for s in train),
            "by_ethnicity": {e: sum(s["ethnicity"] == e for s in train)
                             for e in ("european", "african", "asian")},
            "age_years": {"min": round(min(s["age_years"] for s in train), 1),
                          "max": round(max(s["age_years"] for s in train), 1)},
            "heldout_female": sum(s["gender"] == "female" for s in held),
            "heldout_male": sum(s["gender"] == "male" for s in held),
        },
        "landmark_pca": pca_info(m.landmark_pca),
        "regional_landmark_pca": {r.name: pca_info(r.pca) for r in m.regions},
        "vertex_pca": pca_info(m.vertex_pca),
        "deformation_pca": {d_.group: {"subjects": len(d_.subjects),
                                       "log_rotation": pca_info(d_.log_rotation),
                                       "stretch": pca_info(d_.stretch)}
                            for d_ in m.deformation},
        "skin_tones": [[round(float(c), 4) for c in row] for row in m.skin_tones.means],
        "skin_tone_weights": [round(float(w), 4) for w in m.skin_tones.weights],
        "registration": meta.get("registration", {}),
        "model_format_version": int(fs.MODEL_FORMAT_VERSION),
        "model_file": str(f.resolve()),
    }


def _print_summary(info: dict) -> None:
    s = info["subjects"]
    print(f"FaceSketch model: {info['model_file']}")
    print(f"  template: {info['template']['vertices']} vertices, "
          f"{info['template']['triangles']} triangles, {info['template']['landmarks']} landmarks")
    print(f"  training subjects: {s['train']} ({s['female']} female, {s['male']} male; "
          + ", ".join(f"{k} {v}" for k, v in s["by_ethnicity"].items())
          + f"; ages {s['age_years']['min']}-{s['age_years']['max']}), held-out: {s['heldout']}")
    lp = info["landmark_pca"]
    print(f"  landmark PCA: {lp['components']} components, "
          f"{100 * lp['explained_variance']:.1f}% of the variance")
    for g, d in info["deformation_pca"].items():
        print(f"  deformation PCA {g:16s} ({d['subjects']:3d} subjects): log R "
              f"{d['log_rotation']['components']:2d} comps {100 * d['log_rotation']['explained_variance']:.1f}%, "
              f"S {d['stretch']['components']:2d} comps {100 * d['stretch']['explained_variance']:.1f}%")
    print("  skin-tone bases (sRGB): " + " ".join(
        "#%02x%02x%02x" % tuple(int(round(255 * c)) for c in t) for t in info["skin_tones"]))


def cmd_build_model(args) -> int:
    from . import dataset

    settings = dataset.BuildSettings()
    if args.texture_size:
        settings.texture_size = args.texture_size
    out = model_dir(args.out)
    try:
        dataset.build(data=data_dir(args.data), out=out, settings=settings,
                      progress=None if args.quiet else print)
    except FileNotFoundError as exc:
        raise CliError(str(exc)) from exc
    if not args.quiet:
        _print_summary(model_summary(str(out)))
    return 0


def cmd_info(args) -> int:
    info = model_summary(args.model)
    if args.json:
        print(json.dumps(info))
    else:
        _print_summary(info)
    return 0


def cmd_bench(args) -> int:
    fs = _native.load()
    _, f = _model_paths(args.model)
    rows = []
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        fs.load_statistical_model(str(f))
        times.append((time.perf_counter() - t0) * 1000.0)
    rows.append(("model load", statistics.median(times)))
    if args.build:
        from . import dataset

        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            report = dataset.build(data=data_dir(args.data), out=tmp, progress=None)
        for k, v in report["timings_ms"].items():
            rows.append((f"build-model: {k}", v))
    print(f"{'stage':40s} {'median ms':>10s}")
    for name, ms in rows:
        print(f"{name:40s} {ms:10.1f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="facesketch", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build-model", help="build the dataset and the statistical model")
    b.add_argument("--data", help="open data directory (default $FACESKETCH_DATA, else ../shared/data)")
    b.add_argument("--out", help="output directory (default $FACESKETCH_MODEL, else build/model)")
    b.add_argument("--texture-size", type=int, default=0, help="dataset texture size (512)")
    b.add_argument("--quiet", action="store_true", help="print nothing")
    b.set_defaults(func=cmd_build_model)
    i = sub.add_parser("info", help="summarise the built model")
    i.add_argument("--json", action="store_true", help="one JSON object (INTERFACE.md)")
    i.add_argument("--model", help="model directory or file (default build/model)")
    i.set_defaults(func=cmd_info)
    be = sub.add_parser("bench", help="timing table (medians)")
    be.add_argument("--model", help="model directory or file (default build/model)")
    be.add_argument("--repeat", type=int, default=7)
    be.add_argument("--build", action="store_true", help="also time build-model from the raw data")
    be.add_argument("--data", help="open data directory for --build")
    be.set_defaults(func=cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except CliError as exc:
        print(f"facesketch: {exc}", file=sys.stderr)
        return 2
    except _native.NativeModuleMissing as exc:
        print(f"facesketch: {exc}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:
        print(f"facesketch: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # facesketch Error from the native core
        print(f"facesketch: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
