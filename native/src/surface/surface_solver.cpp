// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/surface/surface_solver.h"

#include <Eigen/Dense>
#include <cmath>
#include <stdexcept>
#include <string>

#include "facesketch/error.h"
#include "facesketch/prior/polar_decomposition.h"

namespace facesketch {
namespace {

Eigen::Matrix3d skew(const Eigen::Vector3d& w) {
  Eigen::Matrix3d k;
  k << 0, -w(2), w(1), w(2), 0, -w(0), -w(1), w(0), 0;
  return k;
}

// Left Jacobian of SO(3): exp(ω + δ) ≈ exp(J_l(ω)·δ)·exp(ω).
Eigen::Matrix3d left_jacobian(const Eigen::Vector3d& w) {
  const double t = w.norm();
  const Eigen::Matrix3d k = skew(w);
  if (t < 1e-6) return Eigen::Matrix3d::Identity() + 0.5 * k + k * k / 6.0;
  return Eigen::Matrix3d::Identity() + (1.0 - std::cos(t)) / (t * t) * k +
         (t - std::sin(t)) / (t * t * t) * k * k;
}

using Row9 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

}  // namespace

SurfaceSolver::SurfaceSolver(const Eigen::Ref<const MatrixXdR>& rest,
                             const Eigen::Ref<const MatrixXiR>& triangles,
                             const std::vector<int>& constrained,
                             const SurfaceSolverOptions& options)
    : options_(options), solver_(rest, triangles, constrained, options.constraint_weight) {
  if (!(options.prior_weight >= 0.0) || options.max_iterations < 0 || !(options.tolerance >= 0.0))
    throw std::invalid_argument(
        "SurfaceSolver: bad options (prior_weight >= 0, max_iterations >= 0)");
  tangent_.resize(triangles.rows());
  for (Eigen::Index j = 0; j < triangles.rows(); ++j) {
    const Eigen::Vector3d p = rest.row(triangles(j, 0)).transpose();
    Eigen::Matrix<double, 3, 2> e;
    e.col(0) = rest.row(triangles(j, 1)).transpose() - p;
    e.col(1) = rest.row(triangles(j, 2)).transpose() - p;
    tangent_[j] = e * (e.transpose() * e).inverse() * e.transpose();
  }
  total_area_ = solver_.areas().sum();
}

MatrixXdR SurfaceSolver::solve_gradients(const Eigen::Ref<const MatrixXdR>& gradients,
                                         const Eigen::Ref<const MatrixXdR>& targets) const {
  return solver_.solve(gradients, targets);
}

MeshIkExamples SurfaceSolver::prepare(const EigenSurfaces& ex) const {
  const int nf = solver_.num_triangles();
  if (ex.log_rotation.rows() < 1 || ex.stretch.rows() != ex.log_rotation.rows() ||
      ex.log_rotation.cols() != 3 * nf || ex.stretch.cols() != 6 * nf)
    throw std::invalid_argument(
        "SurfaceSolver::prepare: need K+1 rows of 3·#F log-rotations and "
        "6·#F stretches for #F = " +
        std::to_string(nf));
  if (!ex.log_rotation.allFinite() || !ex.stretch.allFinite())
    throw std::invalid_argument("SurfaceSolver::prepare: examples are not finite");
  const int k = static_cast<int>(ex.log_rotation.rows()) - 1;
  MeshIkExamples p;
  p.log_rotation0 = ex.log_rotation.row(0).transpose();
  p.stretch0 = ex.stretch.row(0).transpose();
  p.d_log_rotation = (ex.log_rotation.bottomRows(k).rowwise() - ex.log_rotation.row(0)).transpose();
  p.d_stretch = (ex.stretch.bottomRows(k).rowwise() - ex.stretch.row(0)).transpose();
  p.gauss_newton = Eigen::MatrixXd::Zero(k, k);
  if (k == 0) return p;
  // Jacobian J = dA/dc at c = 0 (9·#F by K), then JᵀMJ − BᵀN⁻¹B with B = TᵀM·J.
  Eigen::MatrixXd jac(9 * nf, k);
  for (int j = 0; j < nf; ++j) {
    const Eigen::Vector3d w = p.log_rotation0.segment<3>(3 * j);
    const Eigen::Matrix3d r = rotation_exp(w);
    const Eigen::Matrix3d rs = r * vector_to_symmetric(p.stretch0.segment<6>(6 * j));
    const Eigen::Matrix3d jl = left_jacobian(w);
    for (int i = 0; i < k; ++i) {
      const Eigen::Vector3d dw = p.d_log_rotation.block<3, 1>(3 * j, i);
      const Eigen::Matrix<double, 6, 1> dsv = p.d_stretch.block<6, 1>(6 * j, i);
      const Row9 d = (skew(jl * dw) * rs + r * vector_to_symmetric(dsv)) * tangent_[j];
      Eigen::Map<Row9>(jac.col(i).data() + 9 * j) = d;
    }
  }
  Eigen::MatrixXd bt(3 * nf, 3 * k);
  for (int i = 0; i < k; ++i)
    for (int r = 0; r < 3; ++r) {
      double* dst = bt.col(3 * i + r).data();
      const double* src = jac.col(i).data() + 3 * r;
      for (int j = 0; j < nf; ++j, dst += 3, src += 9) {
        dst[0] = src[0];
        dst[1] = src[1];
        dst[2] = src[2];
      }
    }
  const Eigen::MatrixXd z = solver_.half_solve(solver_.weighted_transpose() * bt);
  const Eigen::VectorXd& area = solver_.areas();
  for (int j = 0; j < nf; ++j) jac.middleRows(9 * j, 9) *= std::sqrt(area(j));
  p.gauss_newton = jac.transpose() * jac;
  for (int i = 0; i < k; ++i)
    for (int l = 0; l <= i; ++l) {
      double v = 0.0;
      for (int r = 0; r < 3; ++r) v += z.col(3 * i + r).dot(z.col(3 * l + r));
      p.gauss_newton(i, l) -= v;
      if (l != i) p.gauss_newton(l, i) -= v;
    }
  return p;
}

SurfaceResult SurfaceSolver::solve(const EigenSurfaces& examples,
                                   const Eigen::Ref<const MatrixXdR>& targets) const {
  return run(prepare(examples), nullptr, 0.0, targets);
}

SurfaceResult SurfaceSolver::solve(const MeshIkExamples& examples,
                                   const Eigen::Ref<const MatrixXdR>& targets) const {
  return run(examples, nullptr, 0.0, targets);
}

SurfaceResult SurfaceSolver::solve_blend(const MeshIkExamples& examples,
                                         const Eigen::Ref<const MatrixXdR>& cartoon, double beta,
                                         const Eigen::Ref<const MatrixXdR>& targets) const {
  if (!(beta >= 0.0 && beta <= 1.0))
    throw std::invalid_argument("SurfaceSolver: blend weight must be in [0, 1], got " +
                                std::to_string(beta));
  if (cartoon.rows() != solver_.num_triangles() || cartoon.cols() != 9)
    throw std::invalid_argument("SurfaceSolver: cartoon gradients must be #F by 9");
  if (!cartoon.allFinite())
    throw std::invalid_argument("SurfaceSolver: cartoon gradients not finite");
  const MatrixXdR c = cartoon;
  return run(examples, &c, beta, targets);
}

SurfaceResult SurfaceSolver::run(const MeshIkExamples& ex, const MatrixXdR* cartoon, double beta,
                                 const Eigen::Ref<const MatrixXdR>& targets) const {
  const int nf = solver_.num_triangles();
  const int k = ex.count();
  if (ex.log_rotation0.size() != 3 * nf || ex.stretch0.size() != 6 * nf ||
      ex.d_log_rotation.rows() != 3 * nf || ex.d_stretch.rows() != 6 * nf ||
      ex.d_stretch.cols() != k || ex.gauss_newton.rows() != k || ex.gauss_newton.cols() != k)
    throw std::invalid_argument("SurfaceSolver: examples were not prepared for this solver (#F = " +
                                std::to_string(nf) + ")");
  if (targets.rows() != static_cast<Eigen::Index>(solver_.constrained().size()) ||
      targets.cols() != 3)
    throw std::invalid_argument("SurfaceSolver: expected " +
                                std::to_string(solver_.constrained().size()) +
                                " by 3 landmark targets, got " + std::to_string(targets.rows()) +
                                " by " + std::to_string(targets.cols()));
  if (!targets.allFinite())
    throw std::invalid_argument("SurfaceSolver: landmark targets are not finite");

  const double human = 1.0 - beta;
  const double mu = options_.prior_weight * total_area_;
  const Eigen::VectorXd& area = solver_.areas();

  // Per-triangle targets A(c) (#F by 9) with the rotation and R·S kept for the adjoint.
  std::vector<Eigen::Matrix3d> rot(nf), rs(nf);
  std::vector<Eigen::Vector3d> omega(nf);
  auto evaluate = [&](const Eigen::VectorXd& c, MatrixXdR& a) {
    const Eigen::VectorXd lr =
        k ? Eigen::VectorXd(ex.log_rotation0 + ex.d_log_rotation * c) : ex.log_rotation0;
    const Eigen::VectorXd st = k ? Eigen::VectorXd(ex.stretch0 + ex.d_stretch * c) : ex.stretch0;
    a.resize(nf, 9);
    for (int j = 0; j < nf; ++j) {
      omega[j] = lr.segment<3>(3 * j);
      rot[j] = rotation_exp(omega[j]);
      rs[j] = rot[j] * vector_to_symmetric(st.segment<6>(6 * j));
      Row9 aj = human * (rs[j] * tangent_[j]);
      if (cartoon) aj += beta * (Eigen::Map<const Row9>(cartoon->row(j).data()) * tangent_[j]);
      Eigen::Map<Row9>(a.row(j).data()) = aj;
    }
  };
  // E = ‖T x − A‖²_M + w‖C x − S‖² + μ‖c‖² and the residual e = T x − A.
  auto energy_of = [&](const MatrixXdR& x, const MatrixXdR& a, const Eigen::VectorXd& c,
                       MatrixXdR& e) {
    e = solver_.apply_gradient(x) - a;
    double grad = 0.0;
    for (int j = 0; j < nf; ++j) grad += area(j) * e.row(j).squaredNorm();
    double lm = 0.0;
    for (size_t i = 0; i < solver_.constrained().size(); ++i)
      lm += (x.row(solver_.constrained()[i]) - targets.row(static_cast<Eigen::Index>(i)))
                .squaredNorm();
    return grad + solver_.constraint_weight() * lm + mu * c.squaredNorm();
  };
  // Descent direction −½∂E/∂c = Σ_j area_j ⟨e_j, ∂A_j/∂c⟩ − μc by the adjoint:
  // ⟨e, skew(J_l δω)·R S T⟩ = ⟨J_lᵀ q, δω⟩ and ⟨e, R S(δs) T⟩ = ⟨p, δs⟩.
  auto descent = [&](const MatrixXdR& e, const Eigen::VectorXd& c) {
    Eigen::VectorXd gq(3 * nf), gp(6 * nf);
    for (int j = 0; j < nf; ++j) {
      const Eigen::Matrix3d ej = Eigen::Map<const Row9>(e.row(j).data());
      const Eigen::Matrix3d q = rs[j] * tangent_[j] * ej.transpose();
      const Eigen::Vector3d qv(q(1, 2) - q(2, 1), q(2, 0) - q(0, 2), q(0, 1) - q(1, 0));
      gq.segment<3>(3 * j) = human * area(j) * (left_jacobian(omega[j]).transpose() * qv);
      const Eigen::Matrix3d pm = rot[j].transpose() * ej * tangent_[j];
      gp.segment<6>(6 * j) << pm(0, 0), pm(0, 1) + pm(1, 0), pm(0, 2) + pm(2, 0), pm(1, 1),
          pm(1, 2) + pm(2, 1), pm(2, 2);
      gp.segment<6>(6 * j) *= human * area(j);
    }
    return Eigen::VectorXd(ex.d_log_rotation.transpose() * gq + ex.d_stretch.transpose() * gp -
                           mu * c);
  };

  SurfaceResult res;
  Eigen::VectorXd c = Eigen::VectorXd::Zero(k);
  MatrixXdR a, e;
  evaluate(c, a);
  MatrixXdR x = solver_.solve(a, targets);
  double energy = energy_of(x, a, c, e);
  res.energy.push_back(energy);
  Eigen::MatrixXd h = human * human * ex.gauss_newton;
  h.diagonal().array() += mu;
  double damping = 1e-6;
  for (int it = 0; it < options_.max_iterations && k > 0; ++it) {
    const Eigen::VectorXd g = descent(e, c);
    bool accepted = false;
    for (int attempt = 0; attempt < 10 && !accepted; ++attempt) {
      Eigen::MatrixXd hd = h;
      hd.diagonal() += damping * h.diagonal().cwiseAbs().cwiseMax(1e-12);
      const Eigen::VectorXd step = hd.ldlt().solve(g);
      if (!step.allFinite()) break;
      const Eigen::VectorXd cn = c + step;
      MatrixXdR an, en;
      evaluate(cn, an);
      const MatrixXdR xn = solver_.solve(an, targets);
      const double enew = energy_of(xn, an, cn, en);
      if (enew <= energy) {
        const double decrease = energy - enew;
        c = cn;
        x = xn;
        a = std::move(an);
        e = std::move(en);
        energy = enew;
        res.energy.push_back(energy);
        damping = std::max(1e-9, damping / 4.0);
        accepted = true;
        if (decrease <= options_.tolerance * energy) res.converged = true;
      } else {
        damping = std::max(1e-4, damping * 10.0);
        evaluate(c, a);  // restore the per-triangle state of the current point for descent()
      }
    }
    res.iterations = it + 1;
    if (!accepted) {
      res.converged = true;  // no descent step left: a (local) minimum
      break;
    }
    if (res.converged) break;
  }
  if (k == 0) res.converged = true;
  res.vertices = x;
  res.coefficients = c;
  double ss = 0.0;
  for (size_t i = 0; i < solver_.constrained().size(); ++i)
    ss +=
        (x.row(solver_.constrained()[i]) - targets.row(static_cast<Eigen::Index>(i))).squaredNorm();
  res.landmark_rms_mm =
      solver_.constrained().empty() ? 0.0 : std::sqrt(ss / solver_.constrained().size());
  return res;
}

}  // namespace facesketch
