// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "facesketch/prior/deformation_gradients.h"
#include "facesketch/surface/deformation_gradient_solver.h"
#include "test_support.h"

using namespace facesketch;

namespace {

MatrixXdR deform(const MatrixXdR& v) {
  MatrixXdR out = v;
  for (int i = 0; i < v.rows(); ++i) {
    const double x = v(i, 0), y = v(i, 1);
    out(i, 0) = 1.1 * x + 0.05 * y * y;
    out(i, 1) = 0.9 * y + 0.1 * std::sin(x);
    out(i, 2) = v(i, 2) + 0.3 * std::cos(0.5 * y) + 0.02 * x * y;
  }
  return out;
}

}  // namespace

TEST(DeformationGradients, UnchangedMeshGivesIdentities) {
  MatrixXdR v;
  MatrixXiR f;
  test::grid_mesh(8, v, f);
  const MatrixXdR g = deformation_gradients(v, v, f);
  for (int j = 0; j < g.rows(); ++j)
    for (int k = 0; k < 9; ++k) EXPECT_NEAR(g(j, k), (k % 4 == 0) ? 1.0 : 0.0, 1e-12);
}

TEST(DeformationGradients, RigidMotionGivesTheRotation) {
  MatrixXdR v;
  MatrixXiR f;
  test::grid_mesh(6, v, f);
  const Eigen::Matrix3d r =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  MatrixXdR moved = (v * r.transpose()).rowwise() + Eigen::RowVector3d(5, -2, 1);
  const MatrixXdR g = deformation_gradients(v, moved, f);
  const DeformationFeatures feat = deformation_features(g);
  for (int j = 0; j < g.rows(); ++j) {
    const Eigen::Matrix<double, 3, 3, Eigen::RowMajor> a =
        Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(g.row(j).data());
    EXPECT_LT((Eigen::Matrix3d(a) - r).norm(), 1e-10);
    // S is the identity, log R the same axis-angle for every triangle.
    EXPECT_LT((feat.stretch.row(j) -
               Eigen::RowVectorXd((Eigen::VectorXd(6) << 1, 0, 0, 1, 0, 1).finished().transpose()))
                  .norm(),
              1e-10);
    EXPECT_NEAR(feat.log_rotation.row(j).norm(), 0.7, 1e-10);
  }
}

TEST(DeformationGradients, FeaturesComposeBackToGradients) {
  MatrixXdR v;
  MatrixXiR f;
  test::grid_mesh(7, v, f);
  const MatrixXdR g = deformation_gradients(v, deform(v), f);
  const DeformationFeatures feat = deformation_features(g);
  const MatrixXdR back = compose_deformation_gradients(feat.log_rotation, feat.stretch);
  EXPECT_LT((back - g).cwiseAbs().maxCoeff(), 1e-10);
}

TEST(DeformationGradientSolver, RecoversASubjectFromItsOwnGradientsUpToTranslation) {
  MatrixXdR v;
  MatrixXiR f;
  test::grid_mesh(10, v, f);
  const MatrixXdR target = deform(v);
  const MatrixXdR g = deformation_gradients(v, target, f);
  const DeformationGradientSolver solver(v, f, {});
  const MatrixXdR x = solver.solve(g, MatrixXdR(0, 3));
  const Eigen::RowVector3d shift = target.colwise().mean() - x.colwise().mean();
  const MatrixXdR aligned = x.rowwise() + shift;
  EXPECT_LT((aligned - target).cwiseAbs().maxCoeff(), 1e-8);
}

TEST(DeformationGradientSolver, ConstraintsFixTheTranslationAndPrefactoringMatchesFreshSolves) {
  MatrixXdR v;
  MatrixXiR f;
  test::grid_mesh(9, v, f);
  const MatrixXdR target = deform(v);
  const std::vector<int> ids = {0, 8, 40, 72, 80};
  MatrixXdR targets(ids.size(), 3);
  for (size_t i = 0; i < ids.size(); ++i) targets.row(i) = target.row(ids[i]);
  const DeformationGradientSolver solver(v, f, ids, 10.0);
  const MatrixXdR g = deformation_gradients(v, target, f);
  const MatrixXdR x1 = solver.solve(g, targets);
  EXPECT_LT((x1 - target).cwiseAbs().maxCoeff(), 1e-8);  // consistent data: exact
  // Re-solving with another right-hand side equals a fresh factorisation's result.
  const MatrixXdR g2 = deformation_gradients(v, v, f);
  const MatrixXdR a = solver.solve(g2, targets);
  const MatrixXdR b = DeformationGradientSolver(v, f, ids, 10.0).solve(g2, targets);
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-12);
  // T x reproduces the tangential part of the gradients it was solved from.
  const MatrixXdR tx = solver.apply_gradient(x1);
  const DeformationGradientSolver free(v, f, {});
  EXPECT_LT(
      (free.solve(tx, MatrixXdR(0, 3)).rowwise() -
       free.solve(tx, MatrixXdR(0, 3)).colwise().mean() - (x1.rowwise() - x1.colwise().mean()))
          .cwiseAbs()
          .maxCoeff(),
      1e-8);
}

TEST(DeformationGradientSolver, RejectsBadInput) {
  MatrixXdR v;
  MatrixXiR f;
  test::grid_mesh(4, v, f);
  EXPECT_THROW(DeformationGradientSolver(v, f, {99}), std::invalid_argument);
  EXPECT_THROW(DeformationGradientSolver(v, f, {0}, -1.0), std::invalid_argument);
  const DeformationGradientSolver s(v, f, {0, 3});
  EXPECT_THROW(s.solve(MatrixXdR::Zero(f.rows(), 9), MatrixXdR::Zero(1, 3)), std::invalid_argument);
  EXPECT_THROW(s.solve(MatrixXdR::Zero(2, 9), MatrixXdR::Zero(2, 3)), std::invalid_argument);
  MatrixXdR degenerate = v;
  degenerate.row(1) = degenerate.row(0);
  EXPECT_THROW(deformation_gradients(degenerate, v, f), std::invalid_argument);
}
