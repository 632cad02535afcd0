// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include "facesketch/prior/deformation_pca.h"

namespace facesketch {

/// The eigen-surfaces of paper section 6.1: EigenSurface_i = μ_DG + α_DG(i), with log R and S
/// processed separately. Row 0 is the mean itself (the "average surface" of the paper's Fig. 3);
/// row i ≥ 1 adds `scale` standard deviations of the i-th retained eigenvector (unit-length
/// eigenvectors carry no size, so they are scaled by √λ_i). When one of the two PCAs retains
/// fewer components, its extra rows repeat the mean.
struct EigenSurfaces {
  MatrixXdR log_rotation;  ///< #K+1 by 3·#F
  MatrixXdR stretch;       ///< #K+1 by 6·#F
  int count() const { return static_cast<int>(log_rotation.rows()); }
};

/// Eigen-surfaces of one group; max_count caps #K (-1: all retained); scale > 0.
/// Throws std::invalid_argument for a non-positive scale.
EigenSurfaces eigen_surfaces(const DeformationPca& pca, int max_count = -1, double scale = 1.0);

}  // namespace facesketch
