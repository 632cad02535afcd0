"""The add-on's bpy-free logic (facesketch.core.blender_logic, session, package)."""

import json

import numpy as np
import pytest

from conftest import REPO
from facesketch.core import blender_logic as bl
from facesketch.core import landmark_file as lfm
from facesketch.core import landmarks83


# ---- enums
def test_enum_identifiers_are_cli_words():
    from facesketch.core import options

    assert [bl.enum_id(w) for w in options.CARTOON_MODE.words] == ["SURFACE_ONLY", "BLEND"]
    for opt in options.OPTIONS.values():
        for w in opt.words:
            assert bl.cli_word(bl.enum_id(w)) == w
    assert bl.enum_id("hsv") == "HSV" and bl.enum_id("meshik") == "MESHIK"


# ---- frames
def test_model_to_blender_frame():
    v = np.array([[1.0, 2.0, 3.0], [-10.0, 0.0, 100.0]])
    b = bl.model_to_blender(v)
    assert np.allclose(b, [[0.001, -0.003, 0.002], [-0.01, -0.1, 0.0]])
    assert np.allclose(bl.blender_to_model(b), v)
    # the rotation part as a matrix
    assert np.allclose(bl.BLENDER_TO_MODEL_ROT @ b.T * 1000.0, v.T)


# ---- image plane <-> pixels
@pytest.mark.parametrize("w,h", [(1024, 1024), (640, 480), (300, 800)])
def test_pixels_plane_round_trip(w, h):
    plane = bl.SketchPlane(w, h, 0.3)
    rng = np.random.default_rng(1)
    px = rng.uniform(-50, max(w, h) + 50, (200, 2))
    local = plane.pixels_to_local(px, z=0.07)
    assert np.allclose(local[:, 2], 0.07)
    assert np.allclose(plane.local_to_pixels(local), px, atol=1e-9)
    back = plane.pixels_to_local(plane.local_to_pixels(local), z=0.07)
    assert np.allclose(back, local, atol=1e-12)


def test_pixel_mapping_is_the_drawn_image():
    """Blender draws the larger side display_size long, centred with offset (-0.5, -0.5);
    pixel (0, 0) is the top-left corner, y down."""
    plane = bl.SketchPlane(640, 480, 0.3)
    c = plane.corners_local()
    assert np.allclose(c[0, :2], [-0.15, 0.1125])   # top-left
    assert np.allclose(c[2, :2], [0.15, -0.1125])   # bottom-right
    assert np.allclose(plane.pixels_to_local([[320, 240]])[0, :2], [0, 0])
    assert plane.metres_per_pixel == pytest.approx(0.3 / 640)
    tall = bl.SketchPlane(300, 600, 0.3)
    assert np.allclose(tall.corners_local()[2, :2], [0.075, -0.15])
    # a non-centred offset moves the origin pixel
    corner = bl.SketchPlane(100, 100, 1.0, (0.0, 0.0))
    assert np.allclose(corner.pixels_to_local([[0, 100]])[0, :2], [0, 0])
    with pytest.raises(ValueError):
        bl.SketchPlane(0, 10)


def test_apply_matrix():
    m = np.eye(4)
    m[:3, 3] = [1, 2, 3]
    assert np.allclose(bl.apply_matrix(m, [[0, 0, 0]]), [[1, 2, 3]])


# ---- landmarks
@pytest.fixture(scope="module")
def entries():
    return landmarks83.load_landmarks83_json(REPO / "data" / "landmarks83.json")


def test_initial_landmarks_fit_the_image(model):
    lm = np.asarray(model.landmark_pca.mean).reshape(83, 3)
    for w, h in ((1024, 1024), (800, 600), (400, 900)):
        px = bl.initial_landmarks_px(lm, w, h)
        assert px.shape == (83, 2)
        assert (px[:, 0] > 0).all() and (px[:, 0] < w).all()
        assert (px[:, 1] > 0).all() and (px[:, 1] < h).all()
        assert np.allclose((px.min(0) + px.max(0)) / 2, [w / 2, h / 2])
        span = px.max(0) - px.min(0)
        assert span[1] == pytest.approx(bl.INITIAL_FILL * h) or span[0] == pytest.approx(0.85 * w)
    px = bl.initial_landmarks_px(lm, 1024, 1024)
    names = [e["name"] for e in landmarks83.load_landmarks83_json(REPO / "data" / "landmarks83.json")]
    # image y is down: the brows are above (smaller y) the mouth, subject's left is image right
    assert px[names.index("brow_left_0"), 1] < px[names.index("mouth_0"), 1]
    assert px[names.index("eye_left_0"), 0] > px[names.index("eye_right_0"), 0]


