"""Sketch sets (facesketch.building.sketches): style samplers, job lists, the cache key, the manifest.

Everything but the last test runs without Blender, on a small synthetic "model" folder; the last
renders one held-out subject of the built model with Blender (skipped without Blender).
"""

from __future__ import annotations

import importlib.util
import json
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO, _require
from facesketch.building import sketches as sk
from facesketch.core.obj import write_obj

#: The ranges the module docstring documents (train, heldout).
DOCUMENTED = {
    "train": dict(sizes=(512, 768, 1024), distance_mm=(450.0, 1000.0), field_fraction=(0.5, 0.8),
                  yaw_deg=(-5.0, 5.0), pitch_deg=(-5.0, 5.0), roll_deg=(-3.0, 3.0),
                  line_px_1024=((1.5, 3.0),), crease_deg=((130.0, 150.0),),
                  smooth_px_1024=((4.0, 10.0),)),
    "heldout": dict(sizes=(640, 1280), distance_mm=(450.0, 1000.0), field_fraction=(0.5, 0.8),
                    yaw_deg=(-5.0, 5.0), pitch_deg=(-5.0, 5.0), roll_deg=(-3.0, 3.0),
                    line_px_1024=((0.8, 1.2), (3.3, 4.5)),
                    crease_deg=((120.0, 128.0), (152.0, 160.0)),
                    smooth_px_1024=((0.0, 2.0), (12.0, 16.0))),
}
N_SAMPLES = 400


def samples(style: str, seed: int = 0, n: int = N_SAMPLES) -> list[dict]:
    return [sk.sample_style(style, seed, s, 0) for s in range(n)]


def inside(x: float, intervals) -> bool:
    return any(lo <= x <= hi for lo, hi in intervals)


def fake_model(root: Path, n: int = 3, split: str = "heldout") -> Path:
    """A model folder with what load_split reads: a 12 x 12 grid face of n subjects."""
    g = np.stack(np.meshgrid(np.linspace(-60, 60, 12), np.linspace(-80, 80, 12)), -1)
    base = np.concatenate([g.reshape(-1, 2), np.zeros((144, 1))], axis=1)
    quads = [(r * 12 + c, r * 12 + c + 1, (r + 1) * 12 + c + 1, (r + 1) * 12 + c)
             for r in range(11) for c in range(11)]
    tris = np.array([t for a, b, c_, d in quads for t in ((a, b, c_), (a, c_, d))])
    uv = (base[:, :2] - base[:, :2].min(0)) / np.ptp(base[:, :2], 0)
    (root / "dataset").mkdir(parents=True)
    write_obj(root / "mean_face.obj", base, tris, uv)
    rng = np.random.default_rng(7)
    np.save(root / "dataset" / f"{split}_vertices.npy", base[None] + rng.normal(0, 1, (n, 144, 3)))
    doc = {"format": "facesketch.dataset", "version": 1,
           "landmark_vertices": list(range(30, 113)),
           "subjects": [{"subject_id": f"fake_{k:03d}", "split": split} for k in range(n)]}
    (root / "dataset" / "subjects.json").write_text(json.dumps(doc))
    return root


def png_bytes(gray: np.ndarray) -> bytes:
    """A minimal 8-bit grayscale PNG."""
    h, w = gray.shape

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))
    raw = b"".join(b"\0" + gray[r].astype(np.uint8).tobytes() for r in range(h))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


# ---------------------------------------------------------------- styles

def test_documented_ranges_are_the_samplers_ranges():
    for name, ranges in DOCUMENTED.items():
        st = sk.STYLES[name]
        for field, value in ranges.items():
            assert getattr(st, field) == value, (name, field)
    doc = sk.__doc__
    for line in ("{512, 768, 1024}", "{640, 1280}", "1.5 .. 3.0", "0.8 .. 1.2  or  3.3 .. 4.5",
                 "130 .. 150", "120 .. 128  or  152 .. 160", "4 .. 10", "0 .. 2  or  12 .. 16"):
        assert line in doc


