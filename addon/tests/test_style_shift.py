"""Style-shifted held-out sets (issue 15): the image transforms are deterministic and move the
true points with the picture; the paper flattening of detect; the per-set evaluation table."""

import json
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO, _require

EXAMPLE = REPO / "data" / "example"


def _drawing(size=256):
    """A synthetic line drawing (H by W luminance): a face-like ellipse, two eyes and a mouth,
    and 83 points: 16 eye points, then brow, nose, mouth and outline points on the drawing."""
    y, x = np.mgrid[0:size, 0:size] + 0.5
    c = size / 2
    lum = np.ones((size, size))
    ell = np.abs(((x - c) / (0.3 * size)) ** 2 + ((y - c) / (0.4 * size)) ** 2 - 1) < 0.03
    lum[ell] = 0.0
    pts = []
    for ex in (c - 0.12 * size, c + 0.12 * size):
        a = np.linspace(0, 2 * np.pi, 8, endpoint=False)
        ring = np.stack([ex + 0.05 * size * np.cos(a), 0.42 * size + 0.02 * size * np.sin(a)], 1)
        pts.append(ring)
        for px, py in ring:
            lum[int(py), int(px)] = 0.0
    t = np.linspace(0, 2 * np.pi, 67, endpoint=False)
    rest = np.stack([c + 0.3 * size * np.cos(t), c + 0.4 * size * np.sin(t)], 1)
    return lum, np.concatenate(pts + [rest])


def test_transforms_are_deterministic_and_depend_on_the_item():
    from facesketch.evaluation import style_shift as ss

    lum, pts = _drawing(768)
    for name in ss.TRANSFORM_SETS:
        a, pa = ss.apply(name, lum, pts, seed=0, index=3)
        b, pb = ss.apply(name, lum, pts, seed=0, index=3)
        assert np.array_equal(a, b) and np.array_equal(pa, pb), name
        others = (ss.apply(name, lum, pts, seed=0, index=k)[0] for k in range(4, 8))
        assert any(c.shape != a.shape or not np.array_equal(a, c) for c in others), name
        assert a.min() >= 0 and a.max() <= 1 and np.isfinite(pa).all(), name
    with pytest.raises(ValueError, match="unknown sketch transform 'blot'"):
        ss.apply("blot", lum, pts, 0, 0)


def test_thick_adds_ink_broken_removes_it_hair_draws_only_above_the_brows():
    from facesketch.evaluation import style_shift as ss

    lum, pts = _drawing(512)
    ink = (1 - lum).sum()
    thick, p1 = ss.apply("thick", lum, pts, 0, 0)
    broken, p2 = ss.apply("broken", lum, pts, 0, 0)
    hair, p3 = ss.apply("hair", lum, pts, 0, 0)
    assert (1 - thick).sum() > 1.25 * ink
    assert 0.4 * ink < (1 - broken).sum() < 0.8 * ink
    assert np.array_equal(p1, pts) and np.array_equal(p2, pts) and np.array_equal(p3, pts)
    added = (hair < lum - 0.2)
    assert added.sum() > 0
    rows = np.nonzero(added.any(axis=1))[0]
    assert rows.max() < pts[16:36, 1].min()  # strands end above the brows


def test_scan_moves_the_points_with_the_picture():
    """A dark dot at each of a few points: after the margin and the rotation, the transformed
    points still sit on the (blurred, noisy, JPEG-compressed) dots."""
    from facesketch.evaluation import style_shift as ss

    size = 400
    lum = np.ones((size, size))
    pts = np.array([[100.5, 120.5], [300.5, 90.5], [200.5, 310.5]] + [[200.5, 200.5]] * 80)
    for x, y in pts[:3]:
        lum[int(y) - 3:int(y) + 4, int(x) - 3:int(x) + 4] = 0.0
    out, moved = ss.apply("scan", lum, pts, 0, 1)
    assert out.shape != lum.shape  # the margin
    for x, y in moved[:3]:
        i, j = int(y), int(x)
        patch = out[i - 12:i + 13, j - 12:j + 13]
        di, dj = np.unravel_index(np.argmin(patch), patch.shape)
        assert abs(di - 12) <= 2 and abs(dj - 12) <= 2
        assert out[i, j] < np.median(out) - 0.2


