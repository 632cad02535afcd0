"""Cold start and batch (the cold-start issue): reconstruct-batch, lazy model sections, the
process figures in report.json. Every CLI case runs the real command line in a subprocess."""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO

TOOL = REPO / "tools" / "facesketch"
EXAMPLE = REPO / "data" / "example"


def run(*args, timeout=600):
    return subprocess.run([str(TOOL), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=str(REPO))


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Five jittered copies of the example's landmarks and one broken file."""
    d = tmp_path_factory.mktemp("batch_in")
    doc = json.loads((EXAMPLE / "sketch_landmarks.json").read_text())
    rng = np.random.default_rng(3)
    for i in range(5):
        e = {"format": doc["format"], "version": doc["version"],
             "image": {"width": doc["image"]["width"], "height": doc["image"]["height"]},
             "points": [None if p is None else [p[0] + rng.normal(0, 3), p[1] + rng.normal(0, 3)]
                        for p in doc["points"]]}
        (d / f"face_{i}.json").write_text(json.dumps(e))
    (d / "broken.json").write_text('{"format": "facesketch.landmarks", "version": 1, "points": []}')
    return d


def test_batch_equals_single_runs_and_resumes(inputs, tmp_path, model_dir):
    out = tmp_path / "out"
    r = run("reconstruct-batch", inputs, "--out", out, "--texture-size", "64", "--quiet")
    assert r.returncode == 2, r.stderr  # the broken input fails, the others are done
    err = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and "broken.json" in err[0], r.stderr
    rep = json.loads((out / "batch_report.json").read_text())
    assert (rep["done"], rep["failed"], rep["skipped"]) == (5, 1, 0)
    assert not (out / "broken").exists()
    assert not list(out.glob(".facesketch-batch-*"))
    # Each output equals a single reconstruct of the same file.
    single = tmp_path / "single"
    r1 = run("reconstruct", inputs / "face_2.json", "--out", single, "--texture-size", "64")
    assert r1.returncode == 0, r1.stderr
    for f in ("face.obj", "face.mtl", "landmarks3d.json", "face_texture.png"):
        assert (out / "face_2" / f).read_bytes() == (single / f).read_bytes(), f
    # Resumable: a second run skips the finished ones; a stale temp folder is cleared.
    (out / ".facesketch-batch-face_0-stale").mkdir()
    before = (out / "face_1" / "report.json").stat().st_mtime_ns
    r = run("reconstruct-batch", inputs, "--out", out, "--texture-size", "64", "--quiet")
    rep = json.loads((out / "batch_report.json").read_text())
    assert (rep["done"], rep["skipped"], rep["failed"]) == (0, 5, 1)
    assert (out / "face_1" / "report.json").stat().st_mtime_ns == before
    assert not list(out.glob(".facesketch-batch-*"))


def test_batch_jobs_and_list_files(inputs, tmp_path, model_dir):
    listing = tmp_path / "list.txt"
    rel = os.path.relpath(inputs, tmp_path)
    listing.write_text("# two of them\n\n" + f"{rel}/face_0.json\n{inputs}/face_3.json\n")
    a, b = tmp_path / "a", tmp_path / "b"
    r = run("reconstruct-batch", listing, "--out", a, "--no-texture", "--quiet")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in a.iterdir()) == ["batch_report.json", "face_0", "face_3"]
    r = run("reconstruct-batch", listing, "--out", b, "--no-texture", "--jobs", "2", "--quiet")
    assert r.returncode == 0, r.stderr
    for n in ("face_0", "face_3"):
        assert (a / n / "face.obj").read_bytes() == (b / n / "face.obj").read_bytes()
        assert not (a / n / "face_texture.png").exists()
    dup = tmp_path / "dup.txt"
    dup.write_text(f"{inputs}/face_0.json\n{inputs}/face_0.json\n")
    r = run("reconstruct-batch", dup, "--out", tmp_path / "c", "--no-texture")
    assert r.returncode == 2 and "same output name" in r.stderr and not (tmp_path / "c").exists()
    r = run("reconstruct-batch", tmp_path / "nowhere", "--out", tmp_path / "c")
    assert r.returncode == 2 and "nowhere" in r.stderr
    r = run("reconstruct-batch", inputs, "--out", tmp_path / "c", "--jobs", "0")
    assert r.returncode == 2 and "--jobs" in r.stderr