@pytest.mark.parametrize("style", ["train", "heldout"])
def test_style_samplers_are_deterministic(style):
    a, b = samples(style, seed=3, n=20), samples(style, seed=3, n=20)
    assert a == b
    assert samples(style, seed=4, n=20) != a
    # a render's style does not depend on the others drawn
    assert sk.sample_style(style, 3, 17, 1) == sk.plan_items(
        [f"s{k}" for k in range(20)], variants=2, seed=3, style=style)[35]["style"]
    assert sk.sample_style("train", 3, 0, 0) != sk.sample_style("heldout", 3, 0, 0)


@pytest.mark.parametrize("style", ["train", "heldout"])
def test_styles_lie_within_the_documented_ranges(style):
    r = DOCUMENTED[style]
    sizes = set()
    for st in samples(style):
        assert st["style"] == style
        sizes.add(st["size"])
        assert st["size"] in r["sizes"]
        for key in ("distance_mm", "field_fraction", "yaw_deg", "pitch_deg", "roll_deg"):
            lo, hi = r[key]
            assert lo <= st[key] <= hi, key
        for key in ("line_px_1024", "crease_deg", "smooth_px_1024"):
            assert inside(st[key], r[key]), (key, st[key])
        scale = st["size"] / 1024
        assert st["focal_px"] == pytest.approx(
            st["field_fraction"] * st["size"] * st["distance_mm"] / 200.0)
        # a 200 mm field at the origin spans 50..80 % of the width
        assert 0.5 <= st["focal_px"] * 200.0 / st["distance_mm"] / st["size"] <= 0.8
        assert st["line_px"] == pytest.approx(max(1.0, st["line_px_1024"] * scale))
        assert st["smooth_px"] == pytest.approx(st["smooth_px_1024"] * scale)
        assert st["sampling_px"] == pytest.approx(10.0 * scale)
        assert abs(st["yaw_deg"]) <= 5 and abs(st["pitch_deg"]) <= 5 and abs(st["roll_deg"]) <= 3
    assert sizes == set(r["sizes"])
    # both intervals of a two-interval parameter are drawn
    for key in ("line_px_1024", "crease_deg", "smooth_px_1024"):
        for iv in r[key]:
            assert any(inside(st[key], [iv]) for st in samples(style)), (key, iv)


def test_heldout_line_crease_smoothing_are_disjoint_from_training():
    for key in ("line_px_1024", "crease_deg", "smooth_px_1024"):
        for lo, hi in getattr(sk.HELDOUT, key):
            for tlo, thi in getattr(sk.TRAIN, key):
                assert hi < tlo or lo > thi, (key, (lo, hi), (tlo, thi))
    train, held = samples("train"), samples("heldout")
    # also the line width actually drawn, per 1024 px (after the 1 px floor)
    for key, f in (("line", lambda s: s["line_px"] * 1024 / s["size"]),
                   ("crease", lambda s: s["crease_deg"]),
                   ("smooth", lambda s: s["smooth_px"] * 1024 / s["size"])):
        t = [f(s) for s in train]
        for s in held:
            assert not min(t) <= f(s) <= max(t), (key, f(s))
    assert min(s["line_px"] for s in train + held) >= sk.MIN_LINE_PX


def test_unknown_style_and_bad_arguments():
    with pytest.raises(ValueError, match="unknown sketch style"):
        sk.sample_style("comic", 0, 0, 0)
    with pytest.raises(ValueError, match="variants"):
        sk.plan_items(["a"], variants=0)
    with pytest.raises(ValueError, match="out of range"):
        sk.plan_items(["a", "b"], subjects=[2])


# ---------------------------------------------------------------- geometry

def test_rotation_convention():
    r = sk.model_rotation(90, 0, 0)
    assert np.allclose(r @ [0, 0, 1], [1, 0, 0])       # yaw: the face turns toward +X
    assert np.allclose(sk.model_rotation(0, 90, 0) @ [0, 1, 0], [0, 0, 1])  # pitch
    assert np.allclose(sk.model_rotation(0, 0, 90) @ [1, 0, 0], [0, 1, 0])  # roll
    r = sk.model_rotation(4, -3, 2)
    assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)
    # order: yaw first, then pitch, then roll
    assert np.allclose(r, sk.model_rotation(0, 0, 2) @ sk.model_rotation(0, -3, 0)
                       @ sk.model_rotation(4, 0, 0))


