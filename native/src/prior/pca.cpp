// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/prior/pca.h"

#include <Eigen/Eigenvalues>
#include <stdexcept>
#include <string>

namespace facesketch {

double Pca::explained_variance() const {
  if (total_variance <= 0.0) return 1.0;
  return variances.sum() / total_variance;
}

Eigen::VectorXd Pca::project(const Eigen::Ref<const Eigen::VectorXd>& x) const {
  if (x.size() != mean.size())
    throw std::invalid_argument("Pca::project: sample has dimension " + std::to_string(x.size()) +
                                ", expected " + std::to_string(mean.size()));
  return components * (x - mean);
}

Eigen::VectorXd Pca::reconstruct(const Eigen::Ref<const Eigen::VectorXd>& coefficients) const {
  if (coefficients.size() > components.rows())
    throw std::invalid_argument("Pca::reconstruct: " + std::to_string(coefficients.size()) +
                                " coefficients for " + std::to_string(components.rows()) +
                                " components");
  const auto k = coefficients.size();
  return mean + components.topRows(k).transpose() * coefficients;
}

Pca pca(const Eigen::Ref<const MatrixXdR>& samples, const PcaOptions& options) {
  const Eigen::Index n = samples.rows();
  if (n < 2) throw std::invalid_argument("pca: need at least 2 samples, got " + std::to_string(n));
  if (!samples.allFinite()) throw std::invalid_argument("pca: samples contain NaN or inf");
  if (!(options.min_explained_variance > 0.0 && options.min_explained_variance <= 1.0))
    throw std::invalid_argument("pca: min_explained_variance must be in (0, 1], got " +
                                std::to_string(options.min_explained_variance));
  Pca out;
  out.mean = samples.colwise().mean().transpose();
  const MatrixXdR centred = samples.rowwise() - out.mean.transpose();
  const Eigen::MatrixXd gram = centred * centred.transpose() / static_cast<double>(n - 1);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(gram);
  if (eig.info() != Eigen::Success) throw std::invalid_argument("pca: eigen-decomposition failed");
  // Eigenvalues ascending: walk from the largest.
  const Eigen::VectorXd lambda = eig.eigenvalues().reverse().cwiseMax(0.0);
  out.total_variance = lambda.sum();
  const double tiny = 1e-12 * std::max(1.0, lambda.size() ? lambda(0) : 0.0);
  int max_k = static_cast<int>(n - 1);
  if (options.max_components >= 0) max_k = std::min(max_k, options.max_components);
  int k = 0;
  double cum = 0.0;
  while (k < max_k && lambda(k) > tiny) {
    cum += lambda(k);
    ++k;
    if (cum >= options.min_explained_variance * out.total_variance) break;
  }
  out.components.resize(k, samples.cols());
  out.variances.resize(k);
  for (int i = 0; i < k; ++i) {
    const Eigen::VectorXd u = eig.eigenvectors().col(n - 1 - i);
    Eigen::VectorXd c = centred.transpose() * u;
    c.normalize();
    out.components.row(i) = c.transpose();
    out.variances(i) = lambda(i);
  }
  return out;
}

}  // namespace facesketch
