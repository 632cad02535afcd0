// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>

#include "facesketch/types.h"

namespace facesketch {

/// A 2D similarity y = s·R(θ)·x + t, stored as a = s·cos θ, b = s·sin θ and t.
struct Similarity2d {
  double a = 1.0;
  double b = 0.0;
  Eigen::Vector2d t{0.0, 0.0};

  double scale() const;
  double rotation() const;  ///< θ, radians
  /// Apply to the rows of a #L by 2 matrix.
  MatrixXdR apply(const Eigen::Ref<const MatrixXdR>& points) const;
  Similarity2d inverse() const;
};

/// The similarity that maps `from` onto `to` (both #L by 2) in the weighted least-squares sense,
/// min Σ w_i ‖s·R·from_i + t − to_i‖² (closed form; `weights` empty = all 1). Throws
/// std::invalid_argument for mismatched shapes, negative weights or fewer than 2 weighted points.
Similarity2d fit_similarity_2d(const Eigen::Ref<const MatrixXdR>& from,
                               const Eigen::Ref<const MatrixXdR>& to,
                               const Eigen::VectorXd& weights = Eigen::VectorXd());

/// Generalised Procrustes analysis of #N shapes of #L 2D points.
struct ProcrustesResult {
  MatrixXdR mean;     ///< #L by 2: centred, unit Frobenius norm
  MatrixXdR aligned;  ///< #N by 2·#L: each shape similarity-aligned to the mean (x0 y0 x1 ...)
  int iterations = 0;
};

/// Align `shapes` (#N by 2·#L, rows x0 y0 x1 y1 ...) to their common mean by similarities,
/// iterating (align all to the mean, re-estimate and re-normalise the mean) until the mean moves
/// by less than `tolerance`. The mean's orientation is fixed to the first shape's. With
/// `tangent_space` each aligned shape y is finally scaled to y / (y · mean), its projection into
/// the tangent space at the mean (Cootes et al.), which keeps the PCA linear. Throws
/// std::invalid_argument for fewer than 2 shapes or an odd column count.
ProcrustesResult generalized_procrustes(const Eigen::Ref<const MatrixXdR>& shapes,
                                        int max_iterations = 20, double tolerance = 1e-9,
                                        bool tangent_space = true);

}  // namespace facesketch