def test_project_points_is_a_centred_pinhole():
    st = {"size": 800, "distance_mm": 500.0, "focal_px": 1000.0, "yaw_deg": 0.0,
          "pitch_deg": 0.0, "roll_deg": 0.0}
    p = sk.project_points(np.array([[0.0, 0.0, 0.0], [50.0, 50.0, 0.0], [0.0, 0.0, 100.0]]), st)
    assert np.allclose(p, [[400, 400], [500, 300], [400, 400]])


# ---------------------------------------------------------------- jobs

def test_build_jobs_and_split(tmp_path):
    ids = list(range(1000, 1083))
    items = sk.plan_items(["a/b", "c"], variants=2, seed=5, style="train")
    assert [it["image"] for it in items] == ["a_b_v0.png", "a_b_v1.png", "c_v0.png", "c_v1.png"]
    assert [it["landmarks"] for it in items][0] == "a_b_v0.json"
    doc = sk.build_jobs(items, {0: "/x/s0.obj", 1: "/x/s1.obj"}, tmp_path, ids)
    assert doc["landmark_vertices"] == ids
    assert len(doc["jobs"]) == 4
    keys = {"obj", "out", "landmarks_out", "size", "distance_mm", "focal_px", "yaw_deg",
            "pitch_deg", "roll_deg", "line_px", "crease_deg", "smooth_px", "sampling_px", "loops"}
    for it, job in zip(items, doc["jobs"]):
        assert set(job) == keys
        assert job["obj"] == f"/x/s{it['subject']}.obj"
        assert Path(job["out"]) == tmp_path.resolve() / it["image"]
        assert Path(job["landmarks_out"]) == tmp_path.resolve() / it["landmarks"]
        for k in keys - {"obj", "out", "landmarks_out", "loops"}:
            assert job[k] == it["style"][k]
    json.dumps(doc)  # serialisable
    parts = sk.split_jobs(doc, 2)
    assert [len(p["jobs"]) for p in parts] == [2, 2]
    assert parts[0]["jobs"] == doc["jobs"][0::2] and parts[1]["jobs"] == doc["jobs"][1::2]
    assert len(sk.split_jobs(doc, 8)) == 4
    with pytest.raises(ValueError, match="83"):
        sk.build_jobs(items, {0: "a", 1: "b"}, tmp_path, ids[:80])


def test_feature_loops_match_make_example():
    path = REPO / "tools" / "make_example.py"
    spec = importlib.util.spec_from_file_location("make_example", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    ids = list(range(500, 583))
    assert sk.feature_loops(ids) == mod.feature_loops(ids)
    loops = sk.feature_loops(ids)
    assert loops[0] == {"vertices": ids[48:60], "closed": True}
    assert len(loops) == 5 and not any(lp["closed"] for lp in loops[1:])


# ---------------------------------------------------------------- cache key

def test_cache_key_changes_with_every_input():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(2, 90, 3))
    t = rng.integers(0, 90, size=(40, 3))
    ids = list(range(83))
    items = sk.plan_items(["a", "b"], 1, 0, "train")
    args = dict(split="train", style="train", seed=0, variants=1, items=items, vertices=v,
                triangles=t, landmark_vertices=ids, source=b"renderer")
    key = sk.sketch_set_key(**args)
    assert key == sk.sketch_set_key(**args) and len(key) == 64
    v2 = v.copy()
    v2[1, 5, 2] += 1e-6
    t2 = t.copy()
    t2[0, 0] = (t2[0, 0] + 1) % 90
    items2 = json.loads(json.dumps(items))
    items2[1]["style"]["line_px"] += 0.01
    changed = [dict(args, seed=1), dict(args, split="heldout"), dict(args, style="heldout"),
               dict(args, variants=2), dict(args, items=items2), dict(args, vertices=v2),
               dict(args, triangles=t2), dict(args, landmark_vertices=ids[::-1]),
               dict(args, source=b"renderer 2"), dict(args, vertices=v.astype(np.float32)),
               dict(args, items=sk.plan_items(["a", "b"], 1, 1, "train"))]
    keys = {sk.sketch_set_key(**c) for c in changed}
    assert key not in keys and len(keys) == len(changed)


