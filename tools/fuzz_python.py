"""Fuzz the Python readers of user files with atheris (libFuzzer for Python; issue 18, item 5).

The native readers are fuzzed by tools/fuzz.sh; these are the ones written in Python, each fed
the fuzzer's bytes as a file on disk, through the same entry point the command line uses:

=================  =====================================================================
target             reads the bytes as
=================  =====================================================================
landmark_file      a landmark file (``landmark_file.read``: JSON, format, values, geometry)
cs_face            a CS-face: ``[obj length u16][OBJ][MTL]`` as face.obj + face.mtl beside
                   a valid texture (``cartoon.load_cs_face``: OBJ, mtllib, map_Kd, topology)
png                a PNG (``png.read_png`` with the native unfilter: chunks, CRCs, zlib)
bundle_manifest    a model bundle's ``bundle.json`` beside small member files
                   (``ModelBundle.open``, then its subject and texture lookups)
=================  =====================================================================

The one thing that must hold: each call returns, or raises ValueError (the command line's clean
"exit 2, one line" errors; BundleError is one). Any other exception, a hang (-timeout) or a
memory blow-up (-rss_limit_mb) is a finding: atheris stops and writes the input to the artifact
prefix. Add it to the target's seed corpus as tools/fuzz_corpus/<target>/regression_<what>
(pytest replays every seed: addon/tests/test_fuzz_corpora.py) and fix the reader.

    tools/fuzz_python.py TARGET [libFuzzer options] [CORPUS_DIR...]
    tools/fuzz_python.py --write-seeds     (re)write tools/fuzz_corpus/ from committed files

Run by tools/fuzz.sh after the native targets, with build/venv's atheris (tools/requirements).
"""

from __future__ import annotations

import atexit
import json
import os
import shutil
import struct
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CORPUS = REPO / "tools" / "fuzz_corpus"
TARGETS = ("landmark_file", "cs_face", "png", "bundle_manifest")
_WORK: list[Path] = []


def _work() -> Path:
    """A scratch folder for the files a target writes, made on first use and removed at exit
    (libFuzzer ends the process with exit(), which still runs atexit handlers)."""
    if not _WORK:
        _WORK.append(Path(tempfile.mkdtemp(prefix="facesketch-pyfuzz-")))
        atexit.register(shutil.rmtree, _WORK[0], ignore_errors=True)
    return _WORK[0]


def _setup_modules(instrument: bool):
    atheris = None
    if instrument:
        import atheris

        with atheris.instrument_imports(include=["facesketch"]):
            from facesketch.core import bundle, cartoon, landmark_file, native, obj, png  # noqa
    from facesketch.core import bundle, cartoon, landmark_file, native, obj, png  # noqa: F811
    return atheris, bundle, cartoon, landmark_file, native, obj, png


def _template_triangles() -> "np.ndarray":  # noqa: F821
    import numpy as np

    from facesketch.core import obj

    _v, f, _uv = obj.read_obj(REPO / "data" / "cartoon" / "toon" / "face.obj")
    return np.asarray(f)


def make_target(name: str, instrument: bool = True):
    """The TestOneInput function of one target (imports and fixtures done once). Without
    ``instrument`` atheris is not needed: the pytest replay of the seed corpora uses that."""
    atheris, bundle, cartoon, landmark_file, native, obj, png = _setup_modules(instrument)
    core = native.load()
    folder = _work() / name
    folder.mkdir(parents=True, exist_ok=True)

    if name == "landmark_file":
        path = folder / "landmarks.json"

        def one(data: bytes) -> None:
            path.write_bytes(data)
            try:
                landmark_file.read(path)
            except ValueError:
                pass

    elif name == "cs_face":
        triangles = _template_triangles()
        shutil.copyfile(REPO / "data" / "cartoon" / "toon" / "texture.png", folder / "texture.png")
        face, mtl = folder / "face.obj", folder / "face.mtl"

        def one(data: bytes) -> None:
            n = struct.unpack("<H", data[:2])[0] if len(data) >= 2 else 0
            face.write_bytes(data[2:2 + n])
            mtl.write_bytes(data[2 + n:])
            try:
                cartoon.load_cs_face(face, triangles, core)
            except ValueError:
                pass

    elif name == "png":
        path = folder / "image.png"

        def one(data: bytes) -> None:
            path.write_bytes(data)
            try:
                png.read_png(path, core)
            except ValueError:
                pass

    elif name == "bundle_manifest":
        root = folder / "bundle"
        members = {bundle.MODEL_FILE: b"m" * 64, bundle.MEAN_TEXTURE: b"p" * 32,
                   "textures/s0.png": b"t" * 16, **{t: b"{}" for t in bundle.TABLES}}
        for rel, blob in members.items():
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            (root / rel).write_bytes(blob)

        def one(data: bytes) -> None:
            (root / bundle.MANIFEST).write_bytes(data)
            try:
                b = bundle.ModelBundle.open(root)
                dict(b.summary)
                for i, _s in enumerate(b.train_subjects):
                    b.texture_file(i)
            except ValueError:
                pass

    else:
        raise SystemExit(f"fuzz_python: unknown target {name!r} (one of {', '.join(TARGETS)})")
    return atheris, one


