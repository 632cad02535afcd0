// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>

#include "facesketch/prior/gaussian_mixture.h"
#include "facesketch/types.h"

namespace facesketch {

/// The skin-tone likelihood table ψ_Texture of paper section 4: row i is the likelihood of
/// training texture i (its forehead colour tones.row(i)) under each of the #K skin-tone bases,
/// normalised over the bases: ψ(i, k) = π_k N(t_i | μ_k, Σ_k) / Σ_j π_j N(t_i | μ_j, Σ_j).
/// tones: #N by D. Returns #N by #K, every row a probability distribution.
/// P(T | I) of Eq. 6 for a chosen base k is ψ(I, k).
MatrixXdR skin_tone_likelihood(const GaussianMixture& mixture,
                               const Eigen::Ref<const MatrixXdR>& tones);

}  // namespace facesketch
