"""build-model's configurations (paper, the default / wide) and shared textures (texture_count)."""

import json
import subprocess

import numpy as np
import pytest

from conftest import REPO


def test_configs():
    from facesketch.building import dataset

    paper = dataset.config("paper")
    assert paper == dataset.BuildSettings() and paper.train_count == 100
    assert paper.texture_count == 0 and paper.generator.asym_amplitude == 0
    assert dataset.DEFAULT_CONFIG == "paper"
    d = dataset.config("wide")
    assert d.train_count > paper.train_count and d.generator.modifier_fraction == 1.0
    # one generator for the wide training population and the second held-out set
    from facesketch.building import generator, wide_heldout

    assert d.generator == wide_heldout.WideSettings().generator == generator.WIDE
    assert dataset.HELDOUT_GENERATOR == paper.generator == generator.PAPER
    assert list(paper.as_dict()) == list(dataset.STORED_KEYS)      # the stored layout
    assert paper.as_dict()["identity_sd"] == 0.8 and "generator" not in paper.as_dict()
    d.train_count = 3                                  # a copy: the registry is unchanged
    assert dataset.CONFIGS["wide"].train_count != 3
    with pytest.raises(ValueError, match="'nope'.*wide, paper"):
        dataset.config("nope")
    r = subprocess.run([str(REPO / "tools" / "facesketch"), "build-model", "--config", "nope",
                        "--out", "/tmp/fs-config-never"], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "nope" in r.stderr


@pytest.fixture(scope="module")
def shared_build(native, data_dir, tmp_path_factory):
    from facesketch.building import bundle_writer, dataset
    from facesketch.core.paths import project_data_dir

    s = dataset.config("wide")
    s.train_count, s.train_female, s.heldout_count, s.heldout_female = 18, 9, 3, 2
    s.texture_size, s.skin_tone_components, s.texture_count = 64, 3, 12
    out = tmp_path_factory.mktemp("shared")
    dataset.build(data=data_dir, out=out, settings=s, progress=None)
    bundle_writer.write(out, project_data_dir(), head=False)
    return out, s


def test_shared_textures(shared_build):
    out, s = shared_build
    doc = json.loads((out / "dataset" / "subjects.json").read_text())
    train = [x for x in doc["subjects"] if x["split"] == "train"]
    by_id = {x["subject_id"]: x for x in train}
    own = {x["subject_id"] for x in train if x["texture"] == f"textures/{x['subject_id']}.png"}
    assert {x["subject_id"] for x in train[:s.texture_count]} <= own
    assert s.texture_count <= len(own) < s.train_count
    for x in train:
        src = x["texture"][len("textures/"):-len(".png")]
        if src == x["subject_id"]:
            continue
        assert src in own
        y = by_id[src]
        assert (y["gender"], y["ethnicity"]) == (x["gender"], x["ethnicity"])
        assert x["tone"] == y["tone"] and x["forehead_rgb"] == y["forehead_rgb"]
        assert not x["symmetric"] and x["asym"]       # the wide generator: asymmetric faces
    files = sorted(p.name for p in (out / "dataset" / "textures").glob("*.png"))
    held = [x for x in doc["subjects"] if x["split"] == "heldout"]
    assert len(files) == len(own) + len(held)
    manifest = json.loads((out / "bundle" / "bundle.json").read_text())
    assert len(manifest["subjects"]) == s.train_count
    assert len({e["texture"] for e in manifest["subjects"]}) == len(own)
    assert len(list((out / "bundle" / "textures").glob("*.png"))) == len(own)


def test_the_first_heldout_set_ignores_the_training_config(shared_build, native, data_dir,
                                                          tmp_path):
    from facesketch.building import dataset

    out, _ = shared_build
    s = dataset.config("paper")
    s.train_count, s.train_female, s.heldout_count, s.heldout_female = 6, 3, 3, 2
    s.texture_size, s.skin_tone_components = 64, 3
    dataset.build(data=data_dir, out=tmp_path, settings=s, progress=None)
    assert np.array_equal(np.load(tmp_path / "dataset" / "heldout_vertices.npy"),
                          np.load(out / "dataset" / "heldout_vertices.npy"))
