// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <vector>

#include "facesketch/io/image.h"

namespace facesketch {

/// Poisson image editing (Pérez, Gangnet & Blake 2003) in UV space: transfer the gradients of
/// `guidance` onto `base` inside a region, so a regional texture is blended into a base texture
/// without a seam (Sucontphunt & Neumann, section 7).
///
/// `base` and `guidance` are images of the same width, height and channels (float pixels,
/// row-major from the top-left, channel-interleaved). `mask` and `valid` hold width·height bytes,
/// row-major like the pixels, non-zero meaning true; an empty `valid` means every texel is valid.
/// `valid` marks the texels that belong to the UV layout (false for the background and gutters).
///
/// Per channel the unknowns are f_p for the texels p of Ω = mask ∧ valid, and the solution
/// minimises (Pérez et al., eq. 7, each unordered pair once)
///
///     Σ_{p,q 4-neighbours, p ∈ Ω or q ∈ Ω, p and q valid} ((f_p − f_q) − (g_p − g_q))²
///
/// with g = guidance and f_q = base_q for q ∉ Ω (Dirichlet boundary from the base), that is
/// Σ_{q ∈ N(p)} (f_p − f_q) = Σ_{q ∈ N(p)} (g_p − g_q) for every p ∈ Ω, N(p) being the valid
/// 4-neighbours. Invalid neighbours (and the image border) are left out (Neumann), so nothing
/// bleeds in from the background or across UV-chart borders; invalid texels are never read.
/// A connected component of Ω without a Dirichlet neighbour would be singular: for its texels
/// only, a weight 1e-8 · (f_p − g_p)² is added, whose minimiser there is exactly f = g (the
/// guidance is copied; its free constant is pinned to the guidance's). Texels outside Ω are
/// copied from `base` unchanged. An empty Ω returns `base`.
///
/// The sparse system covers Ω only (indexed within Ω's bounding box); it is factored once
/// (sparse LDLᵀ with an AMD ordering: exactly Eigen's SimplicialLDLT<…, Lower>, bit for bit) and
/// solved for all channels together. Where the base equals the guidance on every Dirichlet
/// neighbour (the region's texture is the base's own, as when one subject wins neighbouring
/// regions), f = g is the exact solution and is returned without building the system. The
/// solver's scratch memory is kept per thread between calls (up to 65,536 unknowns), so the
/// regions of one texture do not fault in fresh pages each. Deterministic.
///
/// Throws std::invalid_argument on mismatched sizes or channels, or non-finite values in the
/// texels the system reads; facesketch::Error if the factorisation or solve fails.
Image poisson_blend(const Image& base, const Image& guidance,
                    const std::vector<unsigned char>& mask,
                    const std::vector<unsigned char>& valid = {});

/// poisson_blend on caller-owned pixels, without copying them (what the Python binding uses):
/// `base`, `guidance` and `out` hold width·height·channels floats laid out like Image::pixels,
/// `mask` width·height bytes, `valid` width·height bytes or nullptr (every texel valid). Every
/// value of `out` is written: Ω's from the solve, the rest copied from `base`. `out` may be
/// `base` itself (in place); it must not overlap `guidance`. On an exception `out` holds
/// unspecified values. The result is bit-identical to poisson_blend's.
void poisson_blend_into(const float* base, const float* guidance, int width, int height,
                        int channels, const unsigned char* mask, const unsigned char* valid,
                        float* out);

/// Square (Chebyshev) dilation of a width·height mask (row-major, non-zero = true) by `radius`
/// texels: a texel is set if any texel within `radius` in x and in y is set. Returns width·height
/// bytes of 0 or 1; radius 0 only normalises the values. Throws std::invalid_argument on a
/// negative radius, negative dimensions or a mask of the wrong size.
std::vector<unsigned char> dilate_mask(const std::vector<unsigned char>& mask, int width,
                                       int height, int radius);

}  // namespace facesketch