def test_mirror_permutation_and_moves(entries):
    perm = landmarks83.mirror_permutation(entries)
    assert (perm[perm] == np.arange(83)).all()
    mid = bl.midline_indices(perm)
    assert len(mid) == 7
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 1, (83, 3))
    sym = pts.copy()  # exactly symmetric about x = 0
    for a in range(83):
        if a < perm[a]:
            sym[perm[a]] = [-sym[a, 0], sym[a, 1], sym[a, 2]]
    sym[mid, 0] = 0.0
    assert bl.mirror_axis_x(sym, perm) == pytest.approx(0.0, abs=1e-12)
    i = int(np.nonzero(perm != np.arange(83))[0][0])
    moved = sym.copy()
    moved[i] += [0.1, 0.2, 0.0]
    out = bl.mirror_points(moved, [i], perm, 0.0)
    assert np.allclose(out[perm[i]], [-moved[i, 0], moved[i, 1], moved[i, 2]])
    assert np.allclose(np.delete(out, [i, perm[i]], 0), np.delete(sym, [i, perm[i]], 0))
    # relative mode keeps asymmetry: the partner moves by the mirrored delta
    asym = pts.copy()
    cur = asym.copy()
    cur[i] += [0.1, 0.2, 0.05]
    out = bl.mirror_deltas(asym, cur, [i], perm)
    assert np.allclose(out[perm[i]] - asym[perm[i]], [-0.1, 0.2, 0.05])
    # a midline landmark has no partner
    out = bl.mirror_deltas(asym, cur, [int(mid[0])], perm)
    assert np.allclose(out, cur)


def test_move_tracker():
    t = bl.MoveTracker()
    a = np.zeros((83, 3))
    assert len(t.changed(a)) == 0          # first look remembers
    b = a.copy()
    b[5, 0] = 1e-3
    assert list(t.changed(b)) == [5]
    assert len(t.changed(b)) == 0
    t.reset()
    assert len(t.changed(a)) == 0


def test_landmark_file_round_trip_through_the_plane():
    src = lfm.read(REPO / "data" / "example" / "sketch_landmarks.json")
    plane = bl.SketchPlane(src.width, src.height, 0.3)
    local = plane.pixels_to_local(src.points, z=plane.landmark_z).astype(np.float32)  # Blender floats
    px = plane.local_to_pixels(local)
    lf = bl.landmark_file_from_points(px, src.observed, src.width, src.height,
                                      bl.camera_dict(src), "sketch.png")
    doc = lf.to_json()
    assert np.abs(np.array(doc["points"]) - src.points).max() < 0.01
    assert doc["camera"]["focal_length_px"] == pytest.approx(2329.6)
    assert doc["image"]["path"] == "sketch.png"
    again = lfm.parse(doc)
    assert again.projection == "perspective" and again.camera_in_file
    # unplaced landmarks stay null
    obs = src.observed.copy()
    obs[3] = False
    lf2 = bl.landmark_file_from_points(px, obs, src.width, src.height)
    assert lf2.to_json()["points"][3] is None and "camera" not in lf2.to_json()
    with pytest.raises(ValueError, match="83"):
        bl.landmark_file_from_points(px[:82], obs[:82], src.width, src.height)


def test_check_fit():
    src = lfm.read(REPO / "data" / "example" / "sketch_landmarks.json")
    bl.check_fit(src, 1024, 1024, "x")
    with pytest.raises(ValueError, match="1024x1024 image, the sketch is 512x512"):
        bl.check_fit(src, 512, 512, "x")
    src.points[0] = [3000, 10]
    with pytest.raises(ValueError, match="outside"):
        bl.check_fit(src, 1024, 1024, "x")


