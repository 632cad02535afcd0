// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/surface/deformation_gradient_solver.h"

#include <Eigen/Dense>
#include <cmath>
#include <stdexcept>
#include <string>

#include "facesketch/error.h"

namespace facesketch {
namespace {

// The rows of a compressed column-major matrix (counting sort over the columns in ascending
// order, so each row's entries come out in ascending column order); row i goes to row
// perm[i] when perm is given, and column j is stored as column(j).
template <class Rows, class Column>
Rows rows_of(const Eigen::SparseMatrix<double>& a, const int* perm, Column column) {
  Rows r;
  const Eigen::Index rows = a.rows();
  r.outer.assign(static_cast<size_t>(rows) + 1, 0);
  const int* outer = a.outerIndexPtr();
  const int* inner = a.innerIndexPtr();
  const double* value = a.valuePtr();
  const Eigen::Index nnz = a.nonZeros();
  auto dest = [&](int i) { return perm ? perm[i] : i; };
  for (Eigen::Index p = 0; p < nnz; ++p) ++r.outer[static_cast<size_t>(dest(inner[p])) + 1];
  for (Eigen::Index i = 0; i < rows; ++i) r.outer[i + 1] += r.outer[i];
  r.inner.resize(static_cast<size_t>(nnz));
  r.value.resize(static_cast<size_t>(nnz));
  std::vector<int> next(r.outer.begin(), r.outer.end() - 1);
  for (Eigen::Index j = 0; j < a.outerSize(); ++j)
    for (int p = outer[j]; p < outer[j + 1]; ++p) {
      const int q = next[dest(inner[p])]++;
      r.inner[q] = column(static_cast<int>(j));
      r.value[q] = value[p];
    }
  return r;
}

}  // namespace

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

  // The allocation-free solve path. T by rows: the row-major copy keeps each row's entries in
  // ascending vertex order, the order in which the column-major product T·x accumulates them.
  op_.makeCompressed();
  op_t_m_.makeCompressed();
  op_rows_ = rows_of<Rows>(op_, nullptr, [](int v) { return v; });
  inv_d_ = ldlt_.vectorD().cwiseInverse();  // 1/d_i, as SimplicialLDLT::solve applies D⁻¹
  const auto& factor = ldlt_.matrixL().nestedExpression();
  const auto& perm = ldlt_.permutationP().indices();
  direct_solve_ = factor.isCompressed() && factor.rows() == num_vertices_ &&
                  (perm.size() == 0 || perm.size() == num_vertices_);
  for (Eigen::Index i = 0; direct_solve_ && i < factor.outerSize(); ++i)
    for (Eigen::SparseMatrix<double>::InnerIterator it(factor, i); it; ++it)
      if (it.index() <= i) direct_solve_ = false;  // unit L is stored strictly below the diagonal
  // TᵀM by rows in the factor's order: the right-hand side is gathered straight into P·rhs,
  // column 3j + c read at 9j + c of the #F by 9 gradients.
  if (direct_solve_) {
    rhs_rows_ = rows_of<Rows>(op_t_m_, perm.size() ? perm.data() : nullptr,
                              [](int col) { return 9 * (col / 3) + col % 3; });
    for (int v : constrained_) constraint_rows_.push_back(perm.size() ? perm(v) : v);
  }
  // The inverse permutation x[j] = z[P(j)] is applied in place along its cycles.
  if (perm.size() != 0) {
    std::vector<char> seen(num_vertices_, 0);
    for (int s = 0; s < num_vertices_; ++s) {
      if (seen[s] || perm(s) == s) continue;
      for (int j = s; !seen[j]; j = perm(j)) {
        seen[j] = 1;
        perm_cycles_.push_back(j);
      }
      perm_cycles_.push_back(-1);
    }
  }
}

void DeformationGradientSolver::check_gradients(const Eigen::Ref<const MatrixXdR>& g) const {
  if (g.rows() != area_.size() || g.cols() != 9)
    throw std::invalid_argument("DeformationGradientSolver: gradients must be " +
                                std::to_string(area_.size()) + " by 9, got " +
                                std::to_string(g.rows()) + " by " + std::to_string(g.cols()));
}

