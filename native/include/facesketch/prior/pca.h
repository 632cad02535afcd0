// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>

#include "facesketch/types.h"

namespace facesketch {

/// A principal component analysis of #N samples of dimension D (paper section 4: the eigen-vectors
/// α_LM of the 3D landmarks and α_DG of the deformation gradients).
struct Pca {
  Eigen::VectorXd mean;         ///< D
  MatrixXdR components;         ///< #K by D, orthonormal rows, by decreasing variance
  Eigen::VectorXd variances;    ///< #K eigenvalues (sample variances along each component)
  double total_variance = 0.0;  ///< sum of all eigenvalues (the trace of the covariance)

  int dimension() const { return static_cast<int>(mean.size()); }
  int num_components() const { return static_cast<int>(components.rows()); }
  /// Fraction of the total variance the retained components explain (0..1).
  double explained_variance() const;
  /// Coefficients of one sample x (D): components · (x − mean).
  Eigen::VectorXd project(const Eigen::Ref<const Eigen::VectorXd>& x) const;
  /// The sample mean + componentsᵀ · coefficients (#K coefficients, fewer allowed).
  Eigen::VectorXd reconstruct(const Eigen::Ref<const Eigen::VectorXd>& coefficients) const;
};

/// How many components `pca` keeps.
struct PcaOptions {
  double min_explained_variance = 0.95;  ///< smallest K whose cumulative ratio reaches this
  int max_components = -1;               ///< cap on K (-1: none; at most #N − 1 anyway)
};

/// PCA of the rows of `samples` (#N by D, #N ≥ 2) through the #N by #N Gram matrix, which is
/// exact and cheap when D ≫ #N (deformation gradients: D = 9·#F).
/// Throws std::invalid_argument for fewer than 2 samples, non-finite values or a bad option.
Pca pca(const Eigen::Ref<const MatrixXdR>& samples, const PcaOptions& options = {});

}  // namespace facesketch