# ---- placing the face
def test_fit_scale_translation_recovers_exactly():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(30, 2))
    s, t, rms = bl.fit_scale_translation_2d(a, 1.7 * a + [0.3, -2.0])
    assert s == pytest.approx(1.7) and np.allclose(t, [0.3, -2.0]) and rms < 1e-12
    with pytest.raises(ValueError):
        bl.fit_scale_translation_2d(a, -a)
    with pytest.raises(ValueError):
        bl.fit_scale_translation_2d(a[:1], a[:1])


def test_place_face_puts_landmarks_on_targets(model):
    v = np.asarray(model.mean_vertices)
    lmv = list(model.landmark_vertices)
    plane = bl.SketchPlane(1024, 1024, 0.3)
    targets = 1.3 * v[lmv, :2] / 1000.0 + [0.01, -0.02]
    placed = np.ones(83, bool)
    placed[10] = False
    p = bl.place_face(v, lmv, targets, placed, plane)
    assert p.scale == pytest.approx(1.3) and p.rms_local < 1e-9
    mesh = bl.model_to_blender(v)  # what the mesh data holds
    local = bl.apply_matrix(p.matrix(), mesh)
    assert np.allclose(local[lmv, :2], targets, atol=1e-9)
    assert local[:, 2].min() == pytest.approx(bl.FACE_LIFT * 0.3)  # just in front of the image
    assert local[:, 2].max() < plane.landmark_z                     # behind the landmarks
    w = bl.face_width_local(v, p)
    assert p.shifted(w).translation[0] == pytest.approx(p.translation[0] + w)


# ---- meshes and images
def test_mesh_arrays_and_topology(model):
    v = np.asarray(model.mean_vertices)
    f = np.asarray(model.triangles)
    uv = np.asarray(model.uv)
    co, loops, starts, totals, uvs = bl.mesh_arrays(v, f, uv)
    assert co.dtype == np.float32 and co.size == 3 * len(v)
    assert loops.size == f.size and starts[-1] == 3 * (len(f) - 1) and (totals == 3).all()
    assert uvs.size == 2 * f.size
    bl.check_topology(len(v), f[:, ::-1][::-1].tolist(), f, "ok")  # order, orientation free
    with pytest.raises(ValueError, match="vertices"):
        bl.check_topology(len(v) - 1, f.tolist(), f, "m")
    bad = f.copy()
    bad[0] = [0, 1, 2]
    with pytest.raises(ValueError, match="triangles"):
        bl.check_topology(len(v), bad.tolist(), f, "m")
    with pytest.raises(ValueError, match="non-triangle"):
        bl.check_topology(len(v), [(0, 1, 2, 3)] + f[1:].tolist(), f, "m")


def test_image_pixels_round_trip():
    img = np.random.default_rng(2).uniform(size=(4, 6, 3)).astype(np.float32)
    flat = bl.image_to_blender_pixels(img)
    assert flat.size == 4 * 6 * 4
    assert np.allclose(flat.reshape(4, 6, 4)[0, :, :3], img[-1])  # bottom row first
    assert np.allclose(bl.blender_pixels_to_image(flat, 6, 4), img)
    every = bl.blender_pixels_to_image(flat, 6, 4, rgb=False)  # alpha kept for detection
    assert every.shape == (4, 6, 4) and np.allclose(every[..., :3], img)
    grey = bl.image_to_blender_pixels(img[..., :1])
    assert np.allclose(grey.reshape(4, 6, 4)[..., 1], grey.reshape(4, 6, 4)[..., 0])


# ---- paths, model, throttle
def test_resolve_model_dir(tmp_path, monkeypatch):
    monkeypatch.delenv("FACESKETCH_MODEL", raising=False)
    ext = tmp_path / "ext"
    ext.mkdir()
    assert bl.resolve_model_dir("/x/model", ext) == bl.Path("/x/model")
    # No bundle in the extension, no environment: the extension's own (for the error message).
    assert bl.resolve_model_dir("", ext) == ext / "model"
    monkeypatch.setenv("FACESKETCH_MODEL", "/env")
    assert bl.resolve_model_dir("  ", ext) == bl.Path("/env")
    # The bundle inside the installed extension wins over the environment.
    (ext / "model").mkdir()
    assert bl.resolve_model_dir("", ext) == ext / "model"
    with pytest.raises(ValueError, match="nowhere: model bundle not found.*reinstall"):
        bl.check_model_dir(tmp_path / "nowhere")


