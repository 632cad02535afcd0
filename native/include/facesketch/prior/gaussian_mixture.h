// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "facesketch/types.h"

namespace facesketch {

/// A Gaussian mixture with full covariances (paper section 4: the 10 skin-tone groups).
struct GaussianMixture {
  Eigen::VectorXd weights;  ///< #K mixing weights, sum 1
  MatrixXdR means;          ///< #K by D
  MatrixXdR covariances;    ///< #K by D·D, row k = Σ_k row-major

  int num_components() const { return static_cast<int>(weights.size()); }
  int dimension() const { return static_cast<int>(means.cols()); }
  /// log(π_k N(x | μ_k, Σ_k)) for every sample and component: #N by #K.
  MatrixXdR log_joint(const Eigen::Ref<const MatrixXdR>& samples) const;
  /// Mean log-likelihood of the samples (#N by D) under the mixture.
  double mean_log_likelihood(const Eigen::Ref<const MatrixXdR>& samples) const;
  /// Posterior responsibilities p(k | x) for every sample: #N by #K, rows sum to 1.
  MatrixXdR posterior(const Eigen::Ref<const MatrixXdR>& samples) const;
};

struct GaussianMixtureOptions {
  int num_components = 10;
  int max_iterations = 300;
  double tolerance = 1e-8;       ///< stop when the mean log-likelihood gains less than this
  double regularization = 1e-6;  ///< λ: M-step Σ_k = (S_k + λI)/N_k (MAP, keeps Σ_k SPD)
  std::uint64_t seed = 1;        ///< k-means++ initialisation seed (deterministic)
  /// Components are sorted by descending sort_key · mean (empty: by the first coordinate).
  Eigen::VectorXd sort_key;
};

struct GaussianMixtureFit {
  GaussianMixture mixture;
  /// Penalised mean log-likelihood (1/N)[Σ_i log p(x_i) − ½λ Σ_k tr Σ_k⁻¹] of the start and
  /// after every EM iteration: never decreases.
  std::vector<double> log_likelihood;
  int iterations = 0;
  bool converged = false;
};

/// Fit a GMM to #N by D samples by expectation–maximisation from a k-means++ start. EM never
/// decreases the (regularised) likelihood; the history is returned so callers can check it.
/// Components are ordered by descending options.sort_key · mean (for skin tones with a luminance
/// key: light to dark). Throws std::invalid_argument if #N < #K or values are not finite.
GaussianMixtureFit fit_gaussian_mixture(const Eigen::Ref<const MatrixXdR>& samples,
                                        const GaussianMixtureOptions& options = {});

}  // namespace facesketch
