// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/registration/sparse_spd_solver.h"

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "facesketch/error.h"

namespace facesketch {

SparseSpdSolver::SparseSpdSolver(int row_count, int n,
                                 const Eigen::Ref<const Eigen::VectorXi>& rows,
                                 const Eigen::Ref<const Eigen::VectorXi>& cols,
                                 const Eigen::Ref<const Eigen::VectorXd>& values) {
  if (n < 1 || row_count < 0)
    throw std::invalid_argument("sparse solve: the matrix must have at least one column");
  if (rows.size() != cols.size() || rows.size() != values.size())
    throw std::invalid_argument("sparse solve: rows, cols and values differ in length");
  if (!values.allFinite()) throw std::invalid_argument("sparse solve: values must be finite");
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(static_cast<size_t>(values.size()));
  for (Eigen::Index k = 0; k < values.size(); ++k) {
    if (rows[k] < 0 || rows[k] >= row_count || cols[k] < 0 || cols[k] >= n)
      throw std::invalid_argument("sparse solve: entry " + std::to_string(k) + " (" +
                                  std::to_string(rows[k]) + ", " + std::to_string(cols[k]) +
                                  ") is outside " + std::to_string(row_count) + " by " +
                                  std::to_string(n));
    trip.emplace_back(rows[k], cols[k], values[k]);
  }
  Eigen::SparseMatrix<double> m(row_count, n);
  m.setFromTriplets(trip.begin(), trip.end());
  Eigen::SparseMatrix<double> id(n, n);
  id.setIdentity();
  // 0 · I keeps every diagonal entry in the pattern, so diag(d) only changes values
  mtm_ = Eigen::SparseMatrix<double>(m.transpose() * m) + 0.0 * id;
  mtm_.makeCompressed();
  diag_pos_.resize(n);
  for (int j = 0; j < n; ++j) {
    diag_pos_[j] = -1;
    for (int p = mtm_.outerIndexPtr()[j]; p < mtm_.outerIndexPtr()[j + 1]; ++p)
      if (mtm_.innerIndexPtr()[p] == j) diag_pos_[j] = p;
    if (diag_pos_[j] < 0) throw Error("sparse solve: lost a diagonal entry");
  }
  work_ = mtm_;
  ldlt_.analyzePattern(work_);
}

void SparseSpdSolver::factorize(double stiffness,
                                const Eigen::Ref<const Eigen::VectorXd>& diagonal) {
  if (!std::isfinite(stiffness) || stiffness < 0)
    throw std::invalid_argument("sparse solve: stiffness must be finite and >= 0, got " +
                                std::to_string(stiffness));
  if (diagonal.size() != mtm_.rows())
    throw std::invalid_argument("sparse solve: diagonal has " + std::to_string(diagonal.size()) +
                                " entries, the matrix is " + std::to_string(mtm_.rows()));
  if (!diagonal.allFinite() || (diagonal.size() && diagonal.minCoeff() < 0))
    throw std::invalid_argument("sparse solve: diagonal must be finite and >= 0");
  factored_ = false;
  const Eigen::Index nnz = mtm_.nonZeros();
  for (Eigen::Index p = 0; p < nnz; ++p) work_.valuePtr()[p] = stiffness * mtm_.valuePtr()[p];
  for (Eigen::Index j = 0; j < diagonal.size(); ++j) work_.valuePtr()[diag_pos_[j]] += diagonal[j];
  ldlt_.factorize(work_);
  if (ldlt_.info() != Eigen::Success)
    throw Error("sparse solve: the matrix is not positive definite");
  // a pivot at rounding level of the largest one: singular (e.g. MᵀM alone, constant null space)
  const auto& d = ldlt_.vectorD();
  if (!d.allFinite() || (d.size() && d.minCoeff() <= 1e-13 * d.cwiseAbs().maxCoeff()))
    throw Error("sparse solve: the matrix is not positive definite");
  factored_ = true;
}

MatrixXdR SparseSpdSolver::solve(const Eigen::Ref<const MatrixXdR>& rhs) const {
  if (!factored_) throw Error("sparse solve: no factorisation (call factorize first)");
  if (rhs.rows() != mtm_.rows())
    throw std::invalid_argument("sparse solve: right-hand side has " + std::to_string(rhs.rows()) +
                                " rows, the matrix is " + std::to_string(mtm_.rows()));
  if (!rhs.allFinite()) throw std::invalid_argument("sparse solve: right-hand side not finite");
  const Eigen::MatrixXd b = rhs;
  Eigen::MatrixXd x = ldlt_.solve(b);
  if (ldlt_.info() != Eigen::Success) throw Error("sparse solve: the solve failed");
  return x;
}

MatrixXdR SparseSpdSolver::normal_product(const Eigen::Ref<const MatrixXdR>& x) const {
  if (x.rows() != mtm_.rows())
    throw std::invalid_argument("sparse solve: X has " + std::to_string(x.rows()) +
                                " rows, the matrix is " + std::to_string(mtm_.rows()));
  const Eigen::MatrixXd xc = x;
  return Eigen::MatrixXd(mtm_ * xc);
}

}  // namespace facesketch
