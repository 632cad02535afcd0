// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <vector>

#include "facesketch/types.h"

namespace facesketch {

/// Vertex positions from per-triangle deformation gradients: the linear step of MeshIK
/// (paper Eq. 4, argmin_x ‖T x − A‖² + w‖C x − S‖²).
///
/// T is the gradient operator of the rest mesh: for triangle j with rest edges E_j = [ē1 ē2]
/// (3 by 2), T_j(x) = [x2−x1, x3−x1]·(E_jᵀE_j)⁻¹E_jᵀ, weighted by the rest triangle area. C picks
/// the constrained vertices (soft constraints of weight w, relative to the mean triangle area).
/// The normal matrix TᵀT + w CᵀC depends only on the rest mesh and the constrained vertex set, so
/// it is factored once in the constructor and every solve() is two triangular solves per
/// coordinate (the pattern of geometry-central's HeatMethodDistanceSolver).
///
/// The solve path needs no scratch memory: the right-hand side is assembled straight into the
/// fill-reducing order of the factor, inside the output matrix, and solved and un-permuted there
/// (along the permutation's cycles, computed here once). So solve(gradients, targets, vertices) and
/// gradient_residual() allocate nothing once their output matrix has its size, and every const
/// member may be called from several threads at once. They give the same numbers, bit for bit, as
/// the Eigen expressions they replace (SimplicialLDLT::solve, the sparse products with T and TᵀM).
class DeformationGradientSolver {
 public:
  /// rest: #V by 3; triangles: #F by 3; constrained: vertex indices (may be empty: then vertex 0
  /// is softly pinned so the solution is defined up to that translation); constraint_weight > 0.
  /// Throws std::invalid_argument on bad sizes or indices, facesketch::Error if the factorisation
  /// fails (e.g. a mesh component without any constraint).
  DeformationGradientSolver(const Eigen::Ref<const MatrixXdR>& rest,
                            const Eigen::Ref<const MatrixXiR>& triangles,
                            const std::vector<int>& constrained, double constraint_weight = 1.0);

  /// gradients: #F by 9 (row-major 3 by 3 per triangle); targets: #C by 3 positions of the
  /// constrained vertices (ignored when there are none). Returns #V by 3.
  MatrixXdR solve(const Eigen::Ref<const MatrixXdR>& gradients,
                  const Eigen::Ref<const MatrixXdR>& targets) const;
  /// The same into `vertices` (resized to #V by 3 only if it has another size): no allocation.
  /// `vertices` must not share memory with `gradients` or `targets`.
  void solve(const Eigen::Ref<const MatrixXdR>& gradients,
             const Eigen::Ref<const MatrixXdR>& targets, MatrixXdR& vertices) const;

  /// Right-hand side Tᵀ·M·A for given gradients (#V by 3), exposed for Gauss–Newton callers.
  Eigen::MatrixXd gradient_rhs(const Eigen::Ref<const MatrixXdR>& gradients) const;
  /// Solve the prefactored normal equations for an arbitrary right-hand side (#V by k).
  Eigen::MatrixXd solve_normal(const Eigen::Ref<const Eigen::MatrixXd>& rhs) const;
  /// Z = D^-½ L⁻¹ P·rhs for the factorisation N = Pᵀ L D Lᵀ P, so that rhsᵀ N⁻¹ rhs = ZᵀZ at the
  /// cost of one triangular solve (used for Gauss–Newton Schur complements). rhs: #V by k.
  Eigen::MatrixXd half_solve(const Eigen::Ref<const Eigen::MatrixXd>& rhs) const;
  /// Tᵀ·M (#V by 3·#F): right-hand sides for many gradient fields at once.
  const Eigen::SparseMatrix<double>& weighted_transpose() const { return op_t_m_; }
  /// The per-triangle gradient of given vertex positions, T x (#F by 9).
  MatrixXdR apply_gradient(const Eigen::Ref<const MatrixXdR>& vertices) const;
  /// The residual T x − A of vertex positions against gradients (#F by 9) into `residual`
  /// (resized only if needed; must not share memory with the inputs): no allocation.
  void gradient_residual(const Eigen::Ref<const MatrixXdR>& vertices,
                         const Eigen::Ref<const MatrixXdR>& gradients, MatrixXdR& residual) const;

  int num_vertices() const { return num_vertices_; }
  int num_triangles() const { return static_cast<int>(area_.size()); }
  const std::vector<int>& constrained() const { return constrained_; }
  /// Absolute weight of each constraint row in the normal equations.
  double constraint_weight() const { return weight_; }
  /// The sparse operator T (3·#F by #V; row 3j+c is column c of T_j), unweighted.
  const Eigen::SparseMatrix<double>& gradient_operator() const { return op_; }
  /// Rest triangle areas (#F), the least-squares weights of the gradient rows.
  const Eigen::VectorXd& areas() const { return area_; }

 private:
  int num_vertices_ = 0;
  std::vector<int> constrained_;
  double weight_ = 1.0;
  Eigen::SparseMatrix<double> op_;      // 3F × V
  Eigen::SparseMatrix<double> op_t_m_;  // V × 3F, Tᵀ·M
  Eigen::VectorXd area_;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt_;
  // The allocation-free solve path, set up once by the constructor. Rows: a row-oriented copy
  // of a column-major matrix, each row's entries in ascending column order (the order in which
  // the column-major products accumulate them).
  struct Rows {
    std::vector<int> outer, inner;
    std::vector<double> value;
  };
  Rows op_rows_;   // T by rows (the 3 weights of each gradient row)
  Rows rhs_rows_;  // TᵀM by rows in the factor's order (row P(v)); inner: column 3j + c as 9j + c
  Eigen::VectorXd inv_d_;             // 1/D of the factorisation P N Pᵀ = L D Lᵀ
  std::vector<int> constraint_rows_;  // P(c) of each constrained vertex c
  std::vector<int> perm_cycles_;      // P's cycles of length > 1, each followed by -1
  bool direct_solve_ = false;         // the factor has the layout the direct path assumes

  void check_gradients(const Eigen::Ref<const MatrixXdR>& g) const;
  void check_targets(const Eigen::Ref<const MatrixXdR>& targets) const;
  template <class Kernel>
  void residual_rows(const Eigen::Ref<const MatrixXdR>& v, Kernel&& kernel) const;
};

}  // namespace facesketch
