"""The realism <-> cartoon slider (issue 17): Eq. 5's blend as shape keys. bpy-free.

x(s) is the cartoon blend solve at weight s (paper Eq. 5, ``cartoon.blend_surface``; several
CS-faces keep their proportions, s scaling their weights w_k to s w_k / W), #V by 3 mm. Shape
keys add offsets linearly, and x(s) is not linear in s (the human coefficients c of Eq. 5 are
re-solved at every weight), so one key x(1) - x(0) alone misses the in-between shapes. The keys:

* the basis: x(0), the human solve;
* ``Cartoon``: x(1) - x(0); its value s in [0, 1] is the blend weight (an animator keyframes it);
* correctives at in-between weights 0 < t_1 < ... < t_m < 1: key j holds
  C_j = x(t_j) - x(0) - t_j (x(1) - x(0)), its value the hat function of s that is 1 at t_j and
  0 at t_{j-1} and t_{j+1} (t_0 = 0, t_{m+1} = 1), set by a driver from the Cartoon key's value.

Together x^(s) = x(0) + s (x(1) - x(0)) + sum_j hat_j(s) C_j is the piecewise linear
interpolation of x through the nodes 0, t_1, ..., t_m, 1. Its error against a true solve, with
the default in-betweens (``DEFAULT_INBETWEENS``), is measured by ``interpolation_error`` and
reported in docs/addon.md; ``addon/tests/test_cartoon_keys.py`` asserts it stays within
``TOLERANCE_MM`` at 0.25, 0.5, 0.75 and over a sweep of 101 weights.

The texture follows the same value: the cartoon texture (section 7.2) is the CS texture plus
(1 - s) times the transferred human detail, linear in s in RGB (``texture_end_points``: a mix of
the two end textures with factor s reproduces it); in HSV only S and V are linear in s, and
``texture_mix_error`` measures what the mix misses.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: The shape key whose value is the blend weight.
KEY_NAME = "Cartoon"
#: The in-between weights of the corrective keys: Eq. 5's path bends most near weight 1, so they
#: are denser there (chosen from the measured error, docs/addon.md; deliberately not at the
#: checked weights 0.25, 0.5, 0.75).
DEFAULT_INBETWEENS = (0.2, 0.4, 0.6, 0.72, 0.84, 0.94)
#: Largest distance (mm) of the slider's shape from a true solve that the default keys allow.
TOLERANCE_MM = 0.3


def corrective_name(index: int, t: float) -> str:
    """The name of corrective key ``index`` (1, 2, ... by increasing weight) at in-between
    weight t, e.g. ``Cartoon 2 at 0.400``: unique by its index however close two weights are
    (Blender would rename a duplicate and break the driver that names it)."""
    return f"{KEY_NAME} {index} at {t:.3f}"


def hat(s, lo: float, t: float, hi: float):
    """The hat function: 0 for s <= lo and s >= hi, 1 at s = t, linear in between."""
    s = np.asarray(s, np.float64)
    return np.maximum(0.0, np.minimum((s - lo) / (t - lo), (hi - s) / (hi - t)))


def hat_expression(var: str, lo: float, t: float, hi: float) -> str:
    """``hat`` as a driver expression over the variable ``var`` (Blender's simple expressions:
    arithmetic, min and max, no Python needed)."""
    return (f"max(0.0, min(({var} - {lo!r}) / {t - lo!r}, ({hi!r} - {var}) / {hi - t!r}))")


@dataclass
class Corrective:
    name: str
    weight: float          # t_j: the in-between weight where this key is fully on
    lo: float              # t_{j-1}
    hi: float              # t_{j+1}
    offset: np.ndarray     # #V by 3 mm: C_j


@dataclass
class CartoonKeys:
    """The shape-key set of one blend (module docstring)."""

    basis: np.ndarray                  # #V by 3 mm: x(0)
    cartoon: np.ndarray                # #V by 3 mm: x(1) - x(0), the Cartoon key's offset
    correctives: list = field(default_factory=list)  # Corrective, by increasing weight

    def key_values(self, s: float) -> dict:
        """Every key's value at slider value s: {name: value}."""
        out = {KEY_NAME: float(s)}
        for c in self.correctives:
            out[c.name] = float(hat(s, c.lo, c.weight, c.hi))
        return out

    def evaluate(self, s: float) -> np.ndarray:
        """The shape at slider value s in [0, 1] (#V by 3 mm), as Blender mixes the keys."""
        if not 0.0 <= float(s) <= 1.0:
            raise ValueError(f"cartoon slider value must be in [0, 1], got {s!r}")
        v = self.basis + float(s) * self.cartoon
        for c in self.correctives:
            h = float(hat(s, c.lo, c.weight, c.hi))
            if h:
                v = v + h * c.offset
        return v


def check_inbetweens(inbetweens) -> tuple:
    t = tuple(float(x) for x in inbetweens)
    if any(not 0.0 < x < 1.0 for x in t) or any(b <= a for a, b in zip(t, t[1:])):
        raise ValueError(f"in-between weights must increase strictly inside (0, 1), got {t}")
    return t


