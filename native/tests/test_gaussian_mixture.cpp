// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include "facesketch/prior/gaussian_mixture.h"
#include "facesketch/prior/skin_tone_likelihood.h"
#include "test_support.h"

using namespace facesketch;

namespace {

MatrixXdR clusters(int per, std::uint64_t seed) {
  const MatrixXdR centres =
      (MatrixXdR(4, 3) << 0.9, 0.7, 0.6, 0.6, 0.4, 0.3, 0.3, 0.2, 0.15, 0.75, 0.55, 0.45)
          .finished();
  MatrixXdR x = test::random_matrix(4 * per, 3, seed, 0.02);
  for (int i = 0; i < x.rows(); ++i) x.row(i) += centres.row(i / per);
  return x;
}

}  // namespace

TEST(GaussianMixture, EmLogLikelihoodNeverDecreases) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    const MatrixXdR x = clusters(30, seed);
    GaussianMixtureOptions o;
    o.num_components = 10;  // more components than clusters: the hard case
    o.seed = seed;
    o.tolerance = 0.0;
    o.max_iterations = 80;
    const GaussianMixtureFit fit = fit_gaussian_mixture(x, o);
    ASSERT_GE(fit.log_likelihood.size(), 2u);
    for (size_t i = 1; i < fit.log_likelihood.size(); ++i)
      EXPECT_GE(fit.log_likelihood[i], fit.log_likelihood[i - 1] - 1e-9) << "iteration " << i;
  }
}

TEST(GaussianMixture, RecoversSeparatedClustersAndSortsThem) {
  const MatrixXdR x = clusters(50, 7);
  GaussianMixtureOptions o;
  o.num_components = 4;
  const GaussianMixtureFit fit = fit_gaussian_mixture(x, o);
  const GaussianMixture& g = fit.mixture;
  EXPECT_NEAR(g.weights.sum(), 1.0, 1e-12);
  const double expected[4] = {0.9, 0.75, 0.6, 0.3};  // sorted by first coordinate, descending
  for (int k = 0; k < 4; ++k) {
    EXPECT_NEAR(g.means(k, 0), expected[k], 0.02);
    EXPECT_NEAR(g.weights(k), 0.25, 0.02);
  }
}

TEST(GaussianMixture, IsDeterministicForASeed) {
  const MatrixXdR x = clusters(20, 9);
  const GaussianMixtureFit a = fit_gaussian_mixture(x), b = fit_gaussian_mixture(x);
  EXPECT_EQ(a.mixture.means, b.mixture.means);
}

TEST(SkinToneLikelihood, RowsAreProbabilities) {
  const MatrixXdR x = clusters(25, 11);
  const GaussianMixture g = fit_gaussian_mixture(x).mixture;
  const MatrixXdR psi = skin_tone_likelihood(g, x);
  ASSERT_EQ(psi.rows(), x.rows());
  ASSERT_EQ(psi.cols(), 10);
  EXPECT_GE(psi.minCoeff(), 0.0);
  EXPECT_LE(psi.maxCoeff(), 1.0);
  for (int i = 0; i < psi.rows(); ++i) EXPECT_NEAR(psi.row(i).sum(), 1.0, 1e-12);
  // A sample at a component's mean is most likely under that component or one just as close.
  const MatrixXdR at_mean = g.means.row(0);
  const MatrixXdR p0 = skin_tone_likelihood(g, at_mean);
  Eigen::Index best;
  p0.row(0).maxCoeff(&best);
  EXPECT_LT((g.means.row(best) - g.means.row(0)).norm(), 0.05);
}

TEST(GaussianMixture, RejectsBadInput) {
  EXPECT_THROW(fit_gaussian_mixture(test::random_matrix(5, 3, 1)), std::invalid_argument);
  GaussianMixtureOptions o;
  o.regularization = 0.0;
  EXPECT_THROW(fit_gaussian_mixture(test::random_matrix(50, 3, 1), o), std::invalid_argument);
  const GaussianMixture g = fit_gaussian_mixture(test::random_matrix(50, 3, 2)).mixture;
  EXPECT_THROW(g.posterior(test::random_matrix(3, 2, 3)), std::invalid_argument);
}
