"""ICT-FaceKit expression shape keys on the face and the hm08 head (facesketch.core.expressions).

Issue 13 section 4: eyeBlink_L closes the left lid (>= 80 %), jawOpen lowers the chin (>= 8 mm),
the L/R pairs mirror each other, the back of the head stays still; plus the file formats."""

import io
import json
import os
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

DATA = Path(os.environ.get("FACESKETCH_DATA")
            or Path(__file__).resolve().parents[2].parent / "shared" / "data")
if not (DATA / "ict_facekit" / "expression_deltas_f32.npy").is_file() or \
        not (DATA / "makehuman" / "base.obj").is_file():
    if os.environ.get("FACESKETCH_REQUIRE_MODEL") == "1":  # under CTest a missing prerequisite fails
        raise RuntimeError(f"open data not found at {DATA} (set $FACESKETCH_DATA)")
    pytest.skip(f"open data not found in {DATA}", allow_module_level=True)

from facesketch.core import expressions as X  # noqa: E402
from facesketch.building import expression_table as XB  # noqa: E402
from facesketch.building import ict  # noqa: E402
from facesketch.building import template as T  # noqa: E402
from facesketch.core.paths import project_data_dir  # noqa: E402

#: Measured on the face rows: the largest mirror mismatch of an _L/_R pair is 0.62 mm
#: (cheekPuff, mouthStretch: ICT's own sculpts are not exact mirror images and the
#: registration is not exactly symmetric), its RMS <= 3 % of the pair's RMS motion;
#: mouthLeft/mouthRight differ by up to 2.3 mm (of 17 mm). The rows outside the template are
#: symmetrised by the build: exact up to the float16 storage.
MIRROR_MAX_MM = 1.0
MIRROR_RMS_REL = 0.05
MIRROR_RMS_FLOOR_MM = 0.01  # PupilDilate barely touches the face (RMS 2e-7 mm, max 0.04 mm)
MIRROR_LR_MAX_MM = 3.0
MIRROR_OUTSIDE_MM = 0.03
#: The back of the head: hm08 body vertices this far behind the model origin (the ears are at
#: about z = -20..-40 mm, the back of the skull at -118 mm).
BACK_Z_MM = -60.0


@pytest.fixture(scope="module")
def template():
    return T.build_template(DATA)


@pytest.fixture(scope="module")
def transfer(template):
    return ict.register_ict(template, DATA)


@pytest.fixture(scope="module")
def groups():
    return XB._vertex_groups(DATA)


@pytest.fixture(scope="module")
def base_model(template):
    base = T.read_base_mesh(DATA)
    return base, T.hm08_to_model(base.vertices, template.origin_hm08_mm)


@pytest.fixture(scope="module")
def head_rows(base_model, groups):
    """A head as the head output would list it: the body above a neck cut, plus the helpers
    the eye, lash, teeth and tongue proxies are fitted to."""
    _, x = base_model
    body = np.flatnonzero((np.arange(len(x)) < X.HM08_BODY_VERTICES) & (x[:, 1] > -160.0))
    helpers = [groups[g] for g in ("helper-l-eye", "helper-r-eye", "helper-upper-teeth",
                                   "helper-lower-teeth", "helper-tongue", "helper-l-eyelashes-1",
                                   "helper-l-eyelashes-2", "helper-r-eyelashes-1",
                                   "helper-r-eyelashes-2")]
    return np.concatenate([body] + helpers)


@pytest.fixture(scope="module")
def built(template, transfer):
    t0 = time.perf_counter()
    table = XB.build_expression_table(template, template.hm08_vertices, DATA, transfer)
    return table, time.perf_counter() - t0


@pytest.fixture(scope="module")
def face_table(built, tmp_path_factory):
    """The face table as the runtime sees it: saved and loaded back."""
    path = tmp_path_factory.mktemp("expr") / "face.npz"
    X.save_table(path, built[0])
    return X.load_table(path)


