// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>

#include "facesketch/types.h"

namespace facesketch {

/// Per-triangle deformation gradients from `rest` to `deformed` (Sumner & Popović 2004, the
/// encoding of every face in the paper's section 4): each triangle gets a fourth vertex
/// v4 = v1 + (v2−v1)×(v3−v1)/√|(v2−v1)×(v3−v1)| and A = [ṽ2−ṽ1, ṽ3−ṽ1, ṽ4−ṽ1]·[v2−v1, v3−v1,
/// v4−v1]⁻¹. rest, deformed: #V by 3; triangles: #F by 3. Returns #F by 9, row j = A_j in row-major
/// order. Throws std::invalid_argument on mismatched sizes, bad indices or degenerate rest
/// triangles.
MatrixXdR deformation_gradients(const Eigen::Ref<const MatrixXdR>& rest,
                                const Eigen::Ref<const MatrixXdR>& deformed,
                                const Eigen::Ref<const MatrixXiR>& triangles);

/// The rotation-invariant encoding of deformation gradients used for interpolation (paper
/// section 4, after Sumner et al. 2005): A = exp(log R) · S by polar decomposition.
struct DeformationFeatures {
  MatrixXdR log_rotation;  ///< #F by 3: axis-angle vector of R per triangle
  MatrixXdR stretch;       ///< #F by 6: (s00, s01, s02, s11, s12, s22) of S per triangle
};

/// Split #F by 9 gradients into log R and S.
DeformationFeatures deformation_features(const Eigen::Ref<const MatrixXdR>& gradients);

/// Compose #F by 9 gradients A = exp(log R) · S from features (the inverse of
/// deformation_features).
MatrixXdR compose_deformation_gradients(const Eigen::Ref<const MatrixXdR>& log_rotation,
                                        const Eigen::Ref<const MatrixXdR>& stretch);

/// Flatten features to one row vector per face: [log R (3·#F) | S (6·#F)].
Eigen::VectorXd flatten_features(const DeformationFeatures& features);

}  // namespace facesketch
