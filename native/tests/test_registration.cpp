// SPDX-License-Identifier: GPL-3.0-or-later
// Closest points on triangle meshes and the sparse normal-equation solver of the non-rigid ICP
// (facesketch/registration/).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include "facesketch/error.h"
#include "facesketch/registration/closest_point.h"
#include "facesketch/registration/sparse_spd_solver.h"

using namespace facesketch;

namespace {

// A random triangle soup of f triangles in the unit cube over v vertices.
void random_mesh(int v, int f, unsigned seed, MatrixX3d& verts, MatrixX3i& tris) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::uniform_int_distribution<int> pick(0, v - 1);
  verts.resize(v, 3);
  for (int i = 0; i < v; ++i)
    for (int j = 0; j < 3; ++j) verts(i, j) = u(rng);
  tris.resize(f, 3);
  for (int i = 0; i < f; ++i)
    for (int j = 0; j < 3; ++j) tris(i, j) = pick(rng);
}

// Brute force over every triangle: the smallest distance.
double brute_distance(const MatrixX3d& v, const MatrixX3i& t, const Eigen::Vector3d& p) {
  double best = std::numeric_limits<double>::infinity();
  for (int f = 0; f < t.rows(); ++f) {
    const Eigen::Vector3d a = v.row(t(f, 0)), b = v.row(t(f, 1)), c = v.row(t(f, 2));
    const Eigen::Vector3d w = closest_point_barycentric(p, a, b, c);
    best = std::min(best, (w[0] * a + w[1] * b + w[2] * c - p).norm());
  }
  return best;
}

}  // namespace

TEST(ClosestPointTriangle, IsNoFartherThanAnyDensePointOfTheTriangle) {
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    Eigen::Vector3d a(g(rng), g(rng), g(rng)), b(g(rng), g(rng), g(rng)), c(g(rng), g(rng), g(rng));
    const Eigen::Vector3d p(2 * g(rng), 2 * g(rng), 2 * g(rng));
    const Eigen::Vector3d w = closest_point_barycentric(p, a, b, c);
    EXPECT_NEAR(w.sum(), 1.0, 1e-12);
    EXPECT_GE(w.minCoeff(), 0.0);
    const double d = (w[0] * a + w[1] * b + w[2] * c - p).norm();
    for (int i = 0; i <= 40; ++i)
      for (int j = 0; i + j <= 40; ++j) {  // a dense barycentric sampling of the triangle
        const double s = i / 40.0, t = j / 40.0;
        const Eigen::Vector3d q = (1 - s - t) * a + s * b + t * c;
        EXPECT_LE(d, (q - p).norm() + 1e-12);
      }
  }
}

TEST(ClosestPointTriangle, DegenerateTrianglesGiveTheirNearestEdgePoint) {
  const Eigen::Vector3d a(0, 0, 0), b(1, 0, 0), c(2, 0, 0);  // collinear
  const Eigen::Vector3d w = closest_point_barycentric(Eigen::Vector3d(1.5, 1, 0), a, b, c);
  const Eigen::Vector3d q = w[0] * a + w[1] * b + w[2] * c;
  EXPECT_NEAR((q - Eigen::Vector3d(1.5, 0, 0)).norm(), 0.0, 1e-12);
  // a repeated corner (a == b): the segment a-c
  const Eigen::Vector3d w2 =
      closest_point_barycentric(Eigen::Vector3d(0.5, 0, 1), a, a, Eigen::Vector3d(1, 0, 0));
  EXPECT_NEAR(w2[2], 0.5, 1e-12);
}

TEST(TriangleMeshClosestPoint, EqualsBruteForceOnRandomMeshes) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    MatrixX3d v;
    MatrixX3i t;
    random_mesh(60 * seed, 150 * seed, seed, v, t);
    const TriangleMeshClosestPoint cp(v, t);
    std::mt19937 rng(100 + seed);
    std::uniform_real_distribution<double> u(-0.5, 1.5);
    MatrixX3d q(300, 3);
    for (int i = 0; i < q.rows(); ++i)
      for (int j = 0; j < 3; ++j) q(i, j) = u(rng);
    const ClosestPoints r = cp.query(q);
    for (int i = 0; i < q.rows(); ++i) {
      const Eigen::Vector3d p = q.row(i);
      EXPECT_NEAR(r.distances[i], brute_distance(v, t, p), 1e-12);
      // the returned point is the barycentric combination on the returned triangle
      const int f = r.triangles[i];
      const Eigen::Vector3d w = r.barycentric.row(i);
      const Eigen::Vector3d on = w[0] * v.row(t(f, 0)).transpose() +
                                 w[1] * v.row(t(f, 1)).transpose() +
                                 w[2] * v.row(t(f, 2)).transpose();
      EXPECT_NEAR((on - r.points.row(i).transpose()).norm(), 0.0, 1e-12);
      EXPECT_NEAR((on - p).norm(), r.distances[i], 1e-12);
    }
  }
}