@pytest.fixture(scope="module")
def head_built(template, transfer, head_rows):
    t0 = time.perf_counter()
    table = XB.build_expression_table(template, head_rows, DATA, transfer)
    return table, time.perf_counter() - t0


@pytest.fixture(scope="module")
def head_table(head_built, tmp_path_factory):
    path = tmp_path_factory.mktemp("expr") / "head.npz"
    X.save_table(path, head_built[0])
    return X.load_table(path)


@pytest.fixture(scope="module")
def landmarks():
    doc = json.loads((project_data_dir() / "landmarks83.json").read_text())
    return {e["name"]: (int(e["template_vertex"]), int(e["hm08_vertex"]))
            for e in doc["landmarks"]}


@pytest.fixture(scope="module")
def hm08_mirror():
    return T.read_mirror(DATA)


def _rows(table, hm08):
    row = {int(h): i for i, h in enumerate(table.hm08_vertices)}
    return np.array([row[int(h)] for h in np.atleast_1d(hm08)])


def _lid_gaps(v, rows_of, side):
    """Distances between the upper and lower lid landmarks (1-7, 2-6, 3-5)."""
    return np.array([np.linalg.norm(v[rows_of(f"eye_{side}_{a}")] - v[rows_of(f"eye_{side}_{b}")])
                     for a, b in ((1, 7), (2, 6), (3, 5))])


def _template_rows(landmarks):
    return lambda name: landmarks[name][0]


# ---------------------------------------------------------------------------------------------
# the table


def test_names_shapes_and_units(face_table, head_table, head_rows, template):
    order = json.loads((DATA / "ict_facekit" / "expression_names.json").read_text())["order"]
    for t, n in ((face_table, len(template.hm08_vertices)), (head_table, len(head_rows))):
        assert t.names == order and len(t.names) == 57
        assert t.deltas.shape == (57, n, 3) and t.deltas.dtype == np.float32
        assert np.isfinite(t.deltas).all()
        # millimetres: ICT's largest motion (jawOpen) is about 41 mm at this face size
        assert 30.0 < np.abs(t.deltas).max() < 60.0
    assert {"eyeBlink_L", "jawOpen", "mouthSmile_L", "mouthSmile_R"} <= set(order)


def test_face_rows_do_not_depend_on_the_requested_list(face_table, head_table, template):
    rows = _rows(head_table, template.hm08_vertices)
    assert np.array_equal(head_table.face_rows, np.sort(rows))
    assert np.allclose(head_table.deltas[:, rows], face_table.deltas, atol=1e-6)


def test_build_time(built, head_built):
    # 2-core machine with other jobs: face ~0.5 s, head ~3.5 s (the head ICP dominates)
    assert built[1] < 20.0 and head_built[1] < 60.0


# ---------------------------------------------------------------------------------------------
# eyeBlink


def test_blink_closes_the_left_lid_on_the_template(face_table, template, landmarks):
    x = template.vertices
    r = _template_rows(landmarks)
    d = face_table.deltas[face_table.index("eyeBlink_L")]
    before, after = _lid_gaps(x, r, "left"), _lid_gaps(x + d, r, "left")
    assert np.all(after <= 0.2 * before), after / before
    # the right lid barely moves
    right = [r(f"eye_right_{i}") for i in range(8)]
    assert np.abs(d[right]).max() < 0.05
    assert np.allclose(_lid_gaps(x + d, r, "right"), _lid_gaps(x, r, "right"), atol=0.05)
    # and eyeBlink_R closes the right lid only
    d = face_table.deltas[face_table.index("eyeBlink_R")]
    assert np.all(_lid_gaps(x + d, r, "right") <= 0.2 * _lid_gaps(x, r, "right"))
    assert np.abs(d[[r(f"eye_left_{i}") for i in range(8)]]).max() < 0.05


