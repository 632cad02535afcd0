"""The model folder's layout has one owner (building/model_folder.py, issue 11 item 3): every
path build-model writes is named there, the built model matches it, and no other module of the
package or tools spells the layout's names."""

import re

import numpy as np
import pytest

from conftest import REPO


def test_the_built_model_has_the_layout(model_dir):
    from facesketch.building import model_folder

    f = model_folder.of(model_dir)
    assert f.is_built()
    for p in (f.model_file, f.mean_face_file, f.mean_texture_file, f.registration_report,
              f.build_report, f.subjects_file, f.vertices_file("train"),
              f.vertices_file("heldout"), f.bundle_dir / "bundle.json"):
        assert p.is_file(), p
    held = f.subjects("heldout")
    assert len(held) == len(np.load(f.vertices_file("heldout"), mmap_mode="r"))
    for s in f.subjects("train")[:3]:
        assert f.dataset_file(s["texture"]).is_file()
    assert f.sketches("train").parent == f.sketches_root


def test_bad_names_are_refused(tmp_path):
    from facesketch.building import model_folder

    f = model_folder.of(tmp_path)
    assert not f.is_built()
    for bad in ("test", "../x"):
        with pytest.raises(ValueError):
            f.vertices_file(bad)
    with pytest.raises(ValueError, match="relative to dataset"):
        f.dataset_file("../../etc/passwd")
    with pytest.raises(ValueError, match="sketch set"):
        f.sketches("a/b")


#: The layout's own names, as path pieces a module would join itself.
LAYOUT = re.compile(r'/ "(dataset|sketches)"|"(subjects\.json|(train|heldout)_vertices\.npy|'
                    r'registration\.json|build_report\.json|mean_face\.obj)"')


def test_no_other_module_spells_the_layout():
    files = sorted((REPO / "addon" / "facesketch").rglob("*.py")) + \
        sorted((REPO / "addon" / "extension").glob("*.py")) + sorted((REPO / "tools").glob("*.py"))
    owners = {"building/model_folder.py"}
    found = {}
    for p in files:
        rel = p.relative_to(REPO / "addon" / "facesketch").as_posix() \
            if (REPO / "addon" / "facesketch") in p.parents else p.name
        if rel in owners:
            continue
        hits = [m.group(0) for m in LAYOUT.finditer(p.read_text(encoding="utf-8"))]
        if hits:
            found[rel] = hits
    assert found == {}, f"model folder paths built outside model_folder.py: {found}"
