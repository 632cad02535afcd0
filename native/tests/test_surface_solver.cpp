// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "facesketch/model/build_statistical_model.h"
#include "facesketch/prior/deformation_gradients.h"
#include "facesketch/prior/eigen_surfaces.h"
#include "facesketch/surface/linear_landmark_fit.h"
#include "facesketch/surface/rbf_deformation.h"
#include "facesketch/surface/similarity_transform.h"
#include "facesketch/surface/surface_solver.h"
#include "test_support.h"

using namespace facesketch;

namespace {

struct Fixture {
  TrainingSet data;
  StatisticalModel model;
  std::vector<MatrixXdR> subjects;
};

// 30 subjects on a 12 by 12 grid: rotations (bending) and stretches of a bump.
const Fixture& fixture() {
  static const Fixture f = [] {
    Fixture fx;
    MatrixXdR v;
    MatrixXiR t;
    test::grid_mesh(12, v, t);
    v *= 10.0;  // 110 mm across, like a face
    const int n = 30;
    const MatrixXdR c = test::random_matrix(n, 4, 99, 1.0);
    fx.data.triangles = t;
    fx.data.uv = v.leftCols(2);
    fx.data.vertices.resize(n, 3 * v.rows());
    for (int i = 0; i < n; ++i) {
      MatrixXdR s(v.rows(), 3);
      for (int k = 0; k < v.rows(); ++k) {
        const double x = v(k, 0), y = v(k, 1);
        const double bend = 0.004 * c(i, 0) * x;  // bending about the y axis
        s.row(k) << x * std::cos(bend) * (1 + 0.05 * c(i, 1)), y * (1 + 0.05 * c(i, 2)),
            v(k, 2) * (1 + 0.2 * c(i, 3)) + x * std::sin(bend);
      }
      fx.subjects.push_back(s);
      fx.data.vertices.row(i) = Eigen::Map<const Eigen::RowVectorXd>(s.data(), s.size());
    }
    for (int r : {0, 4, 7, 11})
      for (int q : {0, 4, 7, 11}) fx.data.landmark_vertices.push_back(12 * r + q);
    for (size_t l = 0; l < fx.data.landmark_vertices.size(); ++l)
      fx.data.landmark_names.push_back("l" + std::to_string(l));
    for (int i = 0; i < n; ++i) {
      fx.data.gender.push_back(0);
      fx.data.ethnicity.push_back(0);
    }
    fx.data.age = Eigen::VectorXd::Constant(n, 30);
    fx.data.tones = test::random_matrix(n, 3, 5, 0.05);
    fx.data.tones.array() += 0.5;
    BuildOptions o;
    o.deformation_variance = 0.999;
    fx.model = build_statistical_model(fx.data, o);
    return fx;
  }();
  return f;
}

MatrixXdR at(const MatrixXdR& v, const std::vector<int>& ids) {
  MatrixXdR out(ids.size(), 3);
  for (size_t i = 0; i < ids.size(); ++i) out.row(i) = v.row(ids[i]);
  return out;
}

double mean_distance(const MatrixXdR& a, const MatrixXdR& b) {
  return (a - b).rowwise().norm().mean();
}

}  // namespace

TEST(SurfaceSolver, ReproducesATrainingSubjectFromItsOwnLandmarks) {
  const Fixture& f = fixture();
  const SurfaceSolver solver(f.model.mean_vertices, f.model.triangles, f.model.landmark_vertices);
  const MeshIkExamples ex = solver.prepare(eigen_surfaces(f.model.deformation[0]));
  for (int i : {2, 9, 21}) {
    const SurfaceResult r = solver.solve(ex, at(f.subjects[i], f.model.landmark_vertices));
    const double err = mean_distance(r.vertices, f.subjects[i]);
    const double base = mean_distance(f.model.mean_vertices, f.subjects[i]);
    EXPECT_LT(err, 0.15 * base) << "subject " << i << ": " << err << " vs mean face " << base;
    EXPECT_LT(r.landmark_rms_mm, 0.05);
  }
}

TEST(SurfaceSolver, GaussNewtonEnergyNeverIncreases) {
  const Fixture& f = fixture();
  const SurfaceSolver solver(f.model.mean_vertices, f.model.triangles, f.model.landmark_vertices);
  const MeshIkExamples ex = solver.prepare(eigen_surfaces(f.model.deformation[0]));
  MatrixXdR targets = at(f.subjects[4], f.model.landmark_vertices);
  targets += test::random_matrix(targets.rows(), 3, 8, 0.3);  // inconsistent: a real trade-off
  const SurfaceResult r = solver.solve(ex, targets);
  ASSERT_GE(r.energy.size(), 2u);
  for (size_t i = 1; i < r.energy.size(); ++i) EXPECT_LE(r.energy[i], r.energy[i - 1]);
  EXPECT_LT(r.energy.back(), 0.9 * r.energy.front());
  EXPECT_TRUE(r.converged);
}