def test_blink_on_the_head(head_table, landmarks, groups):
    x = head_table.neutral
    r = lambda name: _rows(head_table, landmarks[name][1])[0]  # noqa: E731
    d = head_table.deltas[head_table.index("eyeBlink_L")]
    assert np.all(_lid_gaps(x + d, r, "left") <= 0.2 * _lid_gaps(x, r, "left"))
    # the upper lashes come down with the lid; the eyeball does not move
    upper_lash = _rows(head_table, groups["helper-l-eyelashes-2"])
    assert d[upper_lash, 1].mean() < -3.0
    assert np.abs(d[_rows(head_table, groups["helper-l-eye"])]).max() < 1e-6
    assert np.abs(d[_rows(head_table, groups["helper-r-eyelashes-2"])]).max() < 0.05


@pytest.fixture(scope="module")
def faces(model_dir, landmarks):
    """Held-out faces (ground truth) and MeshIK reconstructions from their 83 landmarks."""
    from facesketch.core import reconstruct

    held = np.load(model_dir / "dataset" / "heldout_vertices.npy")
    rec = reconstruct.Reconstructor(model_dir)
    out = []
    for i in (0, 5, 25):  # 25 and 5: the eyes the template's blink closes least (41 %, 47 %)
        out.append((f"heldout{i}", held[i]))
        v, _ = rec.surface(held[i][rec.landmark_vertices], "meshik", reconstruct.Settings())
        out.append((f"meshik{i}", np.asarray(v)))
    return out


def test_blink_and_jaw_on_heldout_and_reconstructed_faces(face_table, template, landmarks, faces):
    r = _template_rows(landmarks)
    kb, kj = face_table.index("eyeBlink_L"), face_table.index("jawOpen")
    for name, f in faces:
        d = X.for_face(face_table, template.vertices, f)
        assert d.shape == face_table.deltas.shape and d.dtype == np.float32
        closed = _lid_gaps(f + d[kb], r, "left") / _lid_gaps(f, r, "left")
        assert np.all(closed <= 0.2), (name, closed)
        assert np.allclose(_lid_gaps(f + d[kb], r, "right"), _lid_gaps(f, r, "right"),
                           atol=0.05), name
        assert d[kj][r("outline_7"), 1] <= -8.0, name


def test_for_face_on_the_template_is_the_table(face_table, template):
    d = X.for_face(face_table, template.vertices, template.vertices)
    assert np.abs(d - face_table.deltas).max() < 0.05
    # a uniformly larger face gets proportionally larger deltas (the lids re-closed on top)
    c = template.vertices.mean(0)
    big = c + 1.1 * (template.vertices - c)
    d = X.for_face(face_table, None, big)
    k = face_table.index("jawOpen")
    assert np.allclose(d[k], 1.1 * face_table.deltas[k], atol=1e-3)
    with pytest.raises(ValueError):
        X.for_face(face_table, template.vertices, template.vertices[:10])
    with pytest.raises(ValueError):
        X.for_face(face_table, template.vertices, np.full_like(template.vertices, np.nan))


# ---------------------------------------------------------------------------------------------
# jawOpen


def test_jaw_open_lowers_the_chin_and_the_lower_teeth_and_tongue(face_table, head_table,
                                                                 template, landmarks, groups):
    k = face_table.index("jawOpen")
    chin = landmarks["outline_7"]
    assert face_table.deltas[k][chin[0], 1] <= -8.0
    d = head_table.deltas[head_table.index("jawOpen")]
    assert d[_rows(head_table, chin[1])[0], 1] <= -8.0
    for g in ("helper-lower-teeth", "helper-tongue"):
        assert d[_rows(head_table, groups[g]), 1].mean() <= -8.0, g
    # the upper teeth and the eyes stay (ICT's skull is fixed)
    for g in ("helper-upper-teeth", "helper-l-eye", "helper-r-eye"):
        assert np.abs(d[_rows(head_table, groups[g])]).max() < 0.5, g
    # the lower teeth move rigidly: their spread is unchanged
    lt = _rows(head_table, groups["helper-lower-teeth"])
    p0 = head_table.neutral[lt].astype(np.float64)
    p1 = p0 + d[lt]
    dist0 = np.linalg.norm(p0[:, None] - p0[None], axis=-1)
    dist1 = np.linalg.norm(p1[:, None] - p1[None], axis=-1)
    assert np.abs(dist1 - dist0).max() < 0.5