def build_keys(solve, inbetweens=DEFAULT_INBETWEENS, tolerance_mm: float | None = None,
               probes: int = 4, max_inbetweens: int = 16) -> CartoonKeys:
    """The keys from ``solve(s)`` (the blend at weight s, #V by 3 mm), solved at 0, 1 and the
    in-betweens. With ``tolerance_mm``, refined: every interval between key weights is probed
    at ``probes`` inner weights (fractions 1/(probes+1) .. probes/(probes+1)) and a key is added
    at the worst probe while it misses the true solve by more than the tolerance (at most
    ``max_inbetweens`` in-betweens in all). The probes are checks, not a guarantee between them."""
    nodes = [0.0, *check_inbetweens(inbetweens), 1.0]
    xs = {t: np.asarray(solve(t), np.float64) for t in nodes}
    if tolerance_mm is not None:
        while len(nodes) - 2 < max_inbetweens:
            worst, where = 0.0, None
            for lo, hi in zip(nodes, nodes[1:]):
                for k in range(1, probes + 1):
                    t = lo + (hi - lo) * k / (probes + 1)
                    f = (t - lo) / (hi - lo)
                    x = np.asarray(solve(t), np.float64)
                    e = float(np.linalg.norm((1 - f) * xs[lo] + f * xs[hi] - x, axis=1).max())
                    if e > worst:
                        worst, where, xw = e, t, x
            if worst <= tolerance_mm or where is None:
                break
            xs[where] = xw
            nodes = sorted(nodes + [where])
    x0, x1 = xs[0.0], xs[1.0]
    d = x1 - x0
    cors = []
    for j in range(1, len(nodes) - 1):
        t = nodes[j]
        cors.append(Corrective(corrective_name(j, t), t, nodes[j - 1], nodes[j + 1],
                               xs[t] - x0 - t * d))
    return CartoonKeys(x0, d, cors)


#: The head's keys (``head_keys``) are refined to this (mm): the head's linear extension carries
#: the face keys' in-between error (up to 0.3 mm) out to the skull with some gain (up to
#: 0.38 mm on the bundled CS-faces with the face's nodes alone), and the cavity, eye and teeth
#: clamps of ``HeadModel.solve`` are not linear; the probes are checks, so a margin is kept.
HEAD_TOLERANCE_MM = 0.25


def head_keys(face_keys: CartoonKeys, face_solve, head_solve,
              tolerance_mm: float = HEAD_TOLERANCE_MM, probes: int = 4,
              max_inbetweens: int = 16) -> CartoonKeys:
    """The slider's keys for a head made from the face (``head_solve``: face #F by 3 mm ->
    head #H by 3 mm, e.g. ``HeadModel.solve(...).all_vertices``): the basis is the head of
    x(0), ``Cartoon`` the head of x(1) minus it, correctives at the face keys' in-betweens and
    more where the head's piecewise linear interpolation misses ``head_solve(face_solve(s))``
    by more than ``tolerance_mm`` at a probe (``build_keys``). The head solve is affine in the
    face up to its clamps, but the face keys' in-between error is amplified by the extension,
    so the head's keys are the true head at their nodes, not the head's map of the face keys.
    The face solves at the face keys' nodes are taken from ``face_keys`` (not solved again)."""
    cache = {0.0: face_keys.basis, 1.0: face_keys.basis + face_keys.cartoon}
    for c in face_keys.correctives:
        cache[round(c.weight, 12)] = face_keys.basis + c.weight * face_keys.cartoon + c.offset
    heads = {}

    def solve(s):
        s = round(float(s), 12)
        if s not in heads:
            x = cache.get(s)
            heads[s] = np.asarray(head_solve(face_solve(s) if x is None else x), np.float64)
        return heads[s]

    return build_keys(solve, [c.weight for c in face_keys.correctives], tolerance_mm, probes,
                      max_inbetweens)


def interpolation_error(keys: CartoonKeys, solve, weights) -> dict:
    """Largest vertex distance (mm) of the keys' shape from a true solve: {weight: mm}."""
    return {float(s): float(np.linalg.norm(keys.evaluate(s) - np.asarray(solve(s)), axis=1).max())
            for s in weights}


def blend_solver(rec, faces, landmarks3d, settings):
    """``solve(s)`` for a blend of checked (CsFace, weight) pairs: the CS-faces keep their
    proportions, their weights scaled to sum to s (one CS-face: its weight is s)."""
    from . import cartoon

    faces = cartoon.check_blend_weights(faces)
    total = sum(w for _cs, w in faces)
    props = [w / total if total > 0.0 else 1.0 / len(faces) for _cs, w in faces]

    def solve(s):
        pairs = [(cs, float(s) * p) for (cs, _w), p in zip(faces, props)]
        return cartoon.blend_surface(rec, pairs, landmarks3d, "blend", settings)[0]
    return solve


def texture_end_points(synth, human, textures, color: str) -> tuple[np.ndarray, np.ndarray]:
    """The cartoon textures at slider 0 and 1 (size by size by 3): a mix with factor s is the
    texture at s (exactly in RGB up to clipping, approximately in HSV). ``textures``: (CS
    texture, weight) pairs; the proportions are kept, as in ``blend_solver``."""
    return (_texture_at(synth, human, textures, color, 0.0),
            _texture_at(synth, human, textures, color, 1.0))


def _texture_at(synth, human, textures, color, s):
    total = sum(float(w) for _t, w in textures)
    pairs = [(t, s * (float(w) / total if total > 0.0 else 1.0 / len(textures)))
             for t, w in textures]
    return synth.cartoon_texture_multi(human, pairs, color)


def texture_mix_error(synth, human, textures, color: str, weights) -> dict:
    """How far the end-point mix (factor s) is from the true texture at each weight, over the
    layout's texels (0..1 units): {weight: {"max": ..., "mean": ...}}."""
    t0, t1 = texture_end_points(synth, human, textures, color)
    inside = synth.layout.valid
    out = {}
    for s in weights:
        d = np.abs(((1.0 - s) * t0 + s * t1) - _texture_at(synth, human, textures, color, s))[inside]
        out[float(s)] = {"max": float(d.max()), "mean": float(d.mean())}
    return out
