// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>

#include "facesketch/types.h"

namespace facesketch {

/// The paper's comparison [17] (section 8, Fig. 8B): a face surface deformed by radial basis
/// functions with the 3D landmarks as control points. The displacement field
/// d(p) = Σ_i w_i φ(‖p − c_i‖) + A p + b with the biharmonic kernel φ(r) = r interpolates
/// targets − controls exactly (up to `regularization` on the kernel diagonal).
/// vertices: #V by 3 surface to deform; controls, targets: #C by 3 (C ≥ 4, not coplanar).
/// Returns #V by 3. Throws std::invalid_argument on bad sizes or a singular configuration.
MatrixXdR rbf_deformation(const Eigen::Ref<const MatrixXdR>& vertices,
                          const Eigen::Ref<const MatrixXdR>& controls,
                          const Eigen::Ref<const MatrixXdR>& targets, double regularization = 1e-6);

}  // namespace facesketch