# ---------------------------------------------------------------------------------------------
# mirror symmetry


def _pairs(names):
    out = [(n, n[:-2] + "_R") for n in names if n.endswith("_L")]
    assert len(out) == 22 and all(b in names for _, b in out)
    return out


def _mirror_errors(table, mirror_rows, a, b, rows=None):
    da = table.deltas[table.index(a)].astype(np.float64)
    db = table.deltas[table.index(b)].astype(np.float64)
    err = np.linalg.norm(da - db[mirror_rows] * [-1.0, 1.0, 1.0], axis=1)
    if rows is not None:
        err, da = err[rows], da[rows]
    mag = np.sqrt((da ** 2).sum(1).mean())
    return err.max(), np.sqrt((err ** 2).mean()), mag


def test_mirror_names():
    assert X.mirror_name("eyeBlink_L") == "eyeBlink_R" and X.mirror_name("jawLeft") == "jawRight"
    assert X.mirror_name("mouthRight") == "mouthLeft" and X.mirror_name("jawOpen") == "jawOpen"


def test_left_right_pairs_mirror_on_the_template(face_table, template):
    for a, b in _pairs(face_table.names):
        mx, rms, mag = _mirror_errors(face_table, template.mirror, a, b)
        assert mx <= MIRROR_MAX_MM and rms <= MIRROR_RMS_REL * mag + MIRROR_RMS_FLOOR_MM, (
            a, mx, rms, mag)
        assert mag > 0.0
    for a, b in (("jawLeft", "jawRight"), ("mouthLeft", "mouthRight")):
        mx, rms, mag = _mirror_errors(face_table, template.mirror, a, b)
        assert mx <= MIRROR_LR_MAX_MM and rms <= MIRROR_RMS_REL * mag, (a, mx, rms, mag)
    # a symmetric expression mirrors itself
    for a in ("jawOpen", "mouthClose", "mouthFunnel"):
        mx, rms, mag = _mirror_errors(face_table, template.mirror, a, a)
        assert mx <= MIRROR_LR_MAX_MM and rms <= MIRROR_RMS_REL * mag, (a, mx, rms, mag)


def test_left_right_pairs_mirror_on_the_head(head_table, hm08_mirror):
    mirror_rows = _rows(head_table, hm08_mirror[head_table.hm08_vertices])
    face = np.isin(np.arange(len(mirror_rows)), head_table.face_rows)
    pairs = _pairs(head_table.names) + [("jawLeft", "jawRight"), ("mouthLeft", "mouthRight"),
                                        ("jawOpen", "jawOpen")]
    for a, b in pairs:
        lim = MIRROR_MAX_MM if a.endswith("_L") else MIRROR_LR_MAX_MM
        mx, rms, mag = _mirror_errors(head_table, mirror_rows, a, b, face)
        assert mx <= lim and rms <= MIRROR_RMS_REL * mag + MIRROR_RMS_FLOOR_MM, (a, mx, rms)
        mx, _, mag = _mirror_errors(head_table, mirror_rows, a, b, ~face)
        assert mx <= MIRROR_OUTSIDE_MM and mag > 0, (a, mx)


def test_left_shapes_move_the_left_side(face_table, template):
    # the subject's left is +X: every _L shape moves the +X half more than the -X half
    x = template.vertices[:, 0]
    for a, _ in _pairs(face_table.names):
        if a.startswith("Pupil"):
            continue
        m = np.linalg.norm(face_table.deltas[face_table.index(a)], axis=1)
        assert m[x > 5].sum() > 2.0 * m[x < -5].sum(), a


