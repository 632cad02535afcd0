// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "facesketch/prior/polar_decomposition.h"
#include "test_support.h"

using namespace facesketch;

TEST(PolarDecomposition, RotationTimesSymmetricPositiveDefiniteStretch) {
  for (int trial = 0; trial < 200; ++trial) {
    Eigen::Matrix3d a = Eigen::Matrix3d(test::random_matrix(3, 3, 100 + trial));
    if (a.determinant() < 0) a.col(0) *= -1.0;
    const PolarDecomposition p = polar_decomposition(a);
    EXPECT_LT((p.rotation * p.rotation.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    EXPECT_NEAR(p.rotation.determinant(), 1.0, 1e-12);
    EXPECT_LT((p.stretch - p.stretch.transpose()).norm(), 1e-14);
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(p.stretch);
    EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0);
    EXPECT_LT((p.rotation * p.stretch - a).norm(), 1e-12 * std::max(1.0, a.norm()));
  }
}

TEST(PolarDecomposition, ReflectionsKeepAProperRotation) {
  Eigen::Matrix3d a = Eigen::Vector3d(1.0, 2.0, -0.5).asDiagonal();
  const PolarDecomposition p = polar_decomposition(a);
  EXPECT_NEAR(p.rotation.determinant(), 1.0, 1e-12);
  EXPECT_LT((p.rotation * p.stretch - a).norm(), 1e-12);
}

TEST(RotationLog, ExpInvertsLogAcrossAngles) {
  for (double angle : {0.0, 1e-9, 1e-4, 0.3, 1.5, 3.0, M_PI - 1e-7}) {
    const Eigen::Vector3d axis = Eigen::Vector3d(0.3, -0.5, 0.8).normalized();
    const Eigen::Vector3d omega = angle * axis;
    const Eigen::Matrix3d r = rotation_exp(omega);
    EXPECT_LT((r * r.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    EXPECT_LT((rotation_exp(rotation_log(r)) - r).norm(), 1e-9) << angle;
    if (angle < M_PI - 1e-3) {
      EXPECT_LT((rotation_log(r) - omega).norm(), 1e-9) << angle;
    }
  }
}

TEST(PolarDecomposition, RejectsNonFinite) {
  Eigen::Matrix3d a = Eigen::Matrix3d::Identity();
  a(1, 1) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(polar_decomposition(a), std::invalid_argument);
}