TEST(SurfaceSolver, PrefactoredSolverMatchesAFreshOne) {
  const Fixture& f = fixture();
  const SurfaceSolver a(f.model.mean_vertices, f.model.triangles, f.model.landmark_vertices);
  const EigenSurfaces es = eigen_surfaces(f.model.deformation[0]);
  const MeshIkExamples ex = a.prepare(es);
  a.solve(ex, at(f.subjects[1], f.model.landmark_vertices));  // use it once first
  const MatrixXdR targets = at(f.subjects[7], f.model.landmark_vertices);
  const SurfaceResult r1 = a.solve(ex, targets);
  const SurfaceSolver b(f.model.mean_vertices, f.model.triangles, f.model.landmark_vertices);
  const SurfaceResult r2 = b.solve(es, targets);
  EXPECT_LT((r1.vertices - r2.vertices).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(SurfaceSolver, BlendWeightInterpolatesBetweenHumanAndCartoon) {
  const Fixture& f = fixture();
  const SurfaceSolver solver(f.model.mean_vertices, f.model.triangles, f.model.landmark_vertices);
  const MeshIkExamples ex = solver.prepare(eigen_surfaces(f.model.deformation[0]));
  const MatrixXdR targets = at(f.subjects[3], f.model.landmark_vertices);
  // A "cartoon": subject 12 exaggerated, as gradients relative to the mean face.
  const MatrixXdR cartoon_v =
      f.model.mean_vertices + 2.0 * (f.subjects[12] - f.model.mean_vertices);
  const MatrixXdR cartoon =
      deformation_gradients(f.model.mean_vertices, cartoon_v, f.model.triangles);
  const MatrixXdR human = solver.solve(ex, targets).vertices;
  const MatrixXdR toon = solver.solve_gradients(cartoon, targets);
  EXPECT_LT((solver.solve_blend(ex, cartoon, 0.0, targets).vertices - human).cwiseAbs().maxCoeff(),
            1e-6);
  EXPECT_LT((solver.solve_blend(ex, cartoon, 1.0, targets).vertices - toon).cwiseAbs().maxCoeff(),
            1e-6);
  const MatrixXdR mid = solver.solve_blend(ex, cartoon, 0.5, targets).vertices;
  const double dh = mean_distance(mid, human), dc = mean_distance(mid, toon),
               d = mean_distance(human, toon);
  EXPECT_LT(dh, d);
  EXPECT_LT(dc, d);
  EXPECT_THROW(solver.solve_blend(ex, cartoon, 1.5, targets), std::invalid_argument);
}

TEST(SurfaceSolver, RejectsMismatchedInput) {
  const Fixture& f = fixture();
  const SurfaceSolver solver(f.model.mean_vertices, f.model.triangles, f.model.landmark_vertices);
  const MeshIkExamples ex = solver.prepare(eigen_surfaces(f.model.deformation[0]));
  EXPECT_THROW(solver.solve(ex, MatrixXdR::Zero(3, 3)), std::invalid_argument);
  MatrixXdR t = at(f.subjects[0], f.model.landmark_vertices);
  t(0, 0) = std::nan("");
  EXPECT_THROW(solver.solve(ex, t), std::invalid_argument);
  EigenSurfaces bad;
  bad.log_rotation = MatrixXdR::Zero(2, 5);
  bad.stretch = MatrixXdR::Zero(2, 10);
  EXPECT_THROW(solver.prepare(bad), std::invalid_argument);
}

TEST(Baselines, SimilarityTransformRecoversAKnownSimilarity) {
  const MatrixXdR p = test::random_matrix(20, 3, 3, 10.0);
  SimilarityTransform t;
  t.scale = 1.3;
  t.rotation = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
  t.translation = Eigen::Vector3d(1, -2, 3);
  const MatrixXdR q = t.apply(p);
  const SimilarityTransform e = similarity_transform(p, q);
  EXPECT_NEAR(e.scale, 1.3, 1e-10);
  EXPECT_LT((e.apply(p) - q).cwiseAbs().maxCoeff(), 1e-9);
  const SimilarityTransform r = similarity_transform(p, q, false);
  EXPECT_EQ(r.scale, 1.0);
  EXPECT_LT((r.rotation - t.rotation).norm(), 1e-9);
}

TEST(Baselines, RbfInterpolatesItsControlPoints) {
  const Fixture& f = fixture();
  const std::vector<int>& lm = f.model.landmark_vertices;
  const MatrixXdR controls = at(f.model.mean_vertices, lm);
  const MatrixXdR targets = at(f.subjects[5], lm);
  const MatrixXdR out = rbf_deformation(f.model.mean_vertices, controls, targets, 1e-9);
  EXPECT_LT((at(out, lm) - targets).cwiseAbs().maxCoeff(), 1e-5);
  // An affine motion of the controls is reproduced exactly everywhere.
  const MatrixXdR moved =
      (controls * Eigen::Matrix3d(Eigen::Vector3d(1.1, 0.9, 1.0).asDiagonal())).rowwise() +
      Eigen::RowVector3d(1, 2, 3);
  const MatrixXdR aff = rbf_deformation(f.model.mean_vertices, controls, moved, 1e-12);
  const MatrixXdR expect =
      (f.model.mean_vertices * Eigen::Matrix3d(Eigen::Vector3d(1.1, 0.9, 1.0).asDiagonal()))
          .rowwise() +
      Eigen::RowVector3d(1, 2, 3);
  EXPECT_LT((aff - expect).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(Baselines, LinearFitWithEveryVertexReproducesATrainingSubject) {
  const Fixture& f = fixture();
  std::vector<int> all(f.model.num_vertices());
  for (int i = 0; i < f.model.num_vertices(); ++i) all[i] = i;
  const MatrixXdR out = linear_landmark_fit(f.model.vertex_pca, all, f.subjects[6], 1e-8);
  EXPECT_LT(mean_distance(out, f.subjects[6]),
            0.05 * mean_distance(f.model.mean_vertices, f.subjects[6]) + 1e-6);
  EXPECT_THROW(linear_landmark_fit(f.model.vertex_pca, all, f.subjects[6], 0.0),
               std::invalid_argument);
}