# ---------------------------------------------------------------------------------------------
# the rest of the head


def test_back_of_the_head_does_not_move(head_table, template, transfer, base_model):
    x = head_table.neutral
    body = head_table.hm08_vertices < X.HM08_BODY_VERTICES
    back = body & (x[:, 2] < BACK_Z_MM)
    assert back.sum() > 200
    assert np.abs(head_table.deltas[:, back]).max() == 0.0
    # nor does the body below the neck cut, for any hm08 vertex list
    _, xa = base_model
    low = np.flatnonzero((np.arange(len(xa)) < X.HM08_BODY_VERTICES) & (xa[:, 1] < -250))[::50]
    t = XB.build_expression_table(template, low, DATA, transfer)
    assert np.abs(t.deltas).max() == 0.0


def test_head_motion_fades_to_zero(template, transfer, base_model):
    """Outside the template the motion fades smoothly (smoothstep from HEAD_FADE_START_MM) to
    exactly 0 at HEAD_RADIUS_MM of edge-path distance from the template."""
    from scipy.sparse.csgraph import dijkstra

    base, x = base_model
    q = base.quads[(base.quads < X.HM08_BODY_VERTICES).all(1)]
    g, _ = XB._edge_graph(len(x), np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]), x)
    dist = dijkstra(g, indices=template.hm08_vertices, min_only=True)
    rows = np.flatnonzero((dist > 0) & (dist < XB.HEAD_RADIUS_MM + 20.0))
    t = XB.build_expression_table(template, rows, DATA, transfer)
    m = np.linalg.norm(t.deltas, axis=2).max(0)
    d = dist[rows]
    assert np.all(m[d >= XB.HEAD_RADIUS_MM] == 0.0)
    near = d < 10.0
    band = (d >= XB.HEAD_RADIUS_MM - 5.0) & (d < XB.HEAD_RADIUS_MM)
    assert near.any() and band.any()
    # measured: 39 mm next to the face, 0.5 mm in the last 5 mm (26 mm there without the fade)
    assert m[near].max() > 20.0 and m[band].max() < 1.5


def test_head_follows_the_face_smoothly(head_table, template, base_model):
    """Across the face border the deltas are continuous: an edge from a template vertex to a
    head vertex changes by little more than an edge inside the face does."""
    base, _ = base_model
    in_t = np.zeros(len(base.vertices), bool)
    in_t[template.hm08_vertices] = True
    row = -np.ones(len(base.vertices), np.int64)
    row[head_table.hm08_vertices] = np.arange(len(head_table.hm08_vertices))
    q = base.quads[(base.quads < X.HM08_BODY_VERTICES).all(1)]
    e = np.concatenate([q[:, [0, 1]], q[:, [1, 2]], q[:, [2, 3]], q[:, [3, 0]]])
    e = e[(row[e] >= 0).all(1)]
    cross = in_t[e[:, 0]] != in_t[e[:, 1]]
    inside = in_t[e[:, 0]] & in_t[e[:, 1]]
    for name in ("jawOpen", "mouthSmile_L", "cheekPuff_L", "browOuterUp_L"):
        d = head_table.deltas[head_table.index(name)]
        jump = np.linalg.norm(d[row[e[:, 0]]] - d[row[e[:, 1]]], axis=1)
        assert jump[cross].max() <= max(1.5 * jump[inside].max(), 0.5), name
    # under the chin and the floor of the mouth cavity follow jawOpen; the throat does not
    d = head_table.deltas[head_table.index("jawOpen")]
    x = head_table.neutral
    mid = (~np.isin(np.arange(len(x)), head_table.face_rows)) & (
        head_table.hm08_vertices < X.HM08_BODY_VERTICES) & (np.abs(x[:, 0]) < 3)
    under_chin = mid & (x[:, 1] < -80) & (x[:, 2] > 30) & (x[:, 2] < 60)
    mouth_floor = mid & (x[:, 1] > -70) & (x[:, 1] < -55) & (x[:, 2] > 60) & (x[:, 2] < 80)
    throat = mid & (x[:, 1] < -120) & (x[:, 2] > 0)
    assert under_chin.sum() >= 2 and d[under_chin, 1].max() < -10.0
    assert mouth_floor.sum() >= 2 and d[mouth_floor, 1].max() < -8.0
    assert throat.any() and np.abs(d[throat]).max() < 1.0