def test_renderer_source_covers_the_blender_scripts():
    src = sk.renderer_source()
    for name in ("render_sketches.py", "fs_sketch.py", "fs_scene.py"):
        assert (sk.RENDERER_DIR / name).read_bytes() in src


# ---------------------------------------------------------------- manifest and checks

def write_manifest(folder: Path, **changes) -> None:
    doc = {"format": sk.FORMAT, "version": sk.VERSION, "split": "heldout", "seed": 0, "key": "k",
           "items": [{"subject": 0, "subject_id": "s", "image": "a.png", "landmarks": "a.json",
                      "style": {}}]}
    doc.update(changes)
    (folder / "manifest.json").write_text(json.dumps(doc))


def test_load_sketch_set_validates(tmp_path):
    with pytest.raises(FileNotFoundError):
        sk.load_sketch_set(tmp_path)
    write_manifest(tmp_path)
    assert sk.load_sketch_set(tmp_path)["items"][0]["image"] == "a.png"
    write_manifest(tmp_path, version=2)
    with pytest.raises(ValueError, match="unsupported sketch set manifest version 2"):
        sk.load_sketch_set(tmp_path)
    write_manifest(tmp_path, format="facesketch.landmarks")
    with pytest.raises(ValueError, match="not a FaceSketch sketch set"):
        sk.load_sketch_set(tmp_path)
    write_manifest(tmp_path, items=[{"image": "a.png"}])
    with pytest.raises(ValueError, match="item 0"):
        sk.load_sketch_set(tmp_path)
    (tmp_path / "manifest.json").write_text("{")
    with pytest.raises(ValueError, match="not a FaceSketch sketch set"):
        sk.load_sketch_set(tmp_path)


def test_check_item(tmp_path):
    style = {"size": 64, "distance_mm": 500.0, "focal_px": 300.0, "yaw_deg": 0.0,
             "pitch_deg": 0.0, "roll_deg": 0.0}
    item = {"image": "a.png", "landmarks": "a.json", "style": style}
    verts = np.random.default_rng(1).uniform(-40, 40, size=(83, 3))
    pts = sk.project_points(verts, style)
    (tmp_path / "a.png").write_bytes(png_bytes(np.full((64, 64), 255)))
    assert sk.png_info(tmp_path / "a.png") == (64, 64, 8, 0)

    def lm(points):
        (tmp_path / "a.json").write_text(json.dumps({
            "format": "facesketch.landmarks", "version": 1,
            "image": {"width": 64, "height": 64, "path": "a.png"},
            "camera": {"model": "perspective", "focal_length_px": 300.0,
                       "principal_point": [32, 32]},
            "points": [[float(x), float(y)] for x, y in points]}))
    lm(pts)
    assert sk.check_item(tmp_path, item, verts, list(range(83))) == []
    lm(pts + 0.6)
    assert "reference projection" in " ".join(sk.check_item(tmp_path, item, verts, range(83)))
    out = pts.copy()
    out[5] = [70.0, 10.0]
    lm(out)
    assert "outside" in " ".join(sk.check_item(tmp_path, item))
    lm(pts)
    (tmp_path / "a.png").write_bytes(png_bytes(np.full((32, 64), 255)))
    assert "expected 64x64 8-bit grayscale" in " ".join(sk.check_item(tmp_path, item))
    (tmp_path / "a.png").unlink()
    assert "not written" in sk.check_item(tmp_path, item)[0]


# ---------------------------------------------------------------- Blender lookup and the cache

