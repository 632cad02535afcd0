// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include "facesketch/prior/pca.h"
#include "test_support.h"

using namespace facesketch;

TEST(Pca, ComponentsAreOrthonormalAndSortedByVariance) {
  // 40 samples in 30 dimensions living mostly in a 5-dimensional subspace.
  const MatrixXdR basis = test::random_matrix(5, 30, 1);
  MatrixXdR coeffs = test::random_matrix(40, 5, 2);
  for (int k = 0; k < 5; ++k) coeffs.col(k) *= 5.0 - k;
  const MatrixXdR x = coeffs * basis + test::random_matrix(40, 30, 3, 0.01);
  const Pca p = pca(x, {0.999, -1});
  ASSERT_GE(p.num_components(), 5);
  const Eigen::MatrixXd gram = p.components * p.components.transpose();
  EXPECT_LT((gram - Eigen::MatrixXd::Identity(gram.rows(), gram.cols())).cwiseAbs().maxCoeff(),
            1e-10);
  for (int k = 1; k < p.num_components(); ++k) EXPECT_GE(p.variances(k - 1), p.variances(k));
  EXPECT_GE(p.explained_variance(), 0.999);
}

TEST(Pca, KeepsTheFewestComponentsReachingTheVarianceTarget) {
  MatrixXdR coeffs = test::random_matrix(60, 6, 4);
  for (int k = 0; k < 6; ++k) coeffs.col(k) *= std::pow(2.0, -k);
  const Pca p = pca(coeffs, {0.95, -1});
  EXPECT_GE(p.explained_variance(), 0.95);
  // One fewer component would not reach it.
  const double without_last =
      (p.variances.sum() - p.variances(p.num_components() - 1)) / p.total_variance;
  EXPECT_LT(without_last, 0.95);
}

TEST(Pca, ReconstructsTrainingSamplesWithAllComponents) {
  const MatrixXdR x = test::random_matrix(12, 50, 5);
  const Pca p = pca(x, {1.0, -1});
  EXPECT_EQ(p.num_components(), 11);  // rank of 12 centred samples
  for (int i = 0; i < x.rows(); ++i) {
    const Eigen::VectorXd xi = x.row(i).transpose();
    EXPECT_LT((p.reconstruct(p.project(xi)) - xi).norm(), 1e-9 * xi.norm());
  }
}

TEST(Pca, TotalVarianceIsTheCovarianceTrace) {
  const MatrixXdR x = test::random_matrix(20, 8, 6, 2.0);
  const Pca p = pca(x);
  const MatrixXdR c = x.rowwise() - x.colwise().mean();
  EXPECT_NEAR(p.total_variance, c.squaredNorm() / 19.0, 1e-9);
}

TEST(Pca, RejectsBadInput) {
  EXPECT_THROW(pca(test::random_matrix(1, 4, 7)), std::invalid_argument);
  MatrixXdR x = test::random_matrix(5, 4, 8);
  x(2, 1) = std::nan("");
  EXPECT_THROW(pca(x), std::invalid_argument);
  EXPECT_THROW(pca(test::random_matrix(5, 4, 9), {1.5, -1}), std::invalid_argument);
  const Pca p = pca(test::random_matrix(5, 4, 10));
  EXPECT_THROW(p.project(Eigen::VectorXd::Zero(3)), std::invalid_argument);
}
