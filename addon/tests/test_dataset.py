"""The dataset builder: deterministic for a seed, labelled as asked, CLI errors are clean."""

import json
import subprocess

import numpy as np
import pytest

from conftest import REPO


@pytest.fixture(scope="module")
def small_builds(native, data_dir, tmp_path_factory):
    from facesketch.building import dataset

    s = dataset.BuildSettings(train_count=12, train_female=7, heldout_count=4, heldout_female=2,
                              texture_size=64, skin_tone_components=3)
    outs = []
    for k in range(2):
        out = tmp_path_factory.mktemp(f"build{k}")
        dataset.build(data=data_dir, out=out, settings=s, progress=None)
        outs.append(out)
    return outs


def test_build_is_deterministic(native, small_builds):
    a, b = small_builds
    assert np.array_equal(np.load(a / "dataset" / "train_vertices.npy"),
                          np.load(b / "dataset" / "train_vertices.npy"))
    ma = native.load_statistical_model(str(a / "model.fsm"))
    mb = native.load_statistical_model(str(b / "model.fsm"))
    assert np.array_equal(ma.landmark_pca.components, mb.landmark_pca.components)
    assert np.array_equal(ma.skin_tones.means, mb.skin_tones.means)
    ja = json.loads((a / "dataset" / "subjects.json").read_text())
    jb = json.loads((b / "dataset" / "subjects.json").read_text())
    assert ja == jb


def test_small_build_counts(small_builds):
    doc = json.loads((small_builds[0] / "dataset" / "subjects.json").read_text())
    train = [s for s in doc["subjects"] if s["split"] == "train"]
    assert len(train) == 12 and sum(s["gender"] == "female" for s in train) == 7
    assert {s["ethnicity"] for s in train} == {"european", "african", "asian"}
    report = json.loads((small_builds[0] / "build_report.json").read_text())
    assert set(report["timings_ms"]) >= {"template", "ict_registration", "textures", "total"}


def test_skin_blend_weights():
    from facesketch.building.dataset import skin_blend

    assert skin_blend(20) == [("young", 1.0)]
    assert skin_blend(90) == [("old", 1.0)]
    (a, wa), (b, wb) = skin_blend(40)
    assert (a, b) == ("young", "middleage") and np.isclose(wa + wb, 1.0) and np.isclose(wb, 0.6)


def _run(*args):
    return subprocess.run([str(REPO / "tools" / "facesketch"), *args], capture_output=True,
                          text=True)


def test_cli_errors_are_one_line_exit_2(tmp_path):
    r = _run("info", "--model", str(tmp_path / "nowhere"))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "nowhere" in r.stderr
    r = _run("build-model", "--data", str(tmp_path / "nodata"), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "nodata" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "o" / "model.fsm").exists()
    r = _run("no-such-command")
    assert r.returncode == 2