def write_seeds() -> None:
    """Seed corpora from the project's own files: real inputs the fuzzer mutates. The
    fuzzer's findings (``regression_*``) are kept."""
    sys.path.insert(0, str(REPO / "build" / "python"))
    from facesketch.core import bundle

    for old in CORPUS.glob("*/*"):
        if not old.name.startswith("regression_"):
            old.unlink()
    seeds: dict[str, dict[str, bytes]] = {t: {} for t in TARGETS}
    ex = REPO / "data" / "example"
    for p in sorted(ex.rglob("*.json")):
        seeds["landmark_file"][p.stem] = p.read_bytes()
    seeds["landmark_file"]["empty_object"] = b"{}"
    for name in ("toon", "goblin"):
        obj_bytes = (REPO / "data" / "cartoon" / name / "face.obj").read_bytes()
        mtl = b"newmtl m\nmap_Kd texture.png\n"
        head = b"mtllib face.mtl\n"
        seeds["cs_face"][name] = struct.pack("<H", min(len(head + obj_bytes), 65535)) + \
            (head + obj_bytes)[:65535] + mtl
    seeds["cs_face"]["tiny"] = struct.pack("<H", 40) + b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".ljust(40) + \
        b"map_Kd texture.png\n"
    for p in sorted((REPO / "data").rglob("*.png")):
        if p.stat().st_size <= 64 * 1024:
            seeds["png"][p.parent.name + "_" + p.stem] = p.read_bytes()
    from facesketch.core import png

    import numpy as np

    rng = np.random.default_rng(1)
    for shape in ((3, 5, 1), (4, 4, 3), (2, 7, 4), (9, 1, 2)):
        img = rng.random(shape).astype(np.float32)
        seeds["png"][f"synthetic_{'x'.join(map(str, shape))}"] = png.encode_png(img)
    manifest = {"format": bundle.FORMAT, "version": bundle.VERSION,
                "files": {bundle.MODEL_FILE: 64, bundle.MEAN_TEXTURE: 32, "textures/s0.png": 16,
                          **{t: 2 for t in bundle.TABLES}},
                "subjects": [{"subject_id": "s0", "gender": "female", "ethnicity": "european",
                              "texture": "textures/s0.png"}],
                "summary": {}}
    seeds["bundle_manifest"]["valid"] = json.dumps(manifest).encode()
    seeds["bundle_manifest"]["old_version"] = json.dumps({**manifest, "version": 0}).encode()
    for target, files in seeds.items():
        d = CORPUS / target
        d.mkdir(parents=True, exist_ok=True)
        for stem, blob in files.items():
            (d / stem).write_bytes(blob)
        print(f"fuzz_python: {target}: {len(files)} seeds in {d.relative_to(REPO)}")


def main(argv: list[str]) -> int:
    if argv[1:2] == ["--write-seeds"]:
        write_seeds()
        return 0
    if len(argv) < 2 or argv[1] not in TARGETS:
        print(__doc__, file=sys.stderr)
        return 2
    atheris, one = make_target(argv[1])
    atheris.Setup([argv[0]] + argv[2:], one)
    atheris.Fuzz()
    return 0


if __name__ == "__main__":
    os.environ.setdefault("FACESKETCH_QUIET", "1")
    sys.exit(main(sys.argv))