def test_report_has_the_whole_process(tmp_path, model_dir):
    r = run("reconstruct", EXAMPLE / "sketch_landmarks.json", "--out", tmp_path, "--texture-size", "64")
    assert r.returncode == 0, r.stderr
    rep = json.loads((tmp_path / "report.json").read_text())
    t, p = rep["timings_ms"], rep["process"]
    for k in ("load", "landmarks3d", "surface", "texture", "write", "total", "process"):
        assert isinstance(t[k], (int, float)) and t[k] >= 0, k
    assert p["wall_ms"] >= t["total"] - 10.0  # the process started before main() did
    assert p["cpu_ms"] > 0 and 10 < p["peak_rss_mib"] < 4096


def test_lazy_sections_give_the_same_faces(native, model_dir):
    from facesketch.core import landmark_file, reconstruct

    lf = landmark_file.read(EXAMPLE / "sketch_landmarks.json")
    full = reconstruct.Reconstructor(model_dir)
    lazy = reconstruct.Reconstructor(model_dir, groups=["female_european"], vertex_pca=False,
                                     detector=False)
    loaded = {d.group: d.loaded for d in lazy.model.deformation}
    assert loaded["female_european"] and not loaded["male_asian"] and not lazy.model.has_detector
    for gender, eth in (("female", "european"), ("male", "asian")):  # preloaded, then lazy
        for method in ("meshik", "linear"):
            s = reconstruct.Settings(gender=gender, ethnicity=eth, method=method)
            a = full.reconstruct(lf, s)
            b = lazy.reconstruct(lf, s)
            assert np.array_equal(a.vertices, b.vertices), (gender, eth, method)
    assert {d.group: d.loaded for d in lazy.model.deformation}["female_european"]


def test_api_batch(inputs, tmp_path, model_dir):
    import facesketch.api as fsk

    fs = fsk.FaceSketch(model_dir)
    paths = [inputs / "face_0.json", inputs / "face_1.json"]
    rep = fs.reconstruct_batch(paths, tmp_path / "o", texture_size=None, method="rbf")
    assert rep["done"] == 2 and (tmp_path / "o" / "face_1" / "face.obj").is_file()
    again = fs.reconstruct_batch(paths, tmp_path / "o", texture_size=None, method="rbf")
    assert again["skipped"] == 2


def test_uncertainty_is_opt_in_for_a_batch_and_opt_out_for_one_face(inputs, tmp_path, model_dir):
    """A batch writes uncertainty.npz only with --uncertainty (throughput); a single reconstruct
    writes it unless --no-uncertainty; with it, the batch's file equals the single run's."""
    import facesketch.api as fsk

    paths = [inputs / "face_0.json"]
    fs = fsk.FaceSketch(model_dir)
    fs.reconstruct_batch(paths, tmp_path / "plain", texture_size=None)
    assert (tmp_path / "plain" / "face_0" / "face.obj").is_file()
    assert not (tmp_path / "plain" / "face_0" / "uncertainty.npz").exists()
    r = run("reconstruct-batch", inputs, "--out", tmp_path / "unc", "--no-texture", "--quiet",
            "--uncertainty")
    assert r.returncode == 2, r.stderr  # broken.json
    single = tmp_path / "single"
    assert run("reconstruct", inputs / "face_0.json", "--out", single, "--no-texture").returncode == 0
    a = np.load(tmp_path / "unc" / "face_0" / "uncertainty.npz")
    b = np.load(single / "uncertainty.npz")
    assert np.array_equal(a["uncertainty_mm"], b["uncertainty_mm"])
    assert float(a["uncertainty_mm"].mean()) > 0.1
    none = tmp_path / "none"
    r = run("reconstruct", inputs / "face_0.json", "--out", none, "--no-texture", "--no-uncertainty")
    assert r.returncode == 0, r.stderr
    assert (none / "face.obj").is_file() and not (none / "uncertainty.npz").exists()
    assert "uncertainty" not in json.loads((none / "report.json").read_text())
