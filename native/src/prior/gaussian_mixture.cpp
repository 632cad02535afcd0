// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/prior/gaussian_mixture.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <stdexcept>
#include <string>

namespace facesketch {
namespace {

double log_sum_exp(const Eigen::Ref<const Eigen::RowVectorXd>& v) {
  const double m = v.maxCoeff();
  if (!std::isfinite(m)) return m;
  return m + std::log((v.array() - m).exp().sum());
}

}  // namespace

MatrixXdR GaussianMixture::log_joint(const Eigen::Ref<const MatrixXdR>& x) const {
  const int k = num_components(), d = dimension();
  if (x.cols() != d)
    throw std::invalid_argument("GaussianMixture: samples have dimension " +
                                std::to_string(x.cols()) + ", expected " + std::to_string(d));
  MatrixXdR out(x.rows(), k);
  for (int c = 0; c < k; ++c) {
    const Eigen::MatrixXd sigma = Eigen::Map<const MatrixXdR>(covariances.row(c).data(), d, d);
    Eigen::LLT<Eigen::MatrixXd> llt(sigma);
    const Eigen::MatrixXd l = llt.matrixL();
    const double log_det = 2.0 * l.diagonal().array().log().sum();
    const double norm = std::log(weights(c)) - 0.5 * (d * std::log(2.0 * M_PI) + log_det);
    const Eigen::MatrixXd diff = (x.rowwise() - means.row(c)).transpose();  // d × n
    const Eigen::MatrixXd z = llt.matrixL().solve(diff);
    out.col(c) = (norm - 0.5 * z.colwise().squaredNorm().array()).transpose();
  }
  return out;
}

double GaussianMixture::mean_log_likelihood(const Eigen::Ref<const MatrixXdR>& x) const {
  const MatrixXdR lj = log_joint(x);
  double s = 0.0;
  for (Eigen::Index i = 0; i < lj.rows(); ++i) s += log_sum_exp(lj.row(i));
  return s / static_cast<double>(std::max<Eigen::Index>(1, lj.rows()));
}

MatrixXdR GaussianMixture::posterior(const Eigen::Ref<const MatrixXdR>& x) const {
  MatrixXdR lj = log_joint(x);
  for (Eigen::Index i = 0; i < lj.rows(); ++i) {
    const double lse = log_sum_exp(lj.row(i));
    lj.row(i) = (lj.row(i).array() - lse).exp();
  }
  return lj;
}

GaussianMixtureFit fit_gaussian_mixture(const Eigen::Ref<const MatrixXdR>& x,
                                        const GaussianMixtureOptions& opt) {
  const Eigen::Index n = x.rows();
  const int d = static_cast<int>(x.cols());
  const int k = opt.num_components;
  if (k < 1) throw std::invalid_argument("fit_gaussian_mixture: need at least 1 component");
  if (n < k)
    throw std::invalid_argument("fit_gaussian_mixture: " + std::to_string(n) + " samples for " +
                                std::to_string(k) + " components");
  if (d < 1 || !x.allFinite())
    throw std::invalid_argument("fit_gaussian_mixture: samples are empty or not finite");
  if (!(opt.regularization > 0.0))
    throw std::invalid_argument("fit_gaussian_mixture: regularization must be > 0");

  // k-means++ seeding, then a few Lloyd iterations for a stable start.
  std::mt19937_64 rng(opt.seed);
  MatrixXdR centres(k, d);
  centres.row(0) = x.row(std::uniform_int_distribution<Eigen::Index>(0, n - 1)(rng));
  Eigen::VectorXd dist2 = (x.rowwise() - centres.row(0)).rowwise().squaredNorm();
  for (int c = 1; c < k; ++c) {
    const double total = dist2.sum();
    Eigen::Index pick = 0;
    if (total > 0.0) {
      double r = std::uniform_real_distribution<double>(0.0, total)(rng);
      while (pick < n - 1 && r >= dist2(pick)) r -= dist2(pick++);
    } else {
      pick = std::uniform_int_distribution<Eigen::Index>(0, n - 1)(rng);
    }
    centres.row(c) = x.row(pick);
    dist2 = dist2.cwiseMin((x.rowwise() - centres.row(c)).rowwise().squaredNorm());
  }
  std::vector<int> label(n, 0);
  for (int it = 0; it < 20; ++it) {
    for (Eigen::Index i = 0; i < n; ++i)
      (centres.rowwise() - x.row(i)).rowwise().squaredNorm().minCoeff(&label[i]);
    MatrixXdR sum = MatrixXdR::Zero(k, d);
    Eigen::VectorXd cnt = Eigen::VectorXd::Zero(k);
    for (Eigen::Index i = 0; i < n; ++i) {
      sum.row(label[i]) += x.row(i);
      cnt(label[i]) += 1.0;
    }
    for (int c = 0; c < k; ++c)
      if (cnt(c) > 0) centres.row(c) = sum.row(c) / cnt(c);
  }
  const Eigen::RowVectorXd gmean = x.colwise().mean();
  const Eigen::MatrixXd gcov =
      (x.rowwise() - gmean).transpose() * (x.rowwise() - gmean) / static_cast<double>(n);
  const Eigen::MatrixXd reg = opt.regularization * Eigen::MatrixXd::Identity(d, d);

  GaussianMixtureFit fit;
  GaussianMixture& g = fit.mixture;
  g.weights = Eigen::VectorXd::Constant(k, 1.0 / k);
  g.means = centres;
  g.covariances.resize(k, d * d);
  for (int c = 0; c < k; ++c) {
    // Start from the global covariance shrunk to the cluster scale.
    const Eigen::MatrixXd s = gcov / (k * k) + reg;
    g.covariances.row(c) = Eigen::Map<const Eigen::RowVectorXd>(MatrixXdR(s).data(), d * d);
  }
  // MAP-EM with the penalty −½λ·Σ_k tr(Σ_k⁻¹) (an inverse-Wishart-style prior that keeps every
  // covariance positive definite). Its M-step is Σ_k = (S_k + λI)/N_k and EM provably never
  // decreases the penalised log-likelihood, which is what the history records (per sample).
  auto objective = [&](const GaussianMixture& m, double data_ll) {
    double pen = 0.0;
    for (int c = 0; c < k; ++c) {
      const Eigen::MatrixXd sigma = Eigen::Map<const MatrixXdR>(m.covariances.row(c).data(), d, d);
      pen += sigma.llt().solve(Eigen::MatrixXd::Identity(d, d)).trace();
    }
    return data_ll - 0.5 * opt.regularization * pen / static_cast<double>(n);
  };
  double prev = -std::numeric_limits<double>::infinity();
  for (int it = 0; it <= opt.max_iterations; ++it) {
    // E-step.
    MatrixXdR lj = g.log_joint(x);
    double ll = 0.0;
    for (Eigen::Index i = 0; i < n; ++i) {
      const double lse = log_sum_exp(lj.row(i));
      ll += lse;
      lj.row(i) = (lj.row(i).array() - lse).exp();
    }
    ll = objective(g, ll / static_cast<double>(n));
    fit.log_likelihood.push_back(ll);
    fit.iterations = it;
    if (it > 0 && ll - prev < opt.tolerance) {
      fit.converged = true;
      break;
    }
    if (it == opt.max_iterations) break;
    prev = ll;
    // M-step.
    const Eigen::VectorXd nk = lj.colwise().sum().transpose().array() + 1e-12;
    g.weights = nk / nk.sum();
    for (int c = 0; c < k; ++c) {
      const Eigen::RowVectorXd mu = (lj.col(c).transpose() * x) / nk(c);
      g.means.row(c) = mu;
      const MatrixXdR diff = x.rowwise() - mu;
      MatrixXdR s = diff.transpose() * lj.col(c).asDiagonal() * diff;
      s += reg;
      s /= nk(c);
      g.covariances.row(c) = Eigen::Map<const Eigen::RowVectorXd>(s.data(), d * d);
    }
  }
  // Order components by descending sort key.
  Eigen::VectorXd key = Eigen::VectorXd::Zero(d);
  if (opt.sort_key.size() == d) {
    key = opt.sort_key;
  } else {
    key(0) = 1.0;
  }
  const Eigen::VectorXd score = g.means * key;
  std::vector<int> order(k);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return score(a) > score(b); });
  GaussianMixture sorted;
  sorted.weights.resize(k);
  sorted.means.resize(k, d);
  sorted.covariances.resize(k, d * d);
  for (int c = 0; c < k; ++c) {
    sorted.weights(c) = g.weights(order[c]);
    sorted.means.row(c) = g.means.row(order[c]);
    sorted.covariances.row(c) = g.covariances.row(order[c]);
  }
  g = sorted;
  return fit;
}

}  // namespace facesketch