def test_throttle():
    now = [0.0]
    t = bl.Throttle(interval=0.05, settle=0.5, clock=lambda: now[0])
    assert t.next_delay() is None and not t.due()
    t.request()
    assert t.due()
    t.ran()
    t.request()
    now[0] = 0.01
    assert not t.due() and t.next_delay() == pytest.approx(0.04)
    now[0] = 0.06
    assert t.due()
    t.ran()
    assert not t.settled() and t.next_delay() == pytest.approx(0.5 - 0.06)
    now[0] = 0.6
    assert t.settled()
    t.textured()
    assert t.next_delay() is None


def test_session_caches_the_model(model_dir):
    from facesketch.core import session

    session.reset()
    s = session.get()
    assert s is session.get()
    rec = s.reconstructor(model_dir)
    assert s.reconstructor(model_dir) is rec and s.loaded(model_dir) is rec
    assert len(s.landmark_entries()) == 83
    assert [n for n, _ in s.bundled_cs_faces()] == ["anime", "caricature", "chibi", "elf", "goblin",
                                                    "toon"]
    lf = lfm.read(REPO / "data" / "example" / "sketch_landmarks.json")
    from facesketch.core import pipeline
    from facesketch.core.reconstruct import Settings

    out = s.solve(rec, pipeline.Request(lf, Settings()))
    assert out.vertices.shape == (2041, 3) and s.last_solve is out
    with pytest.raises(ValueError, match="not found"):
        s.reconstructor(model_dir / "missing")
    session.reset()


# ---- positional landmark names (issue 12, trip 4)
def test_landmark_names_by_position_mirror_and_side(entries):
    names = bl.LANDMARK_NAMES
    assert len(set(names)) == 83 and bl.landmark_name(5) == names[5]
    perm = landmarks83.mirror_permutation(entries)
    for i in range(83):  # a name's mirror partner has the mirrored name
        assert bl.mirror_name(names[i]) == names[perm[i]], (i, names[i])
    # .L is the subject's left = the image's right, in the example's landmarks
    pts = np.array(json.loads((REPO / "data" / "example" / "sketch_landmarks.json").read_text())["points"])
    mid = np.median(pts[:, 0])
    for i, n in enumerate(names):
        if ".L" in n:
            assert pts[i, 0] > mid, n
        if ".R" in n:
            assert pts[i, 0] < mid, n
    assert "mouth.outer.upper.L.2" in names
    # upper points lie above (smaller image y) the lower ones of the same part
    for part in ("eye", "brow", "mouth.outer", "mouth.inner"):
        for side in ("L", "R"):
            up = [i for i, n in enumerate(names) if n.startswith(f"{part}.upper.{side}")]
            lo = [i for i, n in enumerate(names) if n.startswith(f"{part}.lower.{side}")]
            assert pts[up, 1].mean() < pts[lo, 1].mean(), (part, side)


def test_sketch_size_limits(tmp_path):
    from facesketch.core import images
    from facesketch.core.detect import MAX_SIDE

    bl.check_sketch_limits("a.png", MAX_SIDE, 100)
    with pytest.raises(ValueError, match="at most"):
        bl.check_sketch_limits("a.png", MAX_SIDE + 1, 100)
    with pytest.raises(ValueError, match="samples"):
        bl.check_sketch_limits("a.png", 8192, 8192, 3)
    p = tmp_path / "wide.png"
    images.write_image(np.zeros((2, MAX_SIDE + 8, 3), np.float32), p)
    with pytest.raises(ValueError, match=f"{MAX_SIDE + 8}x2"):
        bl.check_sketch_header(p)
    assert bl.check_sketch_header(REPO / "data" / "example" / "sketch.png") == (1024, 1024)


def test_live_status_words():
    assert bl.live_status(False, True, True) is None
    assert "Reconstruct" in bl.live_status(True, True, False)[0]
    assert "Reconstruct" in bl.live_status(True, False, False)[0]
    assert "follows" in bl.live_status(True, True, True, has_cartoon=True)[0]
    assert "does not follow" in bl.live_status(True, True, True, True, cartoon_follows=False)[0]
