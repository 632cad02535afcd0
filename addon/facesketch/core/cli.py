"""``tools/facesketch``: the command line (INTERFACE.md). bpy-free.

Exit status 0 on success; on bad input one line on stderr naming the file and the problem and
exit status 2, never a traceback.
"""

from __future__ import annotations

import os
import sys

if __name__ == "__main__" and len(sys.argv) > 1 and sys.argv[1] in (
        "reconstruct", "reconstruct-batch", "detect", "info"):
    # One-shot commands do no large BLAS work, and OpenBLAS's thread pool costs about 70 ms of
    # CPU when numpy is imported (measured: tools/facesketch bench --cold). Set before numpy.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import time
from pathlib import Path

from . import native as _native
from .paths import data_dir, model_dir
from . import images as _images
from . import options


class CliError(Exception):
    """A user-facing error: printed as one line, exit status 2."""


def _open_bundle(model: str | None):
    from . import bundle as _bundle

    try:
        return _bundle.ModelBundle.open(_bundle.resolve(model))
    except (FileNotFoundError, _bundle.BundleError) as exc:
        raise CliError(str(exc)) from exc


def model_summary(model: str | None = None) -> dict:
    """The ``info --json`` object (INTERFACE.md) for a model bundle."""
    fs = _native.load()
    b = _open_bundle(model)
    f = b.model_file
    m = fs.load_statistical_model(str(f))
    summary = b.summary

    def pca_info(p) -> dict:
        return {"components": p.num_components, "dimension": p.dimension,
                "explained_variance": round(p.explained_variance, 6)}

    meta = json.loads(m.metadata_json or "{}")
    return {
        "template": {"vertices": m.num_vertices, "triangles": m.num_triangles,
                     "landmarks": len(m.landmark_vertices)},
        "subjects": dict(summary),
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
        "detector": ({"trained": True,
                      "training_images": int(m.detector.num_training_images),
                      "shape_modes": int(m.detector.shape.num_components),
                      "format_version": int(fs.DETECTOR_FORMAT_VERSION)}
                     if m.has_detector else {"trained": False}),
        "model_format_version": int(fs.MODEL_FORMAT_VERSION),
        "model_file": str(f.resolve()),
        "bundle": str(b.root.resolve()),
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
    d = info.get("detector", {})
    print("  landmark detector: " + (f"ASM from {d['training_images']} sketches, "
                                     f"{d['shape_modes']} shape modes" if d.get("trained")
                                     else "none (build-model needs Blender for it)"))
    print("  skin-tone bases (sRGB): " + " ".join(
        "#%02x%02x%02x" % tuple(int(round(255 * c)) for c in t) for t in info["skin_tones"]))


def cmd_build_model(args) -> int:
    from ..building import dataset

    try:
        settings = dataset.config(args.config)
    except ValueError as exc:
        raise CliError(f"--config: {exc}") from None
    if args.texture_size:
        settings.texture_size = args.texture_size
    out = model_dir(args.out)
    say = None if args.quiet else print
    if args.bundle_only:
        from ..building import bundle_writer, model_folder
        from .paths import project_data_dir

        if not model_folder.of(out).is_built():
            raise CliError(f"{out}: no built model to make a bundle of (run build-model first)")
        try:
            bundle_writer.write(out, project_data_dir(), data=data_dir(args.data), progress=say)
        except FileNotFoundError as exc:
            raise CliError(str(exc)) from exc
        if not args.quiet:
            _print_summary(model_summary(str(out)))
        return 0
    try:
        dataset.build(data=data_dir(args.data), out=out, settings=settings, progress=say)
    except FileNotFoundError as exc:
        raise CliError(str(exc)) from exc
    if not args.no_detector:
        from ..building.detector_training import build_detector

        build_detector(out, blender=args.blender, jobs=args.jobs, progress=say)
    from ..building import bundle_writer
    from .paths import project_data_dir

    bundle_writer.write(out, project_data_dir(), data=data_dir(args.data), progress=say)
    if not args.quiet:
        _print_summary(model_summary(str(out)))
    return 0


def cmd_detect(args) -> int:
    from . import detect

    image = Path(args.sketch)
    out = Path(args.out)
    if out.exists() and out.is_dir():
        raise CliError(f"{out}: is a directory; --out names the landmark file to write")
    try:
        det = detect.Detector(args.model)
    except (FileNotFoundError, detect.DetectorMissing) as exc:
        raise CliError(str(exc)) from exc
    doc = detect.detect_file(image, out, initial=args.initial, detector=det)
    d = doc["detection"]
    flag = "  LOW CONFIDENCE: check the points" if d["low_confidence"] else ""
    if not args.quiet:
        print(f"{out}: 83 landmarks, confidence {d['confidence']:.2f}, "
              f"{d['timings_ms']['total']:.0f} ms{flag}")
    elif flag:
        print(f"facesketch: warning: {out}: low confidence {d['confidence']:.2f}", file=sys.stderr)
    return 0


def cmd_info(args) -> int:
    info = model_summary(args.model)
    if args.json:
        print(json.dumps(info))
    else:
        _print_summary(info)
    return 0


def cmd_bench(args) -> int:
    from ..evaluation import bench

    if args.cold:
        r = bench.cold(repeat=args.repeat if args.repeat != 15 else 7, model=args.model)
        print(f"cold processes ({r['runs']} runs each, after one warm-up), medians (min..max):")
        for name, c in r["cases"].items():
            if "cpu_ms" in c:
                print(f"  {name:30s} CPU {c['cpu_ms']['median']:7.1f} ms ({c['cpu_ms']['min']:.0f}.."
                      f"{c['cpu_ms']['max']:.0f}, {c['cpu_ratio_to_python']}x python)  wall "
                      f"{c['wall_ms']['median']:7.1f} ms  peak {c['peak_mib']['median']:6.1f} MiB")
            else:
                print(f"  {name:30s} {c['per_second_per_core_cpu']:6.1f} per second per core (CPU), "
                      f"{c['per_second_wall']}/s wall, peak {c['peak_mib']} MiB, {c['items']} items")
        return 0
    if args.cold_import:
        r = bench.cold_import(repeat=args.repeat)
        print(f"cold import of facesketch._core ({r['runs']} fresh processes of {r['python']}), CPU ms:")
        for k in ("import_core_cpu_ms", "process_cpu_ms", "baseline_python_numpy_cpu_ms"):
            v = r[k]
            print(f"  {k:32s} median {v['median']:8.2f}  min {v['min']:8.2f}  max {v['max']:8.2f}")
        return 0
    try:
        bench.run(model=args.model, repeat=args.repeat, build=args.build, data=args.data,
                  scaling=not args.no_scaling)
    except FileNotFoundError as exc:
        raise CliError(str(exc)) from exc
    return 0


def _write_outputs(out: Path, files: dict, inputs=()) -> None:
    """Write the outputs into ``out`` through safeio.write_dir: nothing half-written, nothing
    over an input; errors become one-line CliErrors."""
    from . import safeio

    try:
        safeio.write_dir(out, files, inputs=inputs)
    except safeio.OutputError as exc:
        raise CliError(str(exc)) from None


def _prepare(args):
    """Settings, model and cartoon of a reconstruct / reconstruct-batch command line."""
    from . import reconstruct

    settings = reconstruct.Settings(gender=args.gender, ethnicity=args.ethnicity,
                                    skin_tone=args.skin_tone, method=args.method,
                                    projection=args.projection, ipd_mm=args.ipd_mm,
                                    face_width_mm=args.face_width_mm)
    settings.validate()
    from . import head as _head

    try:
        _head.validate_options(args.output, args.iris, args.eyebrows)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    try:
        options.TEXTURE_SIZE.check(args.texture_size)
    except ValueError as exc:
        raise CliError(f"--texture-size: {exc}") from None
    _cartoon_weights(args)
    # the cartoon options default to None on the command line: given or not, never guessed
    if not args.cartoon and (args.cartoon_mode is not None or args.cartoon_color is not None
                             or args.cartoon_weight is not None):
        raise CliError("--cartoon-mode, --cartoon-weight and --cartoon-color need --cartoon CSFACE")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CliError(f"{out}: --out exists and is not a directory")
    return settings, out


def _cartoon_weights(args) -> list:
    """One weight per --cartoon (repeated --cartoon: one --cartoon-weight each, in order; one
    --cartoon: its weight, default 0.5), checked: each in [0, 1], summing to at most 1."""
    faces = args.cartoon or []
    weights = list(args.cartoon_weight or [])
    if len(faces) <= 1:
        if len(weights) > 1:
            raise CliError(f"--cartoon-weight given {len(weights)} times for one --cartoon")
        weights = weights or [options.CARTOON_WEIGHT.default]
    elif len(weights) != len(faces):
        raise CliError(f"{len(faces)} --cartoon CS-faces need one --cartoon-weight each, "
                       f"got {len(weights)}")
    try:
        return options.check_weights(weights)
    except ValueError as exc:
        raise CliError(f"--cartoon-weight: {exc}") from None


def _cartoon_request(args, cs):
    """The pipeline.Cartoon of the command line (``cs``: the loaded CS-faces, or None)."""
    from . import pipeline

    if not cs:
        return None
    weights = _cartoon_weights(args)
    face = cs[0] if len(cs) == 1 else list(zip(cs, weights))
    return pipeline.Cartoon(face, args.cartoon_mode or options.CARTOON_MODE.default, weights[0],
                            args.cartoon_color or options.CARTOON_COLOR.default)


def _load(args, settings):
    from . import cartoon, reconstruct

    try:
        # A one-shot run decodes only the large parts this request uses (the group's deformation
        # PCA; the linear baseline's PCA for --method linear and for a face's uncertainty,
        # uncertainty.py); the others are read through and checked (shapes, finite values)
        # without being kept. The small detector is decoded and validated too, so a crafted
        # model is refused by every command.
        rec = reconstruct.Reconstructor(args.model, groups=[settings.group],
                                        vertex_pca=args.method == "linear" or not args.cartoon,
                                        detector=True)
    except FileNotFoundError as exc:
        raise CliError(str(exc)) from exc
    cs = [cartoon.load_cs_face(c, rec.triangles, rec.fs) for c in args.cartoon or []] or None
    return rec, cs


def cmd_reconstruct(args) -> int:
    from . import landmark_file, pipeline, reconstruct

    t0 = time.perf_counter()
    settings, out = _prepare(args)
    lf = landmark_file.read(args.landmarks)
    rec, cs = _load(args, settings)
    t_load = time.perf_counter()
    request = pipeline.Request(
        landmarks=lf, settings=settings,
        texture_size=None if args.no_texture else args.texture_size,
        cartoon=_cartoon_request(args, cs), output=args.output, iris=args.iris,
        eyebrows=args.eyebrows, uncertainty=not args.no_uncertainty)
    from . import bundle as _bundle

    try:
        result = pipeline.run(rec, request)
    except _bundle.BundleError as exc:  # a missing or bad head asset: names the file
        raise CliError(str(exc)) from None
    except ValueError as exc:
        raise CliError(f"{args.landmarks}: {exc}") from exc
    except RuntimeError as exc:  # the solver's Error: diverged, singular, ...
        raise CliError(f"{args.landmarks}: {one_line(exc)}; the landmarks may not be a frontal "
                       "face: check their positions, or try --method rbf") from None
    head = {"format": "facesketch.report", "version": 1,
            "input": str(Path(args.landmarks).resolve()), "model_file": str(rec.model_file)}
    result.report["timings_ms"] = {"load": round((t_load - t0) * 1000.0, 3),
                                   **result.report["timings_ms"]}
    files = pipeline.files(result, head)
    report_doc = json.loads(files.pop("report.json"))
    t_write = time.perf_counter()

    def write_report(path):
        # Written last, so it can time the other writes and the whole process up to here.
        tm = report_doc["timings_ms"]
        tm["write"] = round((time.perf_counter() - t_write) * 1000.0, 3)
        tm["total"] = round((time.perf_counter() - t0) * 1000.0, 3)
        report_doc["process"] = process_stats()
        tm["process"] = report_doc["process"]["wall_ms"]
        Path(path).write_text(reconstruct.dumps(report_doc), encoding="utf-8")

    files["report.json"] = write_report
    _write_outputs(out, files, inputs=[args.landmarks, *(args.cartoon or [])])
    return 0


def cmd_reconstruct_batch(args) -> int:
    from . import batch, pipeline

    settings, out = _prepare(args)
    try:
        inputs = batch.list_inputs(args.inputs)
        batch.output_names(inputs)
    except (FileNotFoundError, ValueError) as exc:
        raise CliError(str(exc)) from exc
    if not inputs:
        raise CliError(f"{args.inputs}: no landmark files")
    if args.jobs < 1:
        raise CliError(f"--jobs must be at least 1, got {args.jobs}")
    rec, cs = _load(args, settings)
    job = batch.Job(settings, None if args.no_texture else args.texture_size,
                    _cartoon_request(args, cs), output=args.output, iris=args.iris,
                    eyebrows=args.eyebrows, uncertainty=args.uncertainty)
    report = batch.run(rec, job, inputs, out, jobs=args.jobs, progress=not args.quiet)
    for r in report["items"]:
        if r["status"] == "failed":
            print(f"facesketch: {r['error']}", file=sys.stderr)
    print(f"{out}: {report['done']} done, {report['skipped']} skipped, {report['failed']} failed "
          f"in {report['wall_s']:.1f} s ({report['per_second'] or 0:.1f}/s with {args.jobs} job(s))")
    return 2 if report["failed"] else 0


def process_stats() -> dict:
    """This process so far: wall ms since it started (the interpreter's start-up included), CPU
    ms (user + system) and peak resident memory (MiB)."""
    import os
    import resource

    ru = resource.getrusage(resource.RUSAGE_SELF)
    wall = None
    try:  # Linux: the process start time from /proc, in clock ticks since boot
        fields = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
        start = int(fields[19]) / os.sysconf("SC_CLK_TCK")
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        wall = round((uptime - start) * 1000.0, 1)
    except (OSError, ValueError, IndexError):
        pass
    return {"wall_ms": wall, "cpu_ms": round((ru.ru_utime + ru.ru_stime) * 1000.0, 1),
            "peak_rss_mib": round(ru.ru_maxrss / 1024.0, 1)}


def cmd_evaluate(args) -> int:
    from ..evaluation import evaluate
    from .paths import REPO_DIR

    out = Path(args.out) if args.out else REPO_DIR / "build" / "evaluation"
    if args.skin_tones:
        from ..evaluation import skin_tones

        skin_tones.evaluate(model=args.model, out=out,
                            figure=None if args.no_figures else REPO_DIR / "docs" / "skin_tones.png")
        return 0
    if args.detector:
        from . import detect
        from ..evaluation import detect_eval

        if args.subjects is not None or args.quick:
            raise CliError("--detector evaluates all held-out sketches: drop --subjects/--quick")
        try:
            detect_eval.evaluate(model=args.model, out=out, blender=args.blender,
                                 figures_dir=None if args.no_figures else REPO_DIR / "docs")
        except (FileNotFoundError, detect.DetectorMissing) as exc:
            raise CliError(str(exc)) from exc
        return 0
    # Full runs write the figures into docs/; partial runs beside the results; --quick none.
    if args.quick:
        figures = None
    elif args.subjects is None:
        figures = REPO_DIR / "docs"
    else:
        figures = out / "figures"
    try:
        evaluate.evaluate(model=args.model, out=out, n_subjects=args.subjects, quick=args.quick,
                          figures_dir=figures)
    except FileNotFoundError as exc:
        raise CliError(str(exc)) from exc
    return 0
# ---- end evaluate ------------------------------------------------------------------------


def cmd_package_addon(args) -> int:
    from . import bundle as _bundle
    from ..building import package

    say = None if args.quiet else print
    try:
        info = package.build_extension(args.out, model=args.model, build_dir=args.build_dir,
                                       blender=args.blender, progress=say)
    except (package.PackageError, _bundle.BundleError, FileNotFoundError) as exc:
        raise CliError(str(exc)) from exc
    print(f"{info['zip']}: {info['files']} files, {info['bytes'] / 2**20:.1f} MiB, wheels "
          f"{', '.join(info['wheels'])} (built and validated by {info['tool']})")
    return 0


def cmd_package_wheels(args) -> int:
    from ..building import package

    try:
        wheels = package.build_wheels(args.out, build_dir=args.build_dir)
    except package.PackageError as exc:
        raise CliError(str(exc)) from exc
    for w in wheels:
        print(w)
    return 0


def cmd_make_cs_face(args) -> int:
    from . import wrap

    return wrap.cli(args)


def _reconstruct_options(r) -> None:
    """The options reconstruct and reconstruct-batch share (INTERFACE.md's words)."""
    r.add_argument("--model", help="model bundle or model directory (default build/model)")
    o = options
    for opt in (o.GENDER, o.ETHNICITY, o.SKIN_TONE, o.METHOD, o.PROJECTION, o.IPD_MM,
                o.FACE_WIDTH_MM):
        r.add_argument(f"--{opt.name}", **opt.cli())
    r.add_argument("--no-texture", action="store_true", help="write no texture and no material")
    r.add_argument("--texture-size", **o.TEXTURE_SIZE.cli())
    r.add_argument("--cartoon", default=None, metavar="CSFACE", action="append",
                   help="a CS-face OBJ on the template topology (texture beside it); repeat "
                        "it to blend several, with one --cartoon-weight each (sum <= 1)")
    r.add_argument("--cartoon-mode", **{**o.CARTOON_MODE.cli(), "default": None})
    r.add_argument("--cartoon-weight", type=float, default=None, action="append",
                   help="0 = human .. 1 = cartoon (0.5); once per --cartoon")
    r.add_argument("--cartoon-color", **{**o.CARTOON_COLOR.cli(), "default": None})
    for opt in (o.OUTPUT, o.IRIS, o.EYEBROWS):
        r.add_argument(f"--{opt.name}", **opt.cli())


class _Parser(argparse.ArgumentParser):
    """argparse with INTERFACE.md's error contract: one line on stderr, exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="facesketch", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build-model",
                       help="build the dataset, the statistical model and the landmark detector")
    b.add_argument("--data", help="open data directory (default $FACESKETCH_DATA, else ../shared/data)")
    b.add_argument("--out", help="output directory (default $FACESKETCH_MODEL, else build/model)")
    b.add_argument("--texture-size", type=int, default=0, help="dataset texture size (512)")
    b.add_argument("--config", default="paper", metavar="paper|wide",
                   help="training population: paper (the paper's 100 subjects, the default) or "
                        "wide (600 wider faces; README, Issue 14)")
    b.add_argument("--quiet", action="store_true", help="print nothing")
    b.add_argument("--no-detector", action="store_true",
                   help="skip the landmark detector (its training sketches need Blender)")
    b.add_argument("--blender", help="Blender executable (default $BLENDER, else blender on PATH)")
    b.add_argument("--jobs", type=int, default=2, help="parallel Blender renders (2)")
    b.add_argument("--bundle-only", action="store_true",
                   help="only remake the runtime bundle (with the head assets) of a built model")
    b.set_defaults(func=cmd_build_model)
    de = sub.add_parser("detect", help="find the 83 landmarks in a sketch image (ASM)")
    de.add_argument("sketch", help="the sketch image (PNG, JPEG, ...; dark lines on light paper)")
    de.add_argument("--out", required=True, help="landmark file to write (INTERFACE.md)")
    de.add_argument("--initial", help="landmark file whose points start the search")
    de.add_argument("--model", help="model directory or file (default build/model)")
    de.add_argument("--quiet", action="store_true", help="print only warnings")
    de.set_defaults(func=cmd_detect)
    i = sub.add_parser("info", help="summarise the built model")
    i.add_argument("--json", action="store_true", help="one JSON object (INTERFACE.md)")
    i.add_argument("--model", help="model directory or file (default build/model)")
    i.set_defaults(func=cmd_info)
    r = sub.add_parser("reconstruct", help="sketch landmarks -> textured 3D face")
    r.add_argument("landmarks", help="landmark file (INTERFACE.md)")
    r.add_argument("--out", required=True, help="output directory")
    r.add_argument("--no-uncertainty", action="store_true",
                   help="do not write uncertainty.npz (the face's per-vertex std, ~5 ms CPU)")
    _reconstruct_options(r)
    r.set_defaults(func=cmd_reconstruct)
    rb = sub.add_parser("reconstruct-batch",
                        help="many landmark files, one model load: OUT/<name>/ per input")
    rb.add_argument("inputs", metavar="LIST|DIR",
                    help="a folder of landmark files (*.json) or a text file listing them")
    rb.add_argument("--out", required=True, help="output folder (OUT/<name>/ per input)")
    rb.add_argument("--jobs", type=int, default=1, help="worker processes (1)")
    rb.add_argument("--quiet", action="store_true", help="no progress bar")
    rb.add_argument("--uncertainty", action="store_true",
                    help="also write each face's uncertainty.npz (off in a batch: ~5 ms CPU an "
                         "item)")
    _reconstruct_options(rb)
    rb.set_defaults(func=cmd_reconstruct_batch)
    be = sub.add_parser("bench", help="timing table (medians)")
    be.add_argument("--model", help="model directory or file (default build/model)")
    be.add_argument("--repeat", type=int, default=15, help="runs per timed stage (15)")
    be.add_argument("--no-scaling", action="store_true", help="skip the 8k-vertex template")
    be.add_argument("--build", action="store_true", help="also time build-model from the raw data")
    be.add_argument("--data", help="open data directory for --build")
    be.add_argument("--cold", action="store_true",
                    help="whole-process CPU, wall and memory of reconstruct/detect, and batch rates")
    be.add_argument("--cold-import", action="store_true",
                    help="CPU cost of importing facesketch._core in fresh processes")
    be.set_defaults(func=cmd_bench)
    # ---- evaluate
    ev = sub.add_parser("evaluate", help="accuracy table on the held-out faces (paper section 8)")
    ev.add_argument("--model", help="model directory or file (default build/model)")
    ev.add_argument("--out", help="output directory (default build/evaluation)")
    ev.add_argument("--subjects", type=int, default=None, help="first N held-out subjects (30)")
    ev.add_argument("--quick", action="store_true", help="5 subjects, 1 px noise only, no figures")
    ev.add_argument("--detector", action="store_true",
                    help="evaluate the landmark detector on the held-out sketches instead: the "
                         "in-style set and the style-shifted ones (creases, thick, broken, hair, "
                         "scan, sketchy, warp), per set and region (renders them with Blender "
                         "on first use)")
    ev.add_argument("--skin-tones", action="store_true",
                    help="check that every skin-tone swatch sets the skin: the forehead median's "
                         "CIEDE2000 to the swatch for all gender x ethnicity x tone "
                         "(figure docs/skin_tones.png unless --no-figures)")
    ev.add_argument("--blender", help="Blender executable for --detector")
    ev.add_argument("--no-figures", action="store_true",
                    help="with --detector or --skin-tones: no figure")
    ev.set_defaults(func=cmd_evaluate)
    # ---- end evaluate
    mc = sub.add_parser("make-cs-face", help="wrap any face/head mesh (OBJ, glTF) as a CS-face")
    mc.add_argument("mesh", help="the character mesh (.obj, .gltf, .glb; mm, +Y up, face toward +Z)")
    mc.add_argument("--out", required=True, help="output folder (face.obj, texture.png, fit.json)")
    mc.add_argument("--landmarks", help="83 landmarks on the mesh instead of detecting them: a "
                                        "3D landmark JSON, or a wrap's edited front_landmarks.json")
    mc.add_argument("--texture-size", type=int, default=512, help="texture side in pixels (512)")
    mc.add_argument("--model", help="model directory or file (default build/model)")
    mc.add_argument("--quiet", action="store_true", help="no progress on stderr")
    mc.set_defaults(func=cmd_make_cs_face)
    pa = sub.add_parser("package-addon", help="build the Blender extension zip (wheels + model)")
    pa.add_argument("--out", required=True, help="the .zip to write")
    pa.add_argument("--model", help="model bundle to ship (default: build/model/bundle)")
    pa.add_argument("--build-dir", help="CMake build folder with the modules (default: build)")
    pa.add_argument("--blender", help="Blender 4.2+ whose extension tool builds the zip")
    pa.add_argument("--quiet", action="store_true", help="no progress lines")
    pa.set_defaults(func=cmd_package_addon)
    pw = sub.add_parser("package-wheels", help="build the manylinux wheels of the runtime")
    pw.add_argument("--out", required=True, help="folder for the wheels")
    pw.add_argument("--build-dir", help="CMake build folder with the modules (default: build)")
    pw.set_defaults(func=cmd_package_wheels)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (CliError, _native.NativeModuleMissing, ValueError, OSError, ArithmeticError,
            RuntimeError, MemoryError) as exc:  # RuntimeError: the native core's Error
        print(f"facesketch: {one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # noqa: BLE001 - a bug: one line, exit 70 (FACESKETCH_DEBUG=1: traceback)
        if os.environ.get("FACESKETCH_DEBUG"):
            raise
        print(f"facesketch: internal error: {type(exc).__name__}: {one_line(exc)} (please report "
              "it; FACESKETCH_DEBUG=1 shows where)", file=sys.stderr)
        return 70


_CONTROL = {c: f"\\x{c:02x}" for c in [*range(0, 32), 127, *range(128, 160)]}


def one_line(exc) -> str:
    """An exception's message as one line: its first line, control characters escaped (input
    echoed in a message cannot drive the terminal); MemoryError says what ran out."""
    if isinstance(exc, MemoryError):
        return f"out of memory ({exc or 'the input is too large'})"
    text = str(exc).strip()
    first = text.splitlines()[0] if text else type(exc).__name__
    return first.translate(_CONTROL)


if __name__ == "__main__":
    sys.exit(main())