void DeformationGradientSolver::check_targets(const Eigen::Ref<const MatrixXdR>& targets) const {
  if (constrained_.empty()) return;
  if (targets.rows() != static_cast<Eigen::Index>(constrained_.size()) || targets.cols() != 3)
    throw std::invalid_argument("DeformationGradientSolver: expected " +
                                std::to_string(constrained_.size()) + " by 3 targets, got " +
                                std::to_string(targets.rows()) + " by " +
                                std::to_string(targets.cols()));
  if (!targets.allFinite())
    throw std::invalid_argument("DeformationGradientSolver: targets are not finite");
}

Eigen::MatrixXd DeformationGradientSolver::gradient_rhs(
    const Eigen::Ref<const MatrixXdR>& g) const {
  check_gradients(g);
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
  MatrixXdR x;
  solve(gradients, targets, x);
  return x;
}

// The operations of SimplicialLDLT::solve(TᵀM·B + w·Sᵀ targets) on the rows of `x` (#V by 3,
// the three coordinates of a vertex side by side), each result built from the same products and
// subtractions in the same order:
//   z = P·rhs    the right-hand side is gathered straight into the permuted rows;
//   z = L⁻¹z     unit lower; z = D⁻¹z; z = L⁻ᵀz; x = Pᵀz (in place, cycle by cycle).
void DeformationGradientSolver::solve(const Eigen::Ref<const MatrixXdR>& g,
                                      const Eigen::Ref<const MatrixXdR>& targets,
                                      MatrixXdR& x) const {
  check_gradients(g);
  check_targets(targets);
  if (!direct_solve_) {  // a factor layout the direct path does not know: Eigen's solve
    Eigen::MatrixXd rhs = gradient_rhs(g);
    for (size_t i = 0; i < constrained_.size(); ++i)
      rhs.row(constrained_[i]) += weight_ * targets.row(static_cast<Eigen::Index>(i));
    x = solve_normal(rhs);
    return;
  }
  const int n = num_vertices_;
  x.resize(n, 3);
  double* const z = x.data();

  // z = P·rhs, rhs = TᵀM·B + w·Sᵀtargets with B[3j + c, r] = A_j[r, c]: row P(v) gathers the
  // entries of TᵀM's row v in ascending column order, as the column-major product accumulates.
  {
    const int* outer = rhs_rows_.outer.data();
    const int* offset = rhs_rows_.inner.data();
    const double* value = rhs_rows_.value.data();
    const double* a = g.data();
    const Eigen::Index stride = g.outerStride();
    for (int i = 0; i < n; ++i) {
      double s0 = 0.0, s1 = 0.0, s2 = 0.0;
      for (int p = outer[i]; p < outer[i + 1]; ++p) {
        const double* b =
            stride == 9 ? a + offset[p] : a + (offset[p] / 9) * stride + offset[p] % 9;
        const double w = value[p];
        s0 += w * b[0];
        s1 += w * b[3];
        s2 += w * b[6];
      }
      z[3 * i] = s0;
      z[3 * i + 1] = s1;
      z[3 * i + 2] = s2;
    }
    for (size_t i = 0; i < constrained_.size(); ++i) {
      double* zr = z + 3 * constraint_rows_[i];
      for (int r = 0; r < 3; ++r) zr[r] += weight_ * targets(static_cast<Eigen::Index>(i), r);
    }
  }

  const auto& factor = ldlt_.matrixL().nestedExpression();
  const int* lo = factor.outerIndexPtr();
  const int* li = factor.innerIndexPtr();
  const double* lv = factor.valuePtr();
  for (int i = 0; i < n; ++i) {  // z = L⁻¹z by columns, skipping zero entries like Eigen
    double* zi = z + 3 * i;
    if (zi[0] != 0.0 && zi[1] != 0.0 && zi[2] != 0.0) {
      const double t0 = zi[0], t1 = zi[1], t2 = zi[2];
      for (int p = lo[i]; p < lo[i + 1]; ++p) {
        double* zr = z + 3 * li[p];
        const double l = lv[p];
        zr[0] -= t0 * l;
        zr[1] -= t1 * l;
        zr[2] -= t2 * l;
      }
    } else {
      for (int c = 0; c < 3; ++c) {
        const double t = zi[c];
        if (t != 0.0)
          for (int p = lo[i]; p < lo[i + 1]; ++p) z[3 * li[p] + c] -= t * lv[p];
      }
    }
  }
  for (int i = 0; i < n; ++i) {  // z = D⁻¹z
    const double d = inv_d_(i);
    z[3 * i] = d * z[3 * i];
    z[3 * i + 1] = d * z[3 * i + 1];
    z[3 * i + 2] = d * z[3 * i + 2];
  }
  for (int i = n - 1; i >= 0; --i) {  // z = L⁻ᵀz
    double t0 = z[3 * i], t1 = z[3 * i + 1], t2 = z[3 * i + 2];
    for (int p = lo[i]; p < lo[i + 1]; ++p) {
      const double* zr = z + 3 * li[p];
      const double l = lv[p];
      t0 -= l * zr[0];
      t1 -= l * zr[1];
      t2 -= l * zr[2];
    }
    z[3 * i] = t0;
    z[3 * i + 1] = t1;
    z[3 * i + 2] = t2;
  }
  // x[j] = z[P(j)]: along each cycle j0 → P(j0) → ..., every row takes its successor's.
  for (size_t s = 0; s < perm_cycles_.size(); ++s) {
    const int j0 = perm_cycles_[s];
    const double h0 = z[3 * j0], h1 = z[3 * j0 + 1], h2 = z[3 * j0 + 2];
    int j = j0;
    for (; perm_cycles_[s + 1] >= 0; ++s) {
      const int next = perm_cycles_[s + 1];
      z[3 * j] = z[3 * next];
      z[3 * j + 1] = z[3 * next + 1];
      z[3 * j + 2] = z[3 * next + 2];
      j = next;
    }
    z[3 * j] = h0;
    z[3 * j + 1] = h1;
    z[3 * j + 2] = h2;
    ++s;  // the cycle's -1
  }
  if (!x.allFinite()) throw Error("DeformationGradientSolver: solve failed");
}

