// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include "facesketch/types.h"

namespace facesketch {

/// Sparse symmetric positive-definite solves of the normal equations
///
///     (s MᵀM + diag(d)) X = B
///
/// for one sparse matrix M (#R by n) and many stiffnesses s ≥ 0 and diagonals d (n): the
/// system of the non-rigid ICP (facesketch.core.nonrigid.nonrigid_fit, M the source's graph
/// Laplacian, d the closest-point and landmark weights). MᵀM and the fill-reducing ordering
/// (Eigen SimplicialLDLT, AMD) are computed once; each factorize() re-uses them, and each
/// factorisation serves any number of right-hand sides.
class SparseSpdSolver {
 public:
  /// M from triplets (`rows`, `cols`, `values`, each of length K; duplicates are summed),
  /// of size `row_count` by `n`. Throws std::invalid_argument on mismatched lengths, an index
  /// out of range, non-finite values or n < 1.
  SparseSpdSolver(int row_count, int n, const Eigen::Ref<const Eigen::VectorXi>& rows,
                  const Eigen::Ref<const Eigen::VectorXi>& cols,
                  const Eigen::Ref<const Eigen::VectorXd>& values);

  /// Factor s MᵀM + diag(d) (`diagonal`: n). Throws std::invalid_argument on a negative or
  /// non-finite s or d, or d of the wrong length; facesketch::Error if the matrix is not
  /// positive definite (a pivot ≤ 1e-13 of the largest: e.g. d = 0 where MᵀM is singular).
  void factorize(double stiffness, const Eigen::Ref<const Eigen::VectorXd>& diagonal);

  /// X (n by k) for B (`rhs`, n by k) with the last factorisation. Throws Error before the
  /// first factorize(), std::invalid_argument on a wrong row count or non-finite B.
  MatrixXdR solve(const Eigen::Ref<const MatrixXdR>& rhs) const;

  /// MᵀM X for X (n by k): the right-hand side's smoothness term s MᵀM X₀.
  MatrixXdR normal_product(const Eigen::Ref<const MatrixXdR>& x) const;

  int size() const { return static_cast<int>(mtm_.rows()); }

 private:
  Eigen::SparseMatrix<double> mtm_;   // MᵀM with explicit (possibly zero) diagonal entries
  Eigen::VectorXi diag_pos_;          // index of (i, i) in mtm_'s value array
  Eigen::SparseMatrix<double> work_;  // s MᵀM + diag(d), same pattern
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt_;
  bool factored_ = false;
};

}  // namespace facesketch
