"""Invariants that look inside the synthesised textures (paper section 7): the Poisson blend is
seamless where a hard paste would not be, and the cartoon transfer keeps the CS-face's own
colours on the layout's border. Each fails on the deliberate bug named in its docstring."""

import numpy as np
import pytest

from conftest import REPO

SIZE = 256


@pytest.fixture(scope="module")
def synth(native, model_dir):
    from facesketch.core import landmark_file, reconstruct

    rec = reconstruct.Reconstructor(model_dir)
    lf = landmark_file.read(REPO / "data" / "example" / "sketch_landmarks.json")
    lm3 = rec.reconstruct(lf, reconstruct.Settings()).landmarks3d
    return rec.texture_synthesizer(SIZE), lm3


def _border(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of 4-neighbour texels (inside, outside) across the mask's border (flat indices)."""
    h, w = mask.shape
    idx = np.arange(h * w).reshape(h, w)
    ins, outs = [], []
    for dy, dx in ((0, 1), (1, 0), (0, -1), (-1, 0)):
        a = mask[max(0, -dy):h - max(0, dy), max(0, -dx):w - max(0, dx)]
        b = mask[max(0, dy):h - max(0, -dy) or None, max(0, dx):w - max(0, -dx) or None]
        ia = idx[max(0, -dy):h - max(0, dy), max(0, -dx):w - max(0, dx)]
        ib = idx[max(0, dy):h - max(0, -dy) or None, max(0, dx):w - max(0, -dx) or None]
        sel = a & ~b
        ins.append(ia[sel])
        outs.append(ib[sel])
    return np.concatenate(ins), np.concatenate(outs)


def test_poisson_blend_is_seamless_where_a_hard_paste_is_not(synth):
    """Bug caught: the Poisson blend replaced by a hard paste of the region's texture.

    The human texture must be the outline subject's texture with every region's winner
    Poisson-blended in, in BLEND_ORDER (paper section 7.1); and that blend is seamless: with a
    region texture 0.2 brighter than the base, the step across the region's border stays small,
    where a paste would step by 0.2."""
    from facesketch.core import texture

    s, lm3 = synth
    out, report = s.blend_regions(lm3, "female", "european", 0)
    valid = s.layout.valid
    ref = s.subject_texture(report["regions"]["outline"]["subject"]).copy()
    for region in texture.BLEND_ORDER:
        guide = s.subject_texture(report["regions"][region]["subject"])
        ref = np.asarray(s.fs.poisson_blend(ref, guide, s.region_mask(region), valid))
    assert np.allclose(out, np.clip(ref, 0, 1), atol=1e-6)
    flat = lambda a: a.reshape(-1, a.shape[-1])  # noqa: E731
    base = s.subject_texture(report["regions"]["outline"]["subject"])
    for region in texture.BLEND_ORDER:
        mask = s.region_mask(region) & valid
        brighter = np.clip(base + 0.2, 0, 1.2).astype(np.float32)
        blended = np.asarray(s.fs.poisson_blend(base, brighter, mask, valid))
        i, o = _border(mask)
        keep = valid.ravel()[o]
        i, o = i[keep], o[keep]
        assert len(i) > 20, region
        step = np.linalg.norm((flat(blended)[i] - flat(blended)[o]).mean(axis=0))
        paste = np.linalg.norm((flat(brighter)[i] - flat(base)[o]).mean(axis=0))
        assert paste > 0.3 and step < 0.1 * paste, (region, step, paste)


def test_cartoon_transfer_keeps_the_cs_face_on_the_border(synth):
    """Bug caught: the cartoon texture's boundary correction (the harmonic h) removed."""
    from facesketch.core import cartoon

    s, lm3 = synth
    human, _ = s.synthesize(lm3, "male", "african", 7)
    cs = cartoon.load_cs_face(REPO / "data" / "cartoon" / "toon" / "face.obj", s.rec.triangles,
                              s.rec.fs)
    out = s.cartoon_texture(human, cs.texture, 0.2, "rgb")
    cs_tex = s._resize(cs.texture)
    interior = s.layout.interior & s.layout.inside
    i, _o = _border(interior)
    flat = lambda a: a.reshape(-1, a.shape[-1])  # noqa: E731
    on_border = np.abs(flat(out)[i] - flat(cs_tex)[i]).mean()
    detail = np.abs(flat(0.8 * (human - s.mean_texture()))[i]).mean()
    assert detail > 0.01  # the human detail is not negligible there...
    assert on_border < 0.35 * detail, (on_border, detail)  # ...but the border stays the CS-face's
