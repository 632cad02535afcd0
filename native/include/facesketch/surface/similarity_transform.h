// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>

#include "facesketch/types.h"

namespace facesketch {

/// x ↦ scale·R·x + t.
struct SimilarityTransform {
  double scale = 1.0;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  /// Apply to #N by 3 points.
  MatrixXdR apply(const Eigen::Ref<const MatrixXdR>& points) const;
};

/// Least-squares similarity (Umeyama 1991) taking `source` onto `target` (#N by 3 each, N ≥ 3);
/// with_scale = false gives the rigid fit (rotation + translation) used by the evaluation.
/// Throws std::invalid_argument on mismatched sizes, fewer than 3 points or non-finite values.
SimilarityTransform similarity_transform(const Eigen::Ref<const MatrixXdR>& source,
                                         const Eigen::Ref<const MatrixXdR>& target,
                                         bool with_scale = true);

}  // namespace facesketch
