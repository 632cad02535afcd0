// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <vector>

#include "facesketch/prior/pca.h"
#include "facesketch/types.h"

namespace facesketch {

/// The linear baseline (what eos-style landmark fitting does): coefficients b of the vertex PCA
/// (dimension 3·#V) minimising ‖(μ + Φb)_L − S‖² + σ²·bᵀΛ⁻¹b — the MAP fit of a Gaussian shape
/// model to the landmark vertices L with isotropic landmark noise σ² (mm²).
/// Returns the #V by 3 surface μ + Φb. Throws std::invalid_argument on bad sizes or σ² ≤ 0.
MatrixXdR linear_landmark_fit(const Pca& vertex_pca, const std::vector<int>& landmark_vertices,
                              const Eigen::Ref<const MatrixXdR>& targets,
                              double noise_variance = 1.0);

}  // namespace facesketch
