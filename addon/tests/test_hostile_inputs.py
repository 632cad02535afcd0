"""Hostile input (the reliability issue): crafted images, names, outputs and meshes give one
clean line on stderr and exit 2, fast, with nothing half-written and no input overwritten.
Every case runs the real command line."""

import json
import os
import shutil
import struct
import subprocess
import time
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from conftest import REPO

TOOL = REPO / "tools" / "facesketch"
EXAMPLE = REPO / "data" / "example"
TOON = REPO / "data" / "cartoon" / "toon"


def run(*args, timeout=120):
    t0 = time.perf_counter()
    r = subprocess.run([str(TOOL), *map(str, args)], capture_output=True, text=True,
                       timeout=timeout, cwd=str(REPO))
    r.seconds = time.perf_counter() - t0
    return r


def refused(r, *words):
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def png_header_only(path: Path, w: int, h: int) -> Path:
    """A PNG whose IHDR claims w x h RGB pixels, with a tiny IDAT."""
    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    data = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\x00" * 64)) + chunk(b"IEND", b""))
    path.write_bytes(data)
    return path


def test_images_that_are_not_what_they_say(tmp_path, model_dir):
    plugin = tmp_path / "x.null?RES=8192x8192&CHANNELS=2000"
    plugin.write_bytes(b"anything")
    refused(run("detect", plugin, "--out", tmp_path / "a.json"), "may not contain '?'")
    gif = tmp_path / "bomb.png"
    gif.write_bytes(b"GIF89a" + b"\xff\xff\xff\xff" + b"\x00" * 64)
    refused(run("detect", gif, "--out", tmp_path / "a.json"), str(gif), "not a PNG, JPEG, TIFF or WebP")
    big = png_header_only(tmp_path / "huge.png", 60000, 60000)
    r = run("detect", big, "--out", tmp_path / "a.json")
    refused(r, str(big), "60000x60000")
    assert r.seconds < 5
    assert not (tmp_path / "a.json").exists()


def test_outputs_never_overwrite_inputs_or_half_write(tmp_path, model_dir):
    sketch = tmp_path / "sketch.png"
    shutil.copyfile(EXAMPLE / "sketch.png", sketch)
    before = sketch.read_bytes()
    refused(run("detect", sketch, "--out", sketch), "is also an input")
    assert sketch.read_bytes() == before
    link = tmp_path / "dangling.json"
    link.symlink_to(tmp_path / "no" / "such" / "dir" / "x.json")
    refused(run("detect", sketch, "--out", link), "does not exist")
    assert not (tmp_path / "no").exists()
    out = tmp_path / "out"
    (out / "report.json").mkdir(parents=True)
    refused(run("reconstruct", EXAMPLE / "sketch_landmarks.json", "--out", out), "report.json",
            "is a directory")
    assert sorted(p.name for p in out.iterdir()) == ["report.json"]


def test_full_disk_names_the_path(tmp_path, model_dir):
    if not os.path.exists("/dev/full"):
        pytest.fail("/dev/full is needed for this test")
    refused(run("detect", EXAMPLE / "sketch.png", "--out", "/dev/full"), "/dev/full",
            "no space left")


def test_concurrent_writers_of_one_output(tmp_path, model_dir):
    out = tmp_path / "same.json"

    def one(_):
        return run("detect", EXAMPLE / "sketch.png", "--out", out, "--quiet").returncode

    with ThreadPoolExecutor(4) as pool:
        codes = list(pool.map(one, range(8)))
    assert codes == [0] * 8
    assert json.loads(out.read_text())["format"] == "facesketch.landmarks"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp-")]


def test_messages_are_one_line_and_escape_control_characters(tmp_path, model_dir):
    bad = tmp_path / "bad\x1b[31mname.json"
    bad.write_text("x")
    line = refused(run("reconstruct", bad, "--out", tmp_path / "o"))
    assert "\x1b" not in line and "\\x1b[31m" in line
    digits = tmp_path / "digits.json"
    digits.write_text('{"format": "facesketch.landmarks", "version": 1, "points": [' + "7" * 5000 + "]}")
    refused(run("reconstruct", digits, "--out", tmp_path / "o"), str(digits))


def test_cs_faces_from_elsewhere(tmp_path, model_dir):
    # Too many vertices: refused while streaming, long before the file's end.
    many = tmp_path / "many" / "face.obj"
    many.parent.mkdir()
    with open(many, "w") as f:
        f.write("v 0 0 0\n" * 1_000_000)
    shutil.copyfile(TOON / "texture.png", many.parent / "texture.png")
    r = run("reconstruct", EXAMPLE / "sketch_landmarks.json", "--out", tmp_path / "o1",
            "--cartoon", many)
    refused(r, str(many), "more than 2041 vertices")
    assert r.seconds < 10
    # An .mtl pointing outside the CS-face's folder.
    d = tmp_path / "cs"
    shutil.copytree(TOON, d)
    (d / "face.mtl").write_text("newmtl m\nmap_Kd /etc/passwd\n")
    refused(run("reconstruct", EXAMPLE / "sketch_landmarks.json", "--out", tmp_path / "o2",
                "--cartoon", d / "face.obj"), "outside the CS-face's folder")
    assert not (tmp_path / "o2").exists()