TEST(TriangleMeshClosestPoint, PointsOnTheSurfaceHaveDistanceZero) {
  MatrixX3d v;
  MatrixX3i t;
  random_mesh(200, 400, 9, v, t);
  const TriangleMeshClosestPoint cp(v, t);
  std::mt19937 rng(10);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  MatrixX3d q(400, 3);
  for (int f = 0; f < 400; ++f) {
    double s = u(rng), r = u(rng);
    if (s + r > 1) s = 1 - s, r = 1 - r;
    q.row(f) = (1 - s - r) * v.row(t(f, 0)) + s * v.row(t(f, 1)) + r * v.row(t(f, 2));
  }
  const ClosestPoints res = cp.query(q);
  EXPECT_LT(res.distances.maxCoeff(), 1e-12);
  EXPECT_LT((res.points - q).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(TriangleMeshClosestPoint, RefusesBadInput) {
  MatrixX3d v(3, 3);
  v << 0, 0, 0, 1, 0, 0, 0, 1, 0;
  MatrixX3i t(1, 3);
  t << 0, 1, 3;  // index 3 of 3 vertices
  EXPECT_THROW(TriangleMeshClosestPoint(v, t), std::invalid_argument);
  t << 0, -1, 2;
  EXPECT_THROW(TriangleMeshClosestPoint(v, t), std::invalid_argument);
  EXPECT_THROW(TriangleMeshClosestPoint(v, MatrixX3i(0, 3)), std::invalid_argument);
  t << 0, 1, 2;
  MatrixX3d bad = v;
  bad(1, 2) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(TriangleMeshClosestPoint(bad, t), std::invalid_argument);
  const TriangleMeshClosestPoint cp(v, t);
  MatrixX3d q(1, 3);
  q << 0, std::numeric_limits<double>::infinity(), 0;
  EXPECT_THROW(cp.query(q), std::invalid_argument);
}

namespace {

// The graph Laplacian (D - A) of a path of n vertices as triplets.
void path_laplacian(int n, Eigen::VectorXi& rows, Eigen::VectorXi& cols, Eigen::VectorXd& vals) {
  std::vector<int> r, c;
  std::vector<double> x;
  for (int i = 0; i + 1 < n; ++i) {
    for (auto [a, b, w] : {std::tuple{i, i, 1.0}, std::tuple{i + 1, i + 1, 1.0},
                           std::tuple{i, i + 1, -1.0}, std::tuple{i + 1, i, -1.0}}) {
      r.push_back(a);
      c.push_back(b);
      x.push_back(w);
    }
  }
  rows = Eigen::Map<Eigen::VectorXi>(r.data(), static_cast<Eigen::Index>(r.size()));
  cols = Eigen::Map<Eigen::VectorXi>(c.data(), static_cast<Eigen::Index>(c.size()));
  vals = Eigen::Map<Eigen::VectorXd>(x.data(), static_cast<Eigen::Index>(x.size()));
}

}  // namespace

TEST(SparseSpdSolver, ResidualIsTinyForSeveralStiffnessesAndRightHandSides) {
  const int n = 300;
  Eigen::VectorXi rows, cols;
  Eigen::VectorXd vals;
  path_laplacian(n, rows, cols, vals);
  SparseSpdSolver solver(n, n, rows, cols, vals);
  // the dense reference M
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(n, n);
  for (Eigen::Index k = 0; k < vals.size(); ++k) m(rows[k], cols[k]) += vals[k];
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (double s : {50.0, 3.0, 0.5}) {
    Eigen::VectorXd d(n);
    for (int i = 0; i < n; ++i) d[i] = u(rng) < 0.3 ? 0.0 : u(rng);  // some rows without data
    d[0] = 1.0;
    solver.factorize(s, d);
    MatrixXdR b(n, 3);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < 3; ++j) b(i, j) = u(rng) - 0.5;
    const MatrixXdR x = solver.solve(b);
    const Eigen::MatrixXd a = s * m.transpose() * m + Eigen::MatrixXd(d.asDiagonal());
    const double res = (a * Eigen::MatrixXd(x) - Eigen::MatrixXd(b)).norm() / b.norm();
    EXPECT_LT(res, 1e-10) << "stiffness " << s;
    // normal_product is MᵀM x
    EXPECT_LT((Eigen::MatrixXd(solver.normal_product(x)) - m.transpose() * m * x).norm(),
              1e-9 * (1 + x.norm()));
  }
}

TEST(SparseSpdSolver, RefusesBadInputAndSingularSystems) {
  const int n = 5;
  Eigen::VectorXi rows, cols;
  Eigen::VectorXd vals;
  path_laplacian(n, rows, cols, vals);
  Eigen::VectorXi bad_rows = rows;
  bad_rows[2] = n;  // outside
  EXPECT_THROW(SparseSpdSolver(n, n, bad_rows, cols, vals), std::invalid_argument);
  Eigen::VectorXd bad_vals = vals;
  bad_vals[0] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(SparseSpdSolver(n, n, rows, cols, bad_vals), std::invalid_argument);
  EXPECT_THROW(SparseSpdSolver(n, n, rows.head(3), cols, vals), std::invalid_argument);
  SparseSpdSolver solver(n, n, rows, cols, vals);
  EXPECT_THROW(solver.solve(MatrixXdR::Zero(n, 1)), Error);              // not factored yet
  EXPECT_THROW(solver.factorize(1.0, Eigen::VectorXd::Zero(n)), Error);  // LᵀL is singular
  EXPECT_THROW(solver.solve(MatrixXdR::Zero(n, 1)), Error);              // the failed factorisation
  EXPECT_THROW(solver.factorize(-1.0, Eigen::VectorXd::Ones(n)), std::invalid_argument);
  EXPECT_THROW(solver.factorize(1.0, -Eigen::VectorXd::Ones(n)), std::invalid_argument);
  EXPECT_THROW(solver.factorize(1.0, Eigen::VectorXd::Ones(n - 1)), std::invalid_argument);
  solver.factorize(1.0, Eigen::VectorXd::Ones(n));
  EXPECT_THROW(solver.solve(MatrixXdR::Zero(n + 1, 1)), std::invalid_argument);
  MatrixXdR b = MatrixXdR::Zero(n, 1);
  b(1, 0) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(solver.solve(b), std::invalid_argument);
}
