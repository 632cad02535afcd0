// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/surface/deformation_gradient_solver.h"

#include <Eigen/Dense>
#include <cmath>
#include <stdexcept>
#include <string>

#include "facesketch/error.h"

namespace facesketch {

DeformationGradientSolver::DeformationGradientSolver(const Eigen::Ref<const MatrixXdR>& rest,
                                                     const Eigen::Ref<const MatrixXiR>& triangles,
                                                     const std::vector<int>& constrained,
                                                     double constraint_weight)
    : num_vertices_(static_cast<int>(rest.rows())), constrained_(constrained) {
  if (rest.cols() != 3 || triangles.cols() != 3)
    throw std::invalid_argument(
        "DeformationGradientSolver: rest must be #V by 3, triangles #F by 3");
  if (triangles.rows() == 0) throw std::invalid_argument("DeformationGradientSolver: no triangles");
  if (triangles.minCoeff() < 0 || triangles.maxCoeff() >= rest.rows())
    throw std::invalid_argument("DeformationGradientSolver: triangle index out of range");
  if (!(constraint_weight > 0.0) || !std::isfinite(constraint_weight))
    throw std::invalid_argument("DeformationGradientSolver: constraint weight must be > 0, got " +
                                std::to_string(constraint_weight));
  for (int c : constrained_)
    if (c < 0 || c >= num_vertices_)
      throw std::invalid_argument("DeformationGradientSolver: constrained vertex " +
                                  std::to_string(c) + " out of range");
  const Eigen::Index nf = triangles.rows();
  area_.resize(nf);
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(9 * nf);
  for (Eigen::Index j = 0; j < nf; ++j) {
    const Eigen::Vector3d p1 = rest.row(triangles(j, 0)).transpose();
    const Eigen::Vector3d e1 = rest.row(triangles(j, 1)).transpose() - p1;
    const Eigen::Vector3d e2 = rest.row(triangles(j, 2)).transpose() - p1;
    Eigen::Matrix<double, 3, 2> e;
    e << e1, e2;
    const Eigen::Matrix2d ete = e.transpose() * e;
    const double det = ete.determinant();
    area_(j) = 0.5 * e1.cross(e2).norm();
    if (!(det > 1e-20))
      throw std::invalid_argument("DeformationGradientSolver: rest triangle " + std::to_string(j) +
                                  " is degenerate");
    const Eigen::Matrix<double, 2, 3> w = ete.inverse() * e.transpose();
    for (int c = 0; c < 3; ++c) {
      const Eigen::Index row = 3 * j + c;
      trip.emplace_back(row, triangles(j, 0), -w(0, c) - w(1, c));
      trip.emplace_back(row, triangles(j, 1), w(0, c));
      trip.emplace_back(row, triangles(j, 2), w(1, c));
    }
  }
  op_.resize(3 * nf, num_vertices_);
  op_.setFromTriplets(trip.begin(), trip.end());
  Eigen::VectorXd m(3 * nf);
  for (Eigen::Index j = 0; j < nf; ++j) m.segment<3>(3 * j).setConstant(area_(j));
  op_t_m_ = Eigen::SparseMatrix<double>(op_.transpose()) * m.asDiagonal();
  Eigen::SparseMatrix<double> normal = op_t_m_ * op_;
  weight_ = constraint_weight * area_.mean();
  if (constrained_.empty()) {
    normal.coeffRef(0, 0) += weight_;
  } else {
    for (int c : constrained_) normal.coeffRef(c, c) += weight_;
  }
  normal.makeCompressed();
  ldlt_.compute(normal);
  if (ldlt_.info() != Eigen::Success)
    throw Error(
        "DeformationGradientSolver: factorisation failed (is every mesh component "
        "constrained?)");
}

Eigen::MatrixXd DeformationGradientSolver::gradient_rhs(
    const Eigen::Ref<const MatrixXdR>& g) const {
  if (g.rows() != area_.size() || g.cols() != 9)
    throw std::invalid_argument("DeformationGradientSolver: gradients must be " +
                                std::to_string(area_.size()) + " by 9, got " +
                                std::to_string(g.rows()) + " by " + std::to_string(g.cols()));
  // Target matrix B (3F × 3): B[3j + c, r] = A_j[r, c].
  Eigen::MatrixXd b(3 * g.rows(), 3);
  for (Eigen::Index j = 0; j < g.rows(); ++j)
    for (int c = 0; c < 3; ++c)
      for (int r = 0; r < 3; ++r) b(3 * j + c, r) = g(j, 3 * r + c);
  return op_t_m_ * b;
}

Eigen::MatrixXd DeformationGradientSolver::solve_normal(
    const Eigen::Ref<const Eigen::MatrixXd>& rhs) const {
  if (rhs.rows() != num_vertices_)
    throw std::invalid_argument("DeformationGradientSolver: right-hand side has wrong size");
  Eigen::MatrixXd x = ldlt_.solve(rhs);
  if (ldlt_.info() != Eigen::Success || !x.allFinite())
    throw Error("DeformationGradientSolver: solve failed");
  return x;
}

Eigen::MatrixXd DeformationGradientSolver::half_solve(
    const Eigen::Ref<const Eigen::MatrixXd>& rhs) const {
  if (rhs.rows() != num_vertices_)
    throw std::invalid_argument("DeformationGradientSolver: right-hand side has wrong size");
  Eigen::MatrixXd z = ldlt_.permutationP() * rhs;
  ldlt_.matrixL().solveInPlace(z);
  const Eigen::VectorXd d = ldlt_.vectorD();
  if ((d.array() <= 0.0).any())
    throw Error("DeformationGradientSolver: matrix is not positive definite");
  z = d.cwiseSqrt().cwiseInverse().asDiagonal() * z;
  return z;
}

MatrixXdR DeformationGradientSolver::solve(const Eigen::Ref<const MatrixXdR>& gradients,
                                           const Eigen::Ref<const MatrixXdR>& targets) const {
  Eigen::MatrixXd rhs = gradient_rhs(gradients);
  if (!constrained_.empty()) {
    if (targets.rows() != static_cast<Eigen::Index>(constrained_.size()) || targets.cols() != 3)
      throw std::invalid_argument("DeformationGradientSolver: expected " +
                                  std::to_string(constrained_.size()) + " by 3 targets, got " +
                                  std::to_string(targets.rows()) + " by " +
                                  std::to_string(targets.cols()));
    if (!targets.allFinite())
      throw std::invalid_argument("DeformationGradientSolver: targets are not finite");
    for (size_t i = 0; i < constrained_.size(); ++i)
      rhs.row(constrained_[i]) += weight_ * targets.row(static_cast<Eigen::Index>(i));
  }
  return solve_normal(rhs);
}

MatrixXdR DeformationGradientSolver::apply_gradient(const Eigen::Ref<const MatrixXdR>& v) const {
  if (v.rows() != num_vertices_ || v.cols() != 3)
    throw std::invalid_argument("DeformationGradientSolver: vertices must be #V by 3");
  const Eigen::MatrixXd tx = op_ * Eigen::MatrixXd(v);  // 3F × 3: row 3j+c, col r = T_j[r, c]
  MatrixXdR out(area_.size(), 9);
  for (Eigen::Index j = 0; j < out.rows(); ++j)
    for (int c = 0; c < 3; ++c)
      for (int r = 0; r < 3; ++r) out(j, 3 * r + c) = tx(3 * j + c, r);
  return out;
}

}  // namespace facesketch
