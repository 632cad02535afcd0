// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>

namespace facesketch {

/// A = R · S with R a rotation and S symmetric (paper section 4, A = exp(log R) · S, after
/// Sumner et al. 2005).
struct PolarDecomposition {
  Eigen::Matrix3d rotation;  ///< R: orthonormal, det +1
  Eigen::Matrix3d stretch;   ///< S: symmetric; positive definite when det A > 0
};

/// Polar decomposition of a 3 by 3 matrix through its SVD A = U Σ Vᵀ: R = U Vᵀ, S = V Σ Vᵀ.
/// When det A < 0 the smallest singular direction is flipped so R stays a proper rotation
/// (S then has one negative eigenvalue). Throws std::invalid_argument for non-finite input.
PolarDecomposition polar_decomposition(const Eigen::Matrix3d& a);

/// log of a rotation as its axis-angle vector ω (|ω| = angle in [0, π]); exp(ω̂) = R.
Eigen::Vector3d rotation_log(const Eigen::Matrix3d& rotation);

/// exp of an axis-angle vector (Rodrigues' formula): the inverse of rotation_log.
Eigen::Matrix3d rotation_exp(const Eigen::Vector3d& omega);

/// The 6 independent entries of a symmetric matrix: (s00, s01, s02, s11, s12, s22).
Eigen::Matrix<double, 6, 1> symmetric_to_vector(const Eigen::Matrix3d& s);
/// Inverse of symmetric_to_vector.
Eigen::Matrix3d vector_to_symmetric(const Eigen::Ref<const Eigen::Matrix<double, 6, 1>>& v);

}  // namespace facesketch
