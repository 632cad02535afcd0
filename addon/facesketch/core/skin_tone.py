"""Skin tone: the forehead patch, CIELAB / CIEDE2000, and the tone transfer that makes the chosen
swatch set the skin colour (issue 14). bpy-free.

The skin-tone bases (paper section 4) are the means of a Gaussian mixture fitted to the training
subjects' forehead colours (mean sRGB of the forehead patch, :func:`forehead_triangles`). The
region search (Eq. 6) only weighs subjects by their likelihood under the chosen base, so with few
subjects near a base the synthesised skin can stay far from it. :func:`transfer_tone` moves the
synthesised texture onto the base in CIELAB, a perceptual colour space: each axis is scaled by
target / forehead median (a ratio, so shading and pores keep their relative contrast and
neutral hair or shadow stays neutral; :func:`tone_map`). The forehead's median colour then
equals the base up to sRGB gamut clipping.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# D65 reference white (CIE 1931 2°), XYZ with Y = 1.
_WHITE = np.array([0.95047, 1.0, 1.08883])
_RGB_TO_XYZ = np.array([[0.4124564, 0.3575761, 0.1804375],
                        [0.2126729, 0.7151522, 0.0721750],
                        [0.0193339, 0.1191920, 0.9503041]])
_XYZ_TO_RGB = np.linalg.inv(_RGB_TO_XYZ)
_EPS = 216.0 / 24389.0
_KAPPA = 24389.0 / 27.0


def srgb_to_lab(rgb) -> np.ndarray:
    """sRGB in 0..1 (... by 3) to CIELAB (D65): L* 0..100, a*, b*."""
    c = np.asarray(rgb, np.float64)
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    xyz = lin @ _RGB_TO_XYZ.T / _WHITE
    f = np.where(xyz > _EPS, np.cbrt(xyz), (_KAPPA * xyz + 16.0) / 116.0)
    return np.stack([116.0 * f[..., 1] - 16.0, 500.0 * (f[..., 0] - f[..., 1]),
                     200.0 * (f[..., 1] - f[..., 2])], axis=-1)


def lab_to_srgb(lab) -> np.ndarray:
    """CIELAB (D65, ... by 3) to sRGB, clipped to 0..1."""
    lab = np.asarray(lab, np.float64)
    fy = (lab[..., 0] + 16.0) / 116.0
    fx = fy + lab[..., 1] / 500.0
    fz = fy - lab[..., 2] / 200.0
    f = np.stack([fx, fy, fz], axis=-1)
    f3 = f ** 3
    xyz = np.where(f3 > _EPS, f3, (116.0 * f - 16.0) / _KAPPA)
    xyz[..., 1] = np.where(lab[..., 0] > _KAPPA * _EPS, fy ** 3, lab[..., 0] / _KAPPA)
    lin = np.clip((xyz * _WHITE) @ _XYZ_TO_RGB.T, 0.0, 1.0)
    return np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * lin ** (1.0 / 2.4) - 0.055)


def delta_e2000(lab1, lab2) -> np.ndarray:
    """CIEDE2000 colour difference (Sharma, Wu & Dalal 2005; kL = kC = kH = 1) of two CIELAB
    arrays (... by 3, broadcast)."""
    lab1, lab2 = np.asarray(lab1, np.float64), np.asarray(lab2, np.float64)
    L1, a1, b1 = lab1[..., 0], lab1[..., 1], lab1[..., 2]
    L2, a2, b2 = lab2[..., 0], lab2[..., 1], lab2[..., 2]
    cbar = 0.5 * (np.hypot(a1, b1) + np.hypot(a2, b2))
    g = 0.5 * (1.0 - np.sqrt(cbar ** 7 / (cbar ** 7 + 25.0 ** 7)))
    a1p, a2p = (1.0 + g) * a1, (1.0 + g) * a2
    c1p, c2p = np.hypot(a1p, b1), np.hypot(a2p, b2)
    h1p = np.degrees(np.arctan2(b1, a1p)) % 360.0
    h2p = np.degrees(np.arctan2(b2, a2p)) % 360.0
    h1p = np.where(c1p == 0.0, 0.0, h1p)
    h2p = np.where(c2p == 0.0, 0.0, h2p)
    dl = L2 - L1
    dc = c2p - c1p
    dh = h2p - h1p
    dh = np.where(dh > 180.0, dh - 360.0, np.where(dh < -180.0, dh + 360.0, dh))
    dh = np.where(c1p * c2p == 0.0, 0.0, dh)
    dhh = 2.0 * np.sqrt(c1p * c2p) * np.sin(np.radians(dh) / 2.0)
    lbar = 0.5 * (L1 + L2)
    cbarp = 0.5 * (c1p + c2p)
    hsum = h1p + h2p
    hbar = np.where(np.abs(h1p - h2p) > 180.0,
                    np.where(hsum < 360.0, hsum + 360.0, hsum - 360.0), hsum) / 2.0
    hbar = np.where(c1p * c2p == 0.0, hsum, hbar)
    t = (1.0 - 0.17 * np.cos(np.radians(hbar - 30.0)) + 0.24 * np.cos(np.radians(2.0 * hbar))
         + 0.32 * np.cos(np.radians(3.0 * hbar + 6.0))
         - 0.20 * np.cos(np.radians(4.0 * hbar - 63.0)))
    d_theta = 30.0 * np.exp(-(((hbar - 275.0) / 25.0) ** 2))
    rc = 2.0 * np.sqrt(cbarp ** 7 / (cbarp ** 7 + 25.0 ** 7))
    sl = 1.0 + 0.015 * (lbar - 50.0) ** 2 / np.sqrt(20.0 + (lbar - 50.0) ** 2)
    sc = 1.0 + 0.045 * cbarp
    sh = 1.0 + 0.015 * cbarp * t
    rt = -np.sin(np.radians(2.0 * d_theta)) * rc
    return np.sqrt((dl / sl) ** 2 + (dc / sc) ** 2 + (dhh / sh) ** 2
                   + rt * (dc / sc) * (dhh / sh))


def forehead_triangles(vertices: np.ndarray, triangles: np.ndarray, landmark_vertices,
                       landmark_names, landmark_regions) -> np.ndarray:
    """Triangle ids of the forehead patch (the skin-tone patch of paper section 4), the one
    definition the model build (skin-tone bases) and the texture synthesis (tone transfer) use:
    centroids above the brows by 10 mm, below the top of the mesh by 25 mm, and within +-30% of
    the outer eye corners' distance (landmarks eye_left_0, eye_right_0) of the midline x = 0.
    ``vertices`` #V by 3 mm (+Y up), ``triangles`` #F by 3; the landmarks (83 of each): their
    vertex ids, names and regions (landmarks83.json; the brows are the ``brow*`` regions)."""
    v = np.asarray(vertices, np.float64)
    lmv = np.asarray(list(landmark_vertices), np.int64)
    names = list(landmark_names)
    brows = [lmv[i] for i, r in enumerate(landmark_regions) if r.startswith("brow")]
    brow_top = float(v[np.asarray(brows, np.int64), 1].max())
    iod = abs(float(v[lmv[names.index("eye_left_0")], 0] - v[lmv[names.index("eye_right_0")], 0]))
    centroid = v[np.asarray(triangles)].mean(axis=1)
    sel = ((centroid[:, 1] > brow_top + 10.0) & (centroid[:, 1] < v[:, 1].max() - 25.0)
           & (np.abs(centroid[:, 0]) < 0.3 * iod))
    if sel.sum() < 10:
        raise ValueError("forehead patch is empty: check the template and landmarks")
    return np.flatnonzero(sel)


@dataclass
class ToneReport:
    target_lab: list
    before_lab: list
    after_lab: list
    delta_e_before: float
    delta_e_after: float
    fit_rms: float = 0.0

    def as_dict(self) -> dict:
        r = lambda x: [round(float(c), 3) for c in x]  # noqa: E731
        return {"method": "CIELAB forehead match (per-axis scale, tone_map), "
                          "fitted affine sRGB map",
                "target_lab": r(self.target_lab), "forehead_lab_before": r(self.before_lab),
                "forehead_lab_after": r(self.after_lab),
                "delta_e2000_before": round(self.delta_e_before, 3),
                "delta_e2000_after": round(self.delta_e_after, 3),
                "fit_rms": round(self.fit_rms, 5)}


def forehead_median(img: np.ndarray, forehead: np.ndarray) -> np.ndarray:
    """Per-channel median sRGB (3,) of the texels in the forehead mask (H by W bool)."""
    px = np.asarray(img)[np.asarray(forehead, bool)][:, :3]
    if len(px) == 0:
        raise ValueError("the forehead mask selects no texels")
    return np.median(px, axis=0)


def _lab_transfer(rgb: np.ndarray, gain: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """The exact transfer of sRGB colours (#N by 3): CIELAB times ``gain`` (3,) plus ``shift``
    (3,), L* clipped to 0..100."""
    lab = srgb_to_lab(rgb) * gain + shift
    lab[:, 0] = np.clip(lab[:, 0], 0.0, 100.0)
    return lab_to_srgb(lab)


#: Below this |a*| or |b*| of the forehead the chroma axis is shifted instead of scaled.
MIN_CHROMA_AXIS = 2.0
#: The range of a chroma axis's scale (the rest of the way is a shift): lips and cheeks do not
#: turn garish when a pale forehead goes to a saturated swatch.
CHROMA_GAIN = (0.6, 1.5)


def tone_map(forehead_lab, target_lab) -> tuple[np.ndarray, np.ndarray]:
    """(gain, shift), each (3,): the CIELAB map taking the forehead colour to the target, lab' =
    gain * lab + shift. Every axis is scaled by target / forehead (so neutral greys, hair and
    shadows stay neutral and the detail keeps its relative contrast), except a chroma axis
    whose forehead value is below MIN_CHROMA_AXIS, which is shifted; a chroma scale is kept
    within CHROMA_GAIN and the remainder shifted, so the forehead still maps onto the target."""
    f, t = np.asarray(forehead_lab, np.float64), np.asarray(target_lab, np.float64)
    gain, shift = np.ones(3), np.zeros(3)
    gain[0] = t[0] / max(f[0], 1e-6)
    for k in (1, 2):
        if abs(f[k]) >= MIN_CHROMA_AXIS and np.sign(f[k]) == np.sign(t[k]):
            gain[k] = float(np.clip(t[k] / f[k], *CHROMA_GAIN))
        shift[k] = t[k] - gain[k] * f[k]
    return gain, shift


#: Texels sampled to fit the affine colour map (a regular stride over the valid texels).
FIT_SAMPLES = 8192


def transfer_tone(img: np.ndarray, forehead: np.ndarray, valid: np.ndarray,
                  target_rgb, fs=None, valid_index: np.ndarray | None = None,
                  ) -> tuple[np.ndarray, ToneReport]:
    """The texture (H by W by 3 sRGB 0..1) moved onto the skin tone ``target_rgb`` (3, sRGB):
    within ``valid`` (H by W bool) each CIELAB axis is scaled by target / forehead
    (:func:`tone_map`), the forehead values being the medians over ``forehead`` (H by W bool, or
    its flat texel indices).

    The CIELAB transfer is exact on :data:`FIT_SAMPLES` texels spread over the texture; the
    whole texture gets the affine sRGB map (3 by 3 plus offset) that fits it best in least
    squares, its offset corrected so that the forehead's median lands on the target exactly
    (before clipping). Over a texture's narrow gamut of skin, lip and eye colours the map is nearly
    affine (``fit_rms`` in the report), and the native ``apply_affine_color`` (``fs``: the
    native module; numpy without it) maps a 1024² texture in ~4 ms (the numpy path ~0.8 s). Texels
    outside ``valid`` are left as they are. ``valid_index``: ``np.flatnonzero(valid)`` when the
    caller keeps it (a texture layout's, :attr:`.texture.Layout.valid_index`). The forehead is
    gathered once; its colours after the map are read back through the same indices.
    Returns (float32 image, report)."""
    img = np.asarray(img, np.float32)
    target = np.asarray(target_rgb, np.float64).reshape(3)
    if not np.isfinite(target).all() or (target < 0).any() or (target > 1).any():
        raise ValueError(f"skin tone colour must be sRGB in 0..1, got {target.tolist()}")
    t_lab = srgb_to_lab(target)
    forehead = np.asarray(forehead)
    f_idx = np.flatnonzero(forehead) if forehead.dtype == bool else forehead.ravel()
    if len(f_idx) == 0:
        raise ValueError("the forehead mask selects no texels")
    valid = np.asarray(valid, bool)
    idx = np.flatnonzero(valid) if valid_index is None else valid_index
    if len(idx) == 0:
        raise ValueError("the valid mask selects no texels")
    flat = img.reshape(-1, img.shape[2])
    f32 = flat[f_idx, :3]
    f_lab = srgb_to_lab(np.median(f32, axis=0))
    fpx = f32.astype(np.float64)
    gain, shift = tone_map(f_lab, t_lab)
    sample = flat[idx[::max(1, len(idx) // FIT_SAMPLES)], :3].astype(np.float64)
    x = np.column_stack([sample, np.ones(len(sample))])
    y = _lab_transfer(sample, gain, shift)
    m, *_ = np.linalg.lstsq(x, y, rcond=None)
    fit_rms = float(np.sqrt(np.mean((x @ m - y) ** 2)))
    # The fit's residual on the forehead, removed by the offset (a per-channel median moves with
    # an offset): the forehead's median is then the swatch itself, clipping aside.
    m[3] += target - np.median(fpx @ m[:3] + m[3], axis=0)
    if fs is not None:
        out = np.asarray(fs.apply_affine_color(np.ascontiguousarray(img), valid, m))
    else:
        out = img.copy()
        px = img[valid][:, :3]
        out[valid, :3] = np.clip(px @ m[:3].astype(np.float32) + m[3].astype(np.float32), 0, 1)
    after = np.median(out.reshape(-1, out.shape[2])[f_idx, :3], axis=0)
    a_lab = srgb_to_lab(after)
    rep = ToneReport(t_lab.tolist(), f_lab.tolist(), a_lab.tolist(),
                     float(delta_e2000(f_lab, t_lab)), float(delta_e2000(a_lab, t_lab)), fit_rms)
    return out, rep