def test_sketchy_traces_the_lines_twice_and_keeps_the_points():
    from facesketch.evaluation import style_shift as ss

    lum, pts = _drawing(512)
    out, moved = ss.apply("sketchy", lum, pts, 0, 2)
    assert np.array_equal(moved, pts) and out.shape == lum.shape
    assert np.all(out <= lum + 1e-12)  # only ink added, the first tracing stays
    added = (lum - out) > 0.2
    assert added.sum() > 0.2 * (lum < 0.5).sum()  # a second, displaced tracing
    assert not (added & (lum < 0.5)).all()


def test_warp_moves_the_points_with_the_picture():
    """A dark dot at a few points: after the bend, the moved points sit on the dots."""
    from facesketch.evaluation import style_shift as ss

    size = 400
    lum = np.ones((size, size))
    pts = np.array([[100.5, 120.5], [300.5, 90.5], [200.5, 310.5], [250.5, 250.5]]
                   + [[120.5, 200.5]] * 4 + [[280.5, 200.5]] * 4 + [[200.5, 200.5]] * 75)
    for x, y in pts[:4]:
        lum[int(y) - 3:int(y) + 4, int(x) - 3:int(x) + 4] = 0.0
    shifts = []
    for index in range(3):
        out, moved = ss.apply("warp", lum, pts, 0, index)
        assert out.shape == lum.shape
        for (x, y), (x0, y0) in zip(moved[:4], pts[:4]):
            i, j = int(y), int(x)
            patch = out[i - 8:i + 9, j - 8:j + 9]
            ii, jj = np.nonzero(patch < 0.5)
            assert len(ii) > 0
            assert abs(ii.mean() - 8) <= 1.0 and abs(jj.mean() - 8) <= 1.0
            shifts.append(np.hypot(x - x0, y - y0))
    assert max(shifts) > 1.0  # the picture (and the points) did move


def test_flatten_paper_makes_toned_paper_white_and_keeps_the_lines():
    from facesketch.core import detect

    lum, _ = _drawing(512)
    assert detect.flatten_paper(lum) is None  # white paper already
    x = np.linspace(0, 1, 512)[None, :]
    toned = lum * (0.55 + 0.35 * x)  # paper from 55 % to 90 % luminance, left to right
    flat = detect.flatten_paper(toned)
    paper = lum > 0.5
    assert flat.shape == lum.shape and flat.dtype == np.float32
    assert np.percentile(flat[paper], 10) > 0.9
    assert flat[~paper].max() < 0.05
    rgba = np.dstack([toned, toned, toned, np.ones_like(toned)])
    assert np.allclose(detect.flatten_paper(rgba), flat, atol=1e-5)


def test_detection_on_shaded_paper_retries_on_the_flattened_picture(tmp_path, native,
                                                                     model_dir):
    """The example sketch on paper shaded from 35 % to 95 %: the ink box of the raw picture
    takes the dark paper for ink; the retry on the flattened picture finds the face."""
    from facesketch.core import detect, images

    try:
        det = detect.Detector(model_dir)
    except detect.DetectorMissing as exc:
        _require(str(exc))
    img = images.read_image(str(EXAMPLE / "sketch.png"))[..., 0]
    x = np.linspace(0, 1, img.shape[1])[None, :]
    shaded = (img * (0.35 + 0.6 * x)).astype(np.float32)
    raw = det.native.detect(shaded, low_confidence_threshold=detect.LOW_CONFIDENCE)
    doc = det.detect_pixels(shaded, "shaded.png")
    truth = np.array(json.loads((EXAMPLE / "sketch_landmarks.json").read_text())["points"])
    err = lambda p: float((np.linalg.norm(np.asarray(p) - truth, axis=1)
                           / detect.interocular(truth)).mean())
    assert raw.low_confidence
    assert doc["detection"]["initialisation"] == "ink (flattened paper)"
    assert err(doc["points"]) < 0.05 < err(raw.points)