// T x row by row: out(j, 3r + c) = Σ_v T[3j + c, v]·x(v, r), summed in ascending v from 0 as the
// column-major product op_ * x does; kernel(j, c, s) receives the three sums s[r].
template <class Kernel>
void DeformationGradientSolver::residual_rows(const Eigen::Ref<const MatrixXdR>& v,
                                              Kernel&& kernel) const {
  if (v.rows() != num_vertices_ || v.cols() != 3)
    throw std::invalid_argument("DeformationGradientSolver: vertices must be #V by 3");
  const int* outer = op_rows_.outer.data();
  const int* inner = op_rows_.inner.data();
  const double* value = op_rows_.value.data();
  const Eigen::Index nf = area_.size();
  for (Eigen::Index j = 0; j < nf; ++j)
    for (int c = 0; c < 3; ++c) {
      const Eigen::Index r = 3 * j + c;
      double s[3] = {0.0, 0.0, 0.0};
      for (int p = outer[r]; p < outer[r + 1]; ++p) {
        const double* xv = v.row(inner[p]).data();
        const double w = value[p];
        s[0] += w * xv[0];
        s[1] += w * xv[1];
        s[2] += w * xv[2];
      }
      kernel(j, c, s);
    }
}

MatrixXdR DeformationGradientSolver::apply_gradient(const Eigen::Ref<const MatrixXdR>& v) const {
  MatrixXdR out(area_.size(), 9);
  residual_rows(v, [&](Eigen::Index j, int c, const double* s) {
    for (int r = 0; r < 3; ++r) out(j, 3 * r + c) = s[r];
  });
  return out;
}

void DeformationGradientSolver::gradient_residual(const Eigen::Ref<const MatrixXdR>& v,
                                                  const Eigen::Ref<const MatrixXdR>& a,
                                                  MatrixXdR& e) const {
  check_gradients(a);
  e.resize(area_.size(), 9);
  residual_rows(v, [&](Eigen::Index j, int c, const double* s) {
    for (int r = 0; r < 3; ++r) e(j, 3 * r + c) = s[r] - a(j, 3 * r + c);
  });
}

}  // namespace facesketch