def test_rejects_bad_vertex_lists(template, transfer):
    for bad in ([], [-1], [10 ** 6], [[1, 2]], [0.5], [3, 3]):
        with pytest.raises(ValueError):
            XB.build_expression_table(template, np.asarray(bad), DATA, transfer)


# ---------------------------------------------------------------------------------------------
# files


def test_table_round_trip_and_size(built, face_table, head_built, head_table, tmp_path):
    for b, t in ((built[0], face_table), (head_built[0], head_table)):
        assert t.names == b.names
        assert np.array_equal(t.hm08_vertices, b.hm08_vertices)
        assert np.abs(t.deltas - b.deltas).max() <= 0.03  # float16 storage
        assert set(t.lids) == {"L", "R"}
        for s in "LR":
            assert np.array_equal(t.lids[s].margin, b.lids[s].margin)
            assert np.allclose(t.lids[s].ext, b.lids[s].ext, atol=1e-6)
    path = tmp_path / "head.npz"
    X.save_table(path, head_built[0])
    assert path.stat().st_size < 3 << 20
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp")]


def _arrays(path):
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _write(path, arrays):
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path.write_bytes(buf.getvalue())


@pytest.fixture(scope="module")
def good_file(built, tmp_path_factory):
    path = tmp_path_factory.mktemp("good") / "table.npz"
    X.save_table(path, built[0])
    return path


def _crafted(a):
    """name -> modified array dict (or raw bytes)"""
    names = a["names"]
    dup = names.copy()
    dup[1] = dup[0]
    nan = a["deltas"].copy()
    nan[3, 5, 1] = np.nan
    huge = a["deltas"].astype(np.float32)
    huge[0, 0, 0] = 1e4
    return {
        "version": {**a, "version": np.array(2, np.int32)},
        "format": {**a, "format": np.array("facesketch.model")},
        "nan": {**a, "deltas": nan},
        "inf": {**a, "deltas": np.where(a["deltas"] > 5, np.inf, a["deltas"]).astype(np.float16)},
        "huge": {**a, "deltas": huge},
        "shape": {**a, "deltas": a["deltas"][:, :-1]},
        "shape_2d": {**a, "deltas": a["deltas"][0]},
        "duplicate_names": {**a, "names": dup},
        "56_names": {**a, "names": names[:56], "deltas": a["deltas"][:56]},
        "empty_name": {**a, "names": np.array([""] + list(names[1:]))},
        "missing_deltas": {k: v for k, v in a.items() if k != "deltas"},
        "rows_out_of_range": {**a, "rows": a["rows"] + len(a["hm08_vertices"])},
        "rows_duplicate": {**a, "rows": np.r_[a["rows"][:1], a["rows"][:-1]]},
        "neutral_shape": {**a, "neutral": a["neutral"][:-1]},
        "names_not_text": {**a, "names": np.arange(57)},
        "lid_index": {**a, "lid_L_margin": a["lid_L_margin"] + 10 ** 6},
        "lid_shape": {**a, "lid_L_ext": a["lid_L_ext"][:, :-1]},
        "lid_unknown": {**a, "lids": np.array(["L", "X"])},
        "version_text": {**a, "version": np.array("1")},
        # the reviewer's memory bomb: 2 MB on disk declaring a million hm08 vertices
        "hm08_beyond_base_mesh": {**a, "hm08_vertices": np.r_[a["hm08_vertices"][:-1], 1 << 20]},
    }


