"""The Python fuzz targets' seed corpora (tools/fuzz_corpus/, with the regressions the fuzzer
found) replayed through the same harness as tools/fuzz_python.py, without atheris: every seed
must load or raise ValueError. Plus the OBJ reader's findings as named cases."""

import importlib.util
import sys

import pytest

from conftest import REPO

spec = importlib.util.spec_from_file_location("fuzz_python", REPO / "tools" / "fuzz_python.py")
fuzz_python = importlib.util.module_from_spec(spec)
sys.modules["fuzz_python"] = fuzz_python
spec.loader.exec_module(fuzz_python)


@pytest.mark.parametrize("target", fuzz_python.TARGETS)
def test_seed_corpus_replays_cleanly(target):
    seeds = sorted((fuzz_python.CORPUS / target).iterdir())
    assert len(seeds) >= 2, f"the {target} seed corpus is missing"
    _atheris, one = fuzz_python.make_target(target, instrument=False)
    for seed in seeds:
        one(seed.read_bytes())  # anything but ValueError propagates and fails


@pytest.mark.parametrize("line", [
    "f 1 2 3000000000000000000000000000000000000000",  # the fuzzer's OverflowError
    "f 1 2 -9999999999999999999999",
    "f 1/900000000000000000000 2/1 3/1",
    "f 1 2 7",
])
def test_obj_face_indices_out_of_range(tmp_path, line):
    from facesketch.core import obj

    p = tmp_path / "bad.obj"
    p.write_text(f"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\n{line}\n")
    with pytest.raises(ValueError, match="bad.obj"):
        obj.read_obj(p)


@pytest.mark.parametrize("text", ["v 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
                                  "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0\nf 1/1 2/1 3/1\n"])
def test_obj_short_vertex_lines(tmp_path, text):
    from facesketch.core import obj

    p = tmp_path / "short.obj"
    p.write_text(text)
    with pytest.raises(ValueError, match="short.obj"):
        obj.read_obj(p)
