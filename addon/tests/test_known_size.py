"""A known size (facesketch.core.known_size, --ipd-mm / --face-width-mm) and the auto method."""

import json
import subprocess

import numpy as np
import pytest

from conftest import REPO

EXAMPLE = REPO / "data" / "example" / "sketch_landmarks.json"


def _held_file(rec, i=0):
    """A camera-known 1 px landmark file of held-out subject ``i`` (the evaluation's protocol)
    and its truth (#V by 3)."""
    from facesketch.core import landmark_file as lf
    from facesketch.evaluation import evaluate as ev

    held, truth = ev.heldout_set(rec, "heldout")
    p = ev.draw_protocol(len(held))[i]
    cam = rec.fs.Camera(rec.fs.Projection.PERSPECTIVE, p["focal_length_px"], ev.PRINCIPAL_POINT,
                        ev.IMAGE_SIDE, ev.IMAGE_SIDE)
    gt = np.ascontiguousarray(truth[i][rec.landmark_vertices])
    uv = np.asarray(rec.fs.LandmarkEstimator.project(gt, cam, np.array(p["centre_mm"]), 0.0))
    camera = {"model": "perspective", "focal_length_px": p["focal_length_px"],
              "principal_point": list(ev.PRINCIPAL_POINT)}
    return lf.parse(ev.landmark_doc(uv + p["unit_noise"], camera), "held 0"), held[i], truth[i]


def test_scaling_keeps_every_projection(rec):
    from facesketch.core import known_size as ks

    lf, s, truth = _held_file(rec)
    names = list(rec.model.landmark_names)
    est = rec.landmarks3d(lf, None, None)
    lm = np.asarray(est.landmarks)
    out, k, m, info = ks.apply(lm, names, ipd_mm=66.0)
    assert abs(ks.ipd(out, names) - 66.0) < 1e-9 and info["ipd_mm"] == 66.0 and k != 1.0
    assert np.allclose(out.mean(axis=0), lm.mean(axis=0))        # stays in place
    cam = rec.camera(lf)
    c = np.asarray(est.camera_centre)
    before = np.asarray(rec.fs.LandmarkEstimator.project(np.ascontiguousarray(lm), cam, c, 0.0))
    after = np.asarray(rec.fs.LandmarkEstimator.project(np.ascontiguousarray(out), cam,
                                                        m + k * (c - m), 0.0))
    assert np.abs(before - after).max() < 1e-6
    # both measurements: the geometric mean of their scales; none: unchanged
    both = ks.scale_for(lm, names, ipd_mm=66.0, face_width_mm=150.0)
    assert np.isclose(both, np.sqrt(66.0 / ks.ipd(lm, names) * 150.0 / ks.face_width(lm, names)))
    same, k1, _, none = ks.apply(lm, names)
    assert same is lm and k1 == 1.0 and none is None


def test_the_true_size_removes_the_size_error(rec):
    from facesketch.core import known_size as ks
    from facesketch.core import reconstruct
    from facesketch.evaluation import evaluate as ev

    lf, s, truth = _held_file(rec)
    names = list(rec.model.landmark_names)
    gt = truth[rec.landmark_vertices]
    base = reconstruct.Settings(gender=s["gender"], ethnicity=s["ethnicity"])
    r0 = rec.reconstruct(lf, base)
    assert "known_size" not in r0.report
    errs = []
    for kw in ({"ipd_mm": round(ks.ipd(gt, names), 3)},
               {"face_width_mm": round(ks.face_width(gt, names), 3)}):
        r = rec.reconstruct(lf, reconstruct.Settings(gender=s["gender"], ethnicity=s["ethnicity"], **kw))
        assert r.report["known_size"]["scale"] > 0
        size = ks.ipd(r.landmarks3d, names) if "ipd_mm" in kw else ks.face_width(r.landmarks3d, names)
        assert abs(size - next(iter(kw.values()))) < 1e-6
        errs.append(ev.aligned_errors(rec.fs, r.vertices, truth, False)[0].mean())
    e0 = ev.aligned_errors(rec.fs, r0.vertices, truth, False)[0].mean()
    sim = ev.aligned_errors(rec.fs, r0.vertices, truth, True)[0].mean()
    # the size error is gone: the rigid error comes down to about the similarity-aligned one
    assert max(errs) < e0 and max(errs) < sim + 0.5, (errs, e0, sim)


def test_out_of_range_sizes_are_refused(rec):
    from facesketch.core import reconstruct

    with pytest.raises(ValueError, match="interpupillary distance .* 20"):
        reconstruct.Settings(ipd_mm=20.0).validate()
    with pytest.raises(ValueError, match="face width .* 400"):
        reconstruct.Settings(face_width_mm=400.0).validate()
    r = subprocess.run([str(REPO / "tools" / "facesketch"), "reconstruct", str(EXAMPLE), "--out",
                        "/tmp/fs-known-size-never", "--ipd-mm", "20"], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "20" in r.stderr


def test_cli_ipd_reaches_the_report(tmp_path):
    out = tmp_path / "o"
    r = subprocess.run([str(REPO / "tools" / "facesketch"), "reconstruct", str(EXAMPLE), "--out",
                        str(out), "--no-texture", "--ipd-mm", "63"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["known_size"]["ipd_mm"] == 63.0


def test_auto_is_the_measured_method_and_the_addon_default(rec):
    from facesketch.core import options, reconstruct, surfaces

    lf, s, _ = _held_file(rec)
    st = reconstruct.Settings(gender=s["gender"], ethnicity=s["ethnicity"])
    lm = np.asarray(rec.landmarks3d(lf, None, st).landmarks)
    va, info = rec.surface(lm, "auto", st)
    want = "linear" if rec.model.num_subjects >= surfaces.AUTO_LINEAR_SUBJECTS else "meshik"
    assert surfaces.auto_method(rec) == want
    vb, _ = rec.surface(lm, want, st)
    assert info["auto"] == want and np.array_equal(va, vb)
    assert options.METHOD.enum_default() == "AUTO"
    assert options.METHOD.default == "meshik"      # the command line's (INTERFACE.md)
