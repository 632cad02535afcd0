"""``tools/facesketch bench``: median timings per stage (benchmarks, not tests). bpy-free."""

from __future__ import annotations

import statistics
import tempfile
import time

import numpy as np

from ..core import reconstruct as _rec
from ..core import images as _images
from ..building import model_folder as _folder


def _median_ms(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1000.0)
    return statistics.median(times)


def subdivide(vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Midpoint subdivision (every triangle into 4). Original vertices keep their indices; the
    returned ``edges`` (#E by 2) give each new vertex's parents, so any per-vertex field (a
    subject's positions) subdivides the same way."""
    tri = np.asarray(triangles)
    e = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    edges, inv = np.unique(e, axis=0, return_inverse=True)
    inv = inv.reshape(3, -1).T + len(vertices)  # midpoint ids of edges (01, 12, 20)
    v = np.concatenate([vertices, 0.5 * (vertices[edges[:, 0]] + vertices[edges[:, 1]])])
    a, b, c = tri.T
    ab, bc, ca = inv.T
    f = np.concatenate([np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1),
                        np.stack([ca, bc, c], 1), np.stack([ab, bc, ca], 1)])
    return v, f.astype(np.int32), edges


def run(model: str | None = None, repeat: int = 15, build: bool = False, data: str | None = None,
        scaling: bool = True, print_fn=print) -> list[tuple[str, float]]:
    rows: list[tuple[str, float]] = []
    t0 = time.perf_counter()
    rec = _rec.Reconstructor(model)
    fs = rec.fs
    rows.append(("model load (Reconstructor, first)", (time.perf_counter() - t0) * 1000.0))
    rows.append(("model file load (median)",
                 _median_ms(lambda: fs.load_statistical_model(str(rec.model_file)), max(3, repeat // 3))))
    held = np.load(_folder.of(rec.model_dir).vertices_file("heldout"))
    x = held[0][rec.landmark_vertices]
    from ..core import landmark_file

    f = 0.7 * 1024 * 650 / 200
    cam = fs.Camera(fs.Projection.PERSPECTIVE, f, (512.0, 512.0), 1024, 1024)
    uv = np.asarray(fs.LandmarkEstimator.project(x, cam, np.array([0.0, 0.0, 650.0]), 0.0))
    lf = landmark_file.parse({"format": "facesketch.landmarks", "version": 1,
                              "image": {"width": 1024, "height": 1024},
                              "camera": {"model": "perspective", "focal_length_px": f},
                              "points": uv.tolist()}, "bench")
    rows.append(("landmarks -> 3D landmarks (perspective)", _median_ms(lambda: rec.landmarks3d(lf), repeat)))
    rows.append(("landmarks -> 3D landmarks (parallel)",
                 _median_ms(lambda: rec.landmarks3d(lf, "parallel"), repeat)))
    lm3 = np.asarray(rec.landmarks3d(lf).landmarks)
    s = _rec.Settings()
    rec.surface(lm3, "meshik", s)  # prepares the group's eigen-surfaces once
    for m in _rec.METHODS:
        rows.append((f"3D landmarks -> mesh ({m})", _median_ms(lambda m=m: rec.surface(lm3, m, s), repeat)))
    rows.append(("SurfaceSolver factorisation",
                 _median_ms(lambda: fs.SurfaceSolver(rec.mean, rec.triangles, rec.landmark_vertices), 5)))
    rows.append(("eigen-surfaces prepare (one group)",
                 _median_ms(lambda: rec.solver.prepare(fs.eigen_surfaces(rec.model.deformation_group(s.group))), 5)))
    rows.extend(_texture_rows(rec, lm3, s, repeat))
    rows.extend(_head_rows(rec, lm3, s, repeat))
    rows.extend(_detect_rows(rec, repeat))
    if scaling:
        rows.extend(_scaling(rec, repeat))
    if build:
        from ..building import dataset
        from ..core.paths import data_dir

        with tempfile.TemporaryDirectory() as tmp:
            report = dataset.build(data=data_dir(data), out=tmp, progress=None)
        for k, v in report["timings_ms"].items():
            rows.append((f"build-model: {k}", v))
    print_fn(f"{'stage':52s} {'median ms':>10s}")
    for name, ms in rows:
        print_fn(f"{name:52s} {ms:10.2f}")
    return rows


def _detect_rows(rec, repeat: int) -> list[tuple[str, float]]:
    """Landmark detection on the bundled 1024 x 1024 example sketch (when the model has a
    detector): the whole call from the PNG file, and the search alone on the decoded image."""
    from ..core.paths import project_data_dir

    if not rec.model.has_detector:
        return [("detect (no detector in the model)", float("nan"))]
    from ..core.detect import Detector

    det = Detector(statistical_model=rec.model)
    sketch = project_data_dir() / "example" / "sketch.png"
    img = _images.read_image(sketch)
    return [("detect 1024^2 sketch: read PNG + ASM search", _median_ms(lambda: det.detect(sketch), repeat)),
            ("detect 1024^2 sketch: ASM search only", _median_ms(lambda: det.native.detect(img), repeat))]


def _texture_rows(rec, lm3, settings, repeat: int) -> list[tuple[str, float]]:
    """Texture search + Poisson blending at 1024^2, the cartoon surface and texture."""
    from ..core import cartoon
    from ..core.paths import project_data_dir

    rows = []
    t0 = time.perf_counter()
    synth = rec.texture_synthesizer(1024)
    img, _ = synth.synthesize(lm3, settings.gender, settings.ethnicity, settings.skin_tone)
    rows.append(("texture 1024^2, first call (loads textures, masks)", (time.perf_counter() - t0) * 1000.0))
    rows.append(("texture 1024^2: search + Poisson blending (warm)",
                 _median_ms(lambda: synth.synthesize(lm3, settings.gender, settings.ethnicity,
                                                     settings.skin_tone), max(3, repeat // 3))))
    faces = sorted((project_data_dir() / "cartoon").glob("*/face.obj"))
    if faces:
        cs = cartoon.load_cs_face(faces[0], rec.triangles, rec.fs)
        for mode in cartoon.MODES:
            rows.append((f"cartoon surface ({mode})",
                         _median_ms(lambda mode=mode: cartoon.cartoon_surface(rec, cs, lm3, mode, 0.5, settings),
                                    repeat)))
        for color in cartoon.COLORS:
            rows.append((f"cartoon texture 1024^2 ({color})",
                         _median_ms(lambda color=color: synth.cartoon_texture(img, cs.texture, 0.5, color), 3)))
    return rows


def _head_rows(rec, lm3, settings, repeat: int) -> list[tuple[str, float]]:
    """The head output (issue 13): its geometry re-solve (the live-update share) and the whole
    head step at 1024^2 (geometry, parts, head texture, expressions), warm. Skipped, with a
    row saying so, when the bundle has no head assets."""
    from ..core import head

    try:
        hm = head.head_model(rec)
    except ValueError as exc:
        print(f"bench: no head rows ({exc})")
        return []
    face = np.asarray(rec.surface(lm3, "meshik", settings)[0])
    synth = rec.texture_synthesizer(1024)
    img, _ = synth.synthesize(lm3, settings.gender, settings.ethnicity, settings.skin_tone)
    hm.solve(face)

    def step():
        head.make_head(rec, face, head.DEFAULT_IRIS, head.DEFAULT_EYEBROWS, face_texture=img,
                       skin_rgb=np.asarray(rec.model.skin_tones.means)[settings.skin_tone])

    t0 = time.perf_counter()
    step()
    first = (time.perf_counter() - t0) * 1000.0
    return [("head: geometry re-solve (HeadModel.solve)", _median_ms(lambda: hm.solve(face), repeat)),
            ("head: whole head step 1024^2, first call", first),
            ("head: whole head step 1024^2 (warm)", _median_ms(step, max(3, repeat // 3)))]


def _scaling(rec, repeat: int) -> list[tuple[str, float]]:
    """The same MeshIK solve on a 4x subdivided template (about 8k vertices)."""
    fs = rec.fs
    tv = np.load(_folder.of(rec.model_dir).vertices_file("train"))
    v2, f2, edges = subdivide(rec.mean, rec.triangles)
    subs = np.concatenate([tv, 0.5 * (tv[:, edges[:, 0]] + tv[:, edges[:, 1]])], axis=1)
    m = rec.model
    model2 = fs.build_statistical_model(
        vertices=subs.reshape(len(tv), -1), triangles=f2, uv=np.zeros((len(v2), 2)),
        landmark_vertices=rec.landmark_vertices, landmark_names=list(m.landmark_names),
        regions=[("all", list(range(len(rec.landmark_vertices))))],
        gender=list(m.subject_gender), ethnicity=list(m.subject_ethnicity),
        age=np.asarray(m.subject_age), tones=np.asarray(m.subject_tones), skin_tone_components=3)
    mean2 = np.asarray(model2.mean_vertices)
    solver = fs.SurfaceSolver(mean2, f2, rec.landmark_vertices)
    ex = solver.prepare(fs.eigen_surfaces(model2.deformation_group("female_european")))
    held = np.load(_folder.of(rec.model_dir).vertices_file("heldout"))
    targets = held[0][rec.landmark_vertices]
    label = f"3D landmarks -> mesh (meshik, {len(v2)} vertices)"
    return [(label, _median_ms(lambda: solver.solve(ex, targets), max(3, repeat // 3))),
            (f"SurfaceSolver factorisation ({len(v2)} vertices)",
             _median_ms(lambda: fs.SurfaceSolver(mean2, f2, rec.landmark_vertices), 3))]


# ------------------------------------------------------------------- cold processes
_IMPORT_PROBE = """
import time, numpy
t0 = time.process_time()
import facesketch._core
from facesketch.core import native
native.load()
print(1000.0 * (time.process_time() - t0))
"""


def cold_import(repeat: int = 15, python: str | None = None) -> dict:
    """Cold import of the Blender-facing module, ``facesketch._core``, in fresh processes (numpy
    already imported, as in Blender): median / min / max CPU ms of the import itself, and the
    whole process against ``python -c "import numpy"``."""
    import os
    import sys

    python = python or sys.executable
    env = dict(os.environ)
    imp, proc, base = [], [], []
    for _ in range(repeat):
        out: list[str] = []
        proc.append(_run_measured([python, "-c", _IMPORT_PROBE], env, out)[0])
        imp.append(float(out[0].strip().splitlines()[-1]))
        base.append(_run_measured([python, "-c", "import numpy"], env)[0])
    stats = lambda v: _stats(v, 2)  # noqa: E731

    return {"import_core_cpu_ms": stats(imp), "process_cpu_ms": stats(proc),
            "baseline_python_numpy_cpu_ms": stats(base), "runs": repeat, "python": python}


def _run_measured(cmd: list[str], env: dict, output: list | None = None) -> tuple[float, float, float]:
    """(CPU ms, wall ms, peak RSS MiB) of one whole child process (os.wait4's own rusage); its
    standard output is appended to ``output`` when given."""
    import os
    import subprocess

    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE if output is not None else subprocess.DEVNULL,
                         stderr=subprocess.PIPE, env=env)
    # Read the pipes without reaping the child (communicate() would), so wait4 gets its rusage.
    out = p.stdout.read() if output is not None else None
    err = p.stderr.read()
    _, status, ru = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    wall = (time.perf_counter() - t0) * 1000.0
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: exit {p.returncode}: {err.decode(errors='replace')[-300:]}")
    if output is not None:
        output.append(out.decode(errors="replace"))
    return (ru.ru_utime + ru.ru_stime) * 1000.0, wall, ru.ru_maxrss / 1024.0


def _stats(values, digits: int = 1) -> dict:
    return {"median": round(statistics.median(values), digits), "min": round(min(values), digits),
            "max": round(max(values), digits)}


def cold(repeat: int = 7, batch_size: int = 500, model: str | None = None) -> dict:
    """Cold whole-process costs of the command line (the cold-start issue's goals): CPU, wall
    and peak memory medians (min, max) of reconstruct (1024² texture), reconstruct --no-texture
    and detect on the bundled example, beside ``python -c pass``; and the batch throughput per
    core (one job) with a 512² texture and without."""
    import json
    import os
    import shutil
    import sys

    from pathlib import Path

    from ..core.paths import REPO_DIR

    example = REPO_DIR / "data" / "example"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    import facesketch

    # The child imports the same facesketch package as this process.
    env["PYTHONPATH"] = str(Path(facesketch.__path__[0]).parent)
    cli = [sys.executable, "-m", "facesketch.core.cli"]
    model_args = ["--model", str(model)] if model else []
    tmp = Path(tempfile.mkdtemp(prefix="facesketch-bench-"))
    cases = {
        "python -c pass": [sys.executable, "-c", "pass"],
        "reconstruct (1024² texture)": cli + ["reconstruct", str(example / "sketch_landmarks.json"),
                                               "--out", str(tmp / "r")] + model_args,
        "reconstruct --no-texture": cli + ["reconstruct", str(example / "sketch_landmarks.json"),
                                            "--out", str(tmp / "n"), "--no-texture"] + model_args,
        "detect (1024² sketch)": cli + ["detect", str(example / "sketch.png"), "--out",
                                        str(tmp / "d.json")] + model_args,
    }
    out: dict = {"runs": repeat, "cases": {}}
    try:
        for name, cmd in cases.items():
            _run_measured(cmd, env)  # warm the page cache and the .pyc files
            rows = [_run_measured(cmd, env) for _ in range(repeat)]

            out["cases"][name] = {k: _stats([r[i] for r in rows])
                                  for i, k in enumerate(("cpu_ms", "wall_ms", "peak_mib"))}
        base = out["cases"]["python -c pass"]["cpu_ms"]["median"]
        for c in out["cases"].values():
            c["cpu_ratio_to_python"] = round(c["cpu_ms"]["median"] / max(base, 1e-9), 1)
        # Batch throughput: jittered copies of the example's landmarks.
        doc = json.loads((example / "sketch_landmarks.json").read_text())
        rng = np.random.default_rng(0)
        inputs = tmp / "batch_in"
        inputs.mkdir()
        for i in range(batch_size):
            d = {"format": doc["format"], "version": doc["version"],
                 "image": {"width": doc["image"]["width"], "height": doc["image"]["height"]},
                 "points": [None if p is None else [p[0] + rng.normal(0, 2), p[1] + rng.normal(0, 2)]
                            for p in doc["points"]]}
            (inputs / f"s{i:04d}.json").write_text(json.dumps(d))
        for label, extra in (("batch, 512² texture", ["--texture-size", "512"]),
                             ("batch, no texture", ["--no-texture"])):
            dest = tmp / label.replace(" ", "_").replace(",", "").replace("²", "")
            cmd = cli + ["reconstruct-batch", str(inputs), "--out", str(dest), "--quiet",
                         "--jobs", "1"] + extra + model_args
            cpu, wall, peak = _run_measured(cmd, env)
            rep = json.loads((dest / "batch_report.json").read_text())
            out["cases"][label] = {"items": batch_size, "per_second_wall": rep["per_second"],
                                   "per_second_per_core_cpu": round(batch_size / (cpu / 1000.0), 1),
                                   "process_cpu_ms": round(cpu, 1), "peak_mib": round(peak, 1)}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out