def test_markdown_reports_every_set_per_region():
    from facesketch.evaluation import detect_eval as de

    def summary(m):
        st = {"mean": m, "median": m, "max": m, "min": m, "std": 0.0}
        return {"sketches": 30, "mean_error_iod": st,
                "regions_iod": {r: st for r in de.REGIONS}, "failures": 1,
                "low_confidence": 2, "unflagged_failures": 1, "detect_ms_median": 50.0}

    doc = {"summary": summary(0.028),
           "sets": {"heldout": {"summary": summary(0.028)}, "hair": {"summary": summary(0.047)}}}
    md = de.markdown(doc)
    hair = next(ln for ln in md.splitlines() if ln.startswith("| hair |"))
    assert hair.count("4.70") == len(de.REGIONS) + 3 and "| 1 | 2 | 1 | 50 |" in hair


def test_the_creases_renderer_style_leaves_out_the_lip_border_and_train_keeps_it():
    from facesketch.building import sketches as sk

    ids = list(range(1000, 1083))
    items = sk.plan_items(["a", "b"], 1, 0, "creases") + sk.plan_items(["a", "b"], 1, 0, "train")
    doc = sk.build_jobs(items, {0: "a.obj", 1: "b.obj"}, "/tmp/out", ids)
    mouth = ids[48:60]
    for it, job in zip(items, doc["jobs"]):
        has_lip = any(lp["vertices"] == mouth for lp in job["loops"])
        assert has_lip == (it["style"]["style"] == "train")
        assert len(job["loops"]) == (5 if has_lip else 4)  # + 2 strokes per brow
    st = sk.sample_style("creases", 0, 0, 0)
    assert st["lip_border"] is False and 0.35 <= st["field_fraction"] <= 0.5
    assert "lip_border" not in sk.sample_style("train", 0, 0, 0)  # train renders unchanged


def test_transform_sets_are_written_with_moved_landmarks_and_cached(tmp_path):
    """A two-item source set -> its scan transform: PNG + landmark file per item, points inside
    the new image, the manifest names the transform; a second call rewrites nothing."""
    from facesketch.building import sketches as sk
    from facesketch.core import images, landmark_file as lf
    from facesketch.evaluation import style_shift as ss

    src = tmp_path / "src"
    src.mkdir()
    lum, pts = _drawing(256)
    items = []
    for k in range(2):
        images.write_image(lum, src / f"s{k}.png")
        doc = {"format": lf.FORMAT, "version": lf.VERSION,
               "image": {"width": 256, "height": 256, "path": f"s{k}.png"},
               "points": pts.tolist()}
        (src / f"s{k}.json").write_text(json.dumps(doc))
        items.append({"subject": k, "subject_id": f"x{k}", "variant": 0, "image": f"s{k}.png",
                      "landmarks": f"s{k}.json", "style": {"style": "heldout", "size": 256}})
    (src / sk.MANIFEST).write_text(json.dumps({"format": sk.FORMAT, "version": sk.VERSION,
                                               "key": "k", "style": "heldout", "items": items}))
    out = tmp_path / "scan"
    m = ss.transform_set(src, "scan", out)
    assert m["transform"] == "scan" and m["count"] == 2
    for it in m["items"]:
        f = lf.read(out / it["landmarks"])
        w, h, _ = images.read_image_size(out / it["image"])
        assert (f.width, f.height) == (w, h) and (w, h) != (256, 256)
        assert (f.points >= 0).all() and (f.points[:, 0] < w).all() and (f.points[:, 1] < h).all()
    before = (out / "s0.png").stat().st_mtime_ns
    assert ss.transform_set(src, "scan", out)["key"] == m["key"]
    assert (out / "s0.png").stat().st_mtime_ns == before
