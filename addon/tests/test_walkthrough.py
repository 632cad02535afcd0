"""docs/examples/walkthrough.py (issue 11): the worked example walks the pipeline stage by stage
on the bundled example and gets what pipeline.run gets; it exits 1 when any stage differs."""

import os
import subprocess
import sys

from conftest import BUILT, REPO


def test_walkthrough_runs_on_the_bundled_example(model_dir, tmp_path):
    out = tmp_path / "walk"
    env = dict(os.environ, PYTHONPATH=str(BUILT))
    r = subprocess.run([sys.executable, str(REPO / "docs" / "examples" / "walkthrough.py"),
                        str(REPO / "data" / "example" / "sketch_landmarks.json"), str(model_dir),
                        str(out)], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert [ln.split(".")[0] for ln in lines] == [str(k) for k in range(1, 10)], r.stdout
    assert "surface (2041, 3) by meshik" in r.stdout
    assert "NO" not in lines[-1] and lines[-1].count("yes") == 4
    for name in ("face.obj", "face_texture.png", "cartoon.obj", "cartoon_texture.png"):
        assert (out / name).stat().st_size > 1000, name
    assert len(lines) < 20 and len((REPO / "docs" / "examples" / "walkthrough.py")
                                   .read_text().splitlines()) <= 110