def test_find_blender(monkeypatch, tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        sk.find_blender(tmp_path / "no-blender")
    monkeypatch.setenv("BLENDER", str(tmp_path / "no-blender"))
    with pytest.raises(FileNotFoundError, match="no-blender"):
        sk.find_blender()
    monkeypatch.delenv("BLENDER")
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(FileNotFoundError, match="Blender not found"):
        sk.find_blender()
    fake = tmp_path / "blender"
    fake.write_text("#!/bin/sh\n")
    fake.chmod(0o755)
    assert sk.find_blender() == str(fake)
    monkeypatch.setenv("BLENDER", str(fake))
    assert sk.find_blender() == str(fake)


def test_load_split_of_a_model_folder(tmp_path):
    model = fake_model(tmp_path / "model", n=3)
    ids, v, t, uv, lm = sk.load_split(model, "heldout")
    assert ids == ["fake_000", "fake_001", "fake_002"] and v.shape == (3, 144, 3)
    assert t.shape == (242, 3) and uv.shape == (144, 2) and len(lm) == 83
    with pytest.raises(FileNotFoundError, match="train_vertices.npy"):
        sk.load_split(model, "train")
    with pytest.raises(ValueError, match="unknown split"):
        sk.load_split(model, "test")


def test_cached_set_is_returned_without_blender(tmp_path):
    model = fake_model(tmp_path / "model", n=2)
    out = tmp_path / "sketches"
    out.mkdir()
    ids, v, t, _, lm = sk.load_split(model, "heldout")
    items = sk.plan_items(ids, 1, 9, "heldout")
    key = sk.sketch_set_key("heldout", "heldout", 9, 1, items, v, t, lm, sk.renderer_source())
    for it in items:
        (out / it["image"]).write_bytes(b"png")
        (out / it["landmarks"]).write_text("{}")
    write_manifest(out, key=key, items=items)
    nowhere = tmp_path / "no-blender"
    got = sk.render_sketch_set(model, "heldout", out, variants=1, seed=9, blender=nowhere)
    assert got["key"] == key and [it["image"] for it in got["items"]] == ["fake_000_v0.png",
                                                                          "fake_001_v0.png"]
    # another seed, or a file missing: it must render, and finds no Blender
    with pytest.raises(FileNotFoundError, match="no-blender"):
        sk.render_sketch_set(model, "heldout", out, variants=1, seed=10, blender=nowhere)
    (out / items[1]["image"]).unlink()
    with pytest.raises(FileNotFoundError, match="no-blender"):
        sk.render_sketch_set(model, "heldout", out, variants=1, seed=9, blender=nowhere)


def test_blender_failure_raises_with_stderr_tail(tmp_path):
    fake = tmp_path / "blender"
    fake.write_text("#!/bin/sh\necho 'Error: something broke in Blender' >&2\nexit 3\n")
    fake.chmod(0o755)
    doc = {"landmark_vertices": list(range(83)), "jobs": [{"out": "x.png"}]}
    with pytest.raises(RuntimeError, match="(?s)status 3.*something broke in Blender"):
        sk.run_blender_jobs([doc], tmp_path, str(fake))


# ---------------------------------------------------------------- with Blender

def test_render_one_heldout_subject(tmp_path):
    from facesketch.core.paths import model_dir

    try:
        blender = sk.find_blender()
    except FileNotFoundError as exc:
        _require(str(exc))
    md = model_dir()
    if not (md / "dataset" / "heldout_vertices.npy").is_file():
        _require(f"model not built at {md} (run tools/facesketch build-model)")
    msgs = []
    m = sk.render_sketch_set(md, "heldout", tmp_path, variants=1, seed=1, blender=blender,
                             jobs=1, subjects=[0], progress=msgs.append)
    assert sk.load_sketch_set(tmp_path)["key"] == m["key"]
    assert m["split"] == "heldout" and m["seed"] == 1 and len(m["items"]) == 1
    it = m["items"][0]
    assert it["subject"] == 0 and it["subject_id"] == "mh2_000"
    assert sk.png_info(tmp_path / it["image"])[:2] == (it["style"]["size"],) * 2
    assert sk.check_item(tmp_path, it) == []
    assert any("1/1" in s for s in msgs)
    # cached: no Blender needed the second time
    again = sk.render_sketch_set(md, "heldout", tmp_path, variants=1, seed=1,
                                 blender=tmp_path / "no-blender", subjects=[0])
    assert again == m