def test_loader_accepts_the_good_file(good_file):
    t = X.load_table(good_file)
    assert len(t.names) == 57


CRAFTED = ("version", "format", "nan", "inf", "huge", "shape", "shape_2d", "duplicate_names",
           "56_names", "empty_name", "missing_deltas", "rows_out_of_range", "rows_duplicate",
           "neutral_shape", "names_not_text", "lid_index", "lid_shape", "lid_unknown",
           "version_text", "hm08_beyond_base_mesh")


@pytest.mark.parametrize("name", CRAFTED)
def test_loader_rejects_crafted_files(good_file, tmp_path, name):
    cases = _crafted(_arrays(good_file))
    assert sorted(cases) == sorted(CRAFTED)
    arrays = cases[name]
    path = tmp_path / f"{name}.npz"
    _write(path, arrays)
    with pytest.raises(ValueError) as exc:
        X.load_table(path)
    assert str(path) in str(exc.value), name


def test_loader_rejects_broken_files(good_file, tmp_path):
    raw = good_file.read_bytes()
    cases = {"empty": b"", "text": b"hello\n", "truncated": raw[: len(raw) // 2],
             "flipped": raw[:200] + bytes([raw[200] ^ 0xFF]) + raw[201:]}
    # an object (pickle) member
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for k, v in _arrays(good_file).items():
            inner = io.BytesIO()
            np.save(inner, np.array([{"x": 1}], dtype=object) if k == "names" else v,
                    allow_pickle=True)
            zf.writestr(f"{k}.npy", inner.getvalue())
    cases["pickle"] = buf.getvalue()
    for name, data in cases.items():
        path = tmp_path / f"{name}.npz"
        path.write_bytes(data)
        with pytest.raises(ValueError) as exc:
            X.load_table(path)
        assert str(path) in str(exc.value), name
    with pytest.raises(ValueError):
        X.load_table(tmp_path / "missing.npz")
    with pytest.raises(ValueError):
        X.load_table(tmp_path)  # a directory


def test_write_npz(face_table, tmp_path):
    path = tmp_path / "out" / "expressions.npz"
    path.parent.mkdir()
    X.write_npz(path, face_table.names, face_table.deltas)
    with np.load(path) as z:  # no allow_pickle
        assert sorted(z.files) == ["deltas", "names"]
        assert z["names"].dtype.kind == "U"
        assert list(z["names"]) == face_table.names
        assert z["deltas"].shape == face_table.deltas.shape and z["deltas"].dtype == np.float32
        assert np.array_equal(z["deltas"], face_table.deltas)
    assert [p.name for p in path.parent.iterdir()] == ["expressions.npz"]
    for names, deltas in ((face_table.names[:3], face_table.deltas),
                          (["a", "a"], np.zeros((2, 4, 3))),
                          (["a", "b"], np.full((2, 4, 3), np.nan)),
                          (["a", "b"], np.zeros((2, 4)))):
        with pytest.raises(ValueError):
            X.write_npz(tmp_path / "bad.npz", names, deltas)
    assert not (tmp_path / "bad.npz").exists()


def test_runtime_needs_only_numpy(good_file, template, tmp_path):
    """load_table, for_face and write_npz run inside Blender's Python: no scipy."""
    import subprocess
    import sys

    np.save(tmp_path / "face.npy", template.vertices)
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('scipy', 'matplotlib'):\n"
        "            raise ImportError('blocked: ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "import numpy as np\n"
        "from facesketch.core import expressions as X\n"
        f"t = X.load_table({str(good_file)!r})\n"
        f"d = X.for_face(t, None, np.load({str(tmp_path / 'face.npy')!r}) * 1.05)\n"
        f"X.write_npz({str(tmp_path / 'e.npz')!r}, t.names, d)\n"
        "assert not [m for m in sys.modules if m.startswith('scipy')]\n"
        "print('ok')\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr
