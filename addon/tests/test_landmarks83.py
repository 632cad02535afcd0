"""data/landmarks83.json: layout, consistency with data/template.json, symmetry, order."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from conftest import _require

from facesketch.building.landmark_picker import build_landmarks83
from facesketch.core import landmarks83 as L
from facesketch.core import paths

REPO = Path(__file__).resolve().parent.parent.parent
LANDMARKS = REPO / "data" / "landmarks83.json"
TEMPLATE = REPO / "data" / "template.json"

# Left-side landmarks (subject's left, +X) within the symmetric regions, by local index.
LEFT_LOCAL = {"nose": [6, 7, 8, 9, 10], "mouth": [4, 5, 6, 7, 8, 15, 16, 17],
              "outline": list(range(8, 15))}
MIDLINE_LOCAL = {"nose": [5, 11], "mouth": [3, 9, 14, 18], "outline": [7]}


def _starts():
    out, s = {}, 0
    for region, n in L.REGIONS:
        out[region] = s
        s += n
    return out


@pytest.fixture(scope="module")
def entries():
    return L.load_landmarks83_json(LANDMARKS)


@pytest.fixture(scope="module")
def template_doc():
    return json.loads(TEMPLATE.read_text())


@pytest.fixture(scope="module")
def template():
    data = paths.data_dir()
    if not (data / "makehuman" / "base.obj").is_file():
        _require(f"open data not found at {data} (set $FACESKETCH_DATA)")
    from facesketch.building import template as T
    return T.build_template(data)


def test_regions_and_counts(entries):
    assert len(entries) == 83
    assert [n for _, n in L.REGIONS] == [8, 8, 10, 10, 12, 20, 15]
    assert [r for r, _ in L.REGIONS] == ["eye_left", "eye_right", "brow_left", "brow_right",
                                         "nose", "mouth", "outline"]
    expected = [(r, j) for r, n in L.REGIONS for j in range(n)]
    assert [(e["region"], e["name"]) for e in entries] == [(r, f"{r}_{j}") for r, j in expected]


def test_names_and_vertices_unique(entries):
    assert len({e["name"] for e in entries}) == 83
    assert len({e["template_vertex"] for e in entries}) == 83


def test_consistent_with_template_json(entries, template_doc):
    hm = template_doc["hm08_vertices"]
    assert template_doc["version"] == 1
    for e in entries:
        assert 0 <= e["template_vertex"] < len(hm)
        assert hm[e["template_vertex"]] == e["hm08_vertex"], e["name"]


def test_mirror_permutation_is_involution(entries):
    p = L.mirror_permutation(entries)
    assert sorted(p) == list(range(83))
    assert (p[p] == np.arange(83)).all()
    st = _starts()
    for j in range(8):
        assert p[st["eye_left"] + j] == st["eye_right"] + j
    for j in range(10):
        assert p[st["brow_left"] + j] == st["brow_right"] + j
    for region, local in MIDLINE_LOCAL.items():
        for j in local:
            assert p[st[region] + j] == st[region] + j
    fixed = {i for i in range(83) if p[i] == i}
    assert fixed == {st[r] + j for r, loc in MIDLINE_LOCAL.items() for j in loc}


def test_mirror_symmetry(entries, template):
    p = L.mirror_permutation(entries)
    ks = np.array([e["template_vertex"] for e in entries])
    assert (template.mirror[ks] == ks[p]).all()
    v = template.vertices[ks]
    np.testing.assert_allclose(v[p, 0], -v[:, 0], atol=1e-6)
    np.testing.assert_allclose(v[p, 1:], v[:, 1:], atol=1e-6)
    mid = p == np.arange(83)
    assert np.abs(v[mid, 0]).max() < 1e-6


def test_left_side_positive_x(entries, template):
    st = _starts()
    left = list(range(st["eye_left"], st["eye_left"] + 8))
    left += list(range(st["brow_left"], st["brow_left"] + 10))
    left += [st[r] + j for r, loc in LEFT_LOCAL.items() for j in loc]
    x = template.vertices[[entries[i]["template_vertex"] for i in left], 0]
    assert (x > 0).all()
    p = L.mirror_permutation(entries)
    assert set(left) | {int(p[i]) for i in left} | {i for i in range(83) if p[i] == i} \
        == set(range(83))


def _contour_ratio(xy: np.ndarray) -> float:
    from scipy.spatial import ConvexHull
    per = np.linalg.norm(xy - np.roll(xy, -1, axis=0), axis=1).sum()
    hull = xy[ConvexHull(xy).vertices]
    hper = np.linalg.norm(hull - np.roll(hull, -1, axis=0), axis=1).sum()
    return per / hper


@pytest.mark.parametrize("region,sl", [("eye_left", slice(0, 8)), ("eye_right", slice(0, 8)),
                                       ("brow_left", slice(0, 10)), ("brow_right", slice(0, 10)),
                                       ("mouth", slice(0, 12)), ("mouth", slice(12, 20))])
def test_contours_ordered(entries, template, region, sl):
    ks = [e["template_vertex"] for e in entries if e["region"] == region][sl]
    xy = template.vertices[ks, :2]
    assert _contour_ratio(xy) < 1.5


def test_eye_layout(entries, template):
    v = template.vertices
    for region, sign in (("eye_left", 1), ("eye_right", -1)):
        ks = [e["template_vertex"] for e in entries if e["region"] == region]
        x, y = v[ks, 0] * sign, v[ks, 1]
        assert np.argmax(x) == 0 and np.argmin(x) == 4   # outer corner 0, inner corner 4
        assert (y[1:4] > y[5:8][::-1]).all()             # 1..3 upper lid, 5..7 lower lid


def test_outline_runs_right_to_left_via_chin(entries, template):
    ks = [e["template_vertex"] for e in entries if e["region"] == "outline"]
    v = template.vertices[ks]
    assert np.argmin(v[:, 1]) == 7
    assert (np.diff(v[:8, 1]) < 0).all() and (np.diff(v[7:, 1]) > 0).all()
    assert (v[:7, 0] < 0).all() and (v[8:, 0] > 0).all()


def test_load_rejects_bad_files(tmp_path, entries):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"version": 2, "landmarks": entries}))
    with pytest.raises(ValueError, match="bad.json"):
        L.load_landmarks83_json(bad)
    bad.write_text(json.dumps({"version": 1, "landmarks": entries[:82]}))
    with pytest.raises(ValueError, match="bad.json"):
        L.load_landmarks83_json(bad)
    swapped = list(entries)
    swapped[15], swapped[16] = swapped[16], swapped[15]
    bad.write_text(json.dumps({"version": 1, "landmarks": swapped}))
    with pytest.raises(ValueError, match="bad.json"):
        L.load_landmarks83_json(bad)
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="bad.json"):
        L.load_landmarks83_json(bad)


def test_save_load_roundtrip(tmp_path, entries):
    out = tmp_path / "lm.json"
    L.save_landmarks83_json(entries, out)
    assert L.load_landmarks83_json(out) == entries
    assert out.read_text() == LANDMARKS.read_text()


def test_regenerates_identically(entries, template_doc, template):
    data = paths.data_dir()
    assert [int(i) for i in template.hm08_vertices] == template_doc["hm08_vertices"]
    again = build_landmarks83(template, data)
    assert again == entries
    assert again == build_landmarks83(template, data)  # deterministic
