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

// left_jacobian(w) for t = ‖w‖ with sin t and cos t already known (the values rotation_exp
// computed for the same w): the same operations, without a second norm and sin/cos.
Eigen::Matrix3d left_jacobian(const Eigen::Vector3d& w, double t, double sin_t, double cos_t) {
  const Eigen::Matrix3d k = skew(w);
  if (t < 1e-6) return Eigen::Matrix3d::Identity() + 0.5 * k + k * k / 6.0;
  return Eigen::Matrix3d::Identity() + (1.0 - cos_t) / (t * t) * k +
         (t - sin_t) / (t * t * t) * k * k;
}

// rotation_exp(omega) (prior/polar_decomposition.cpp: Eigen::AngleAxisd(θ, ω/θ).toRotationMatrix()
// for θ = ‖ω‖ ≥ 1e-12, else I + [ω]×), spelled out so that θ, sin θ and cos θ are kept for the
// left Jacobian. Element-wise arithmetic only, in Eigen's order: the same bits (keep it in step
// with rotation_exp, which prepare() uses for the Gauss–Newton matrix).
void rotation_exp_kept(const Eigen::Vector3d& omega, Eigen::Matrix3d& r, double& theta,
                       double& sin_t, double& cos_t) {
  theta = omega.norm();
  if (theta < 1e-12) {
    Eigen::Matrix3d k;
    k << 0, -omega(2), omega(1), omega(2), 0, -omega(0), -omega(1), omega(0), 0;
    r = Eigen::Matrix3d::Identity() + k;
    sin_t = cos_t = 0.0;  // not used: left_jacobian takes its series below 1e-6
    return;
  }
  const Eigen::Vector3d axis = omega / theta;
  sin_t = std::sin(theta);
  cos_t = std::cos(theta);
  const Eigen::Vector3d sin_axis = sin_t * axis;
  const double c = cos_t;
  const Eigen::Vector3d cos1_axis = (1.0 - c) * axis;
  double tmp = cos1_axis.x() * axis.y();
  r(0, 1) = tmp - sin_axis.z();
  r(1, 0) = tmp + sin_axis.z();
  tmp = cos1_axis.x() * axis.z();
  r(0, 2) = tmp + sin_axis.y();
  r(2, 0) = tmp - sin_axis.y();
  tmp = cos1_axis.y() * axis.z();
  r(1, 2) = tmp - sin_axis.x();
  r(2, 1) = tmp + sin_axis.x();
  r.diagonal() = (cos1_axis.cwiseProduct(axis)).array() + c;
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

void SurfaceSolver::solve_gradients(const Eigen::Ref<const MatrixXdR>& gradients,
                                    const Eigen::Ref<const MatrixXdR>& targets,
                                    MatrixXdR& vertices) const {
  solver_.solve(gradients, targets, vertices);
}

void SurfaceSolver::Workspace::reserve(int nf, int nv, int k) {
  triangle.resize(static_cast<size_t>(nf));
  a.resize(nf, 9);
  e.resize(nf, 9);
  x.resize(nv, 3);
  xn.resize(nv, 3);
  f3.resize(3 * nf);
  f6.resize(6 * nf);
  c.resize(k);
  cn.resize(k);
  step.resize(k);
  g.resize(k);
  g2.resize(k);
  h.resize(k, k);
  hd.resize(k, k);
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
  const MeshIkExamples prepared = prepare(examples);
  return solve(prepared, targets);
}

SurfaceResult SurfaceSolver::solve(const MeshIkExamples& examples,
                                   const Eigen::Ref<const MatrixXdR>& targets) const {
  SurfaceResult res;
  workspace_.use([&](Workspace& ws) { run(examples, nullptr, 0.0, targets, ws, res); });
  return res;
}

void SurfaceSolver::solve(const MeshIkExamples& examples,
                          const Eigen::Ref<const MatrixXdR>& targets, Workspace& ws,
                          SurfaceResult& result) const {
  run(examples, nullptr, 0.0, targets, ws, result);
}

void SurfaceSolver::check_blend(const Eigen::Ref<const MatrixXdR>& cartoon, double beta) const {
  if (!(beta >= 0.0 && beta <= 1.0))
    throw std::invalid_argument("SurfaceSolver: blend weight must be in [0, 1], got " +
                                std::to_string(beta));
  if (cartoon.rows() != solver_.num_triangles() || cartoon.cols() != 9)
    throw std::invalid_argument("SurfaceSolver: cartoon gradients must be #F by 9");
  if (!cartoon.allFinite())
    throw std::invalid_argument("SurfaceSolver: cartoon gradients not finite");
}

SurfaceResult SurfaceSolver::solve_blend(const MeshIkExamples& examples,
                                         const Eigen::Ref<const MatrixXdR>& cartoon, double beta,
                                         const Eigen::Ref<const MatrixXdR>& targets) const {
  check_blend(cartoon, beta);
  SurfaceResult res;
  workspace_.use([&](Workspace& ws) { run(examples, &cartoon, beta, targets, ws, res); });
  return res;
}

void SurfaceSolver::solve_blend(const MeshIkExamples& examples,
                                const Eigen::Ref<const MatrixXdR>& cartoon, double beta,
                                const Eigen::Ref<const MatrixXdR>& targets, Workspace& ws,
                                SurfaceResult& result) const {
  check_blend(cartoon, beta);
  run(examples, &cartoon, beta, targets, ws, result);
}

void SurfaceSolver::run(const MeshIkExamples& ex, const Eigen::Ref<const MatrixXdR>* cartoon,
                        double beta, const Eigen::Ref<const MatrixXdR>& targets, Workspace& ws,
                        SurfaceResult& res) const {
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

  ws.reserve(nf, solver_.num_vertices(), k);
  const double human = 1.0 - beta;
  const double mu = options_.prior_weight * total_area_;
  const Eigen::VectorXd& area = solver_.areas();
  const std::vector<int>& constrained = solver_.constrained();

  // Per-triangle targets A(c) into ws.a, with the rotation and R·S kept for the adjoint (in
  // ws.triangle; ws.f3 and ws.f6 hold the blended features here and the adjoint in descent()).
  auto evaluate = [&](const Eigen::VectorXd& c) {
    const Eigen::VectorXd* lr = &ex.log_rotation0;
    const Eigen::VectorXd* st = &ex.stretch0;
    if (k) {
      ws.f3 = ex.log_rotation0;
      ws.f3.noalias() += ex.d_log_rotation * c;
      ws.f6 = ex.stretch0;
      ws.f6.noalias() += ex.d_stretch * c;
      lr = &ws.f3;
      st = &ws.f6;
    }
    for (int j = 0; j < nf; ++j) {
      Workspace::Triangle& t = ws.triangle[j];
      t.omega = lr->segment<3>(3 * j);
      rotation_exp_kept(t.omega, t.rot, t.theta, t.sin_theta, t.cos_theta);
      const double* sj = st->data() + 6 * j;
      Eigen::Matrix3d sym;  // vector_to_symmetric, inline
      sym << sj[0], sj[1], sj[2], sj[1], sj[3], sj[4], sj[2], sj[4], sj[5];
      t.rs = t.rot * sym;
      Row9 aj = human * (t.rs * tangent_[j]);
      if (cartoon) aj += beta * (Eigen::Map<const Row9>(cartoon->row(j).data()) * tangent_[j]);
      Eigen::Map<Row9>(ws.a.row(j).data()) = aj;
    }
  };
  // E = ‖T x − A‖²_M + w‖C x − S‖² + μ‖c‖², with the residual e = T x − A into ws.e.
  auto energy_of = [&](const MatrixXdR& x, const Eigen::VectorXd& c) {
    solver_.gradient_residual(x, ws.a, ws.e);
    double grad = 0.0;
    for (int j = 0; j < nf; ++j) grad += area(j) * ws.e.row(j).squaredNorm();
    double lm = 0.0;
    for (size_t i = 0; i < constrained.size(); ++i)
      lm += (x.row(constrained[i]) - targets.row(static_cast<Eigen::Index>(i))).squaredNorm();
    return grad + solver_.constraint_weight() * lm + mu * c.squaredNorm();
  };
  // Descent direction −½∂E/∂c = Σ_j area_j ⟨e_j, ∂A_j/∂c⟩ − μc (into ws.g) by the adjoint:
  // ⟨e, skew(J_l δω)·R S T⟩ = ⟨J_lᵀ q, δω⟩ and ⟨e, R S(δs) T⟩ = ⟨p, δs⟩.
  auto descent = [&](const Eigen::VectorXd& c) {
    Eigen::VectorXd& gq = ws.f3;
    Eigen::VectorXd& gp = ws.f6;
    for (int j = 0; j < nf; ++j) {
      const Workspace::Triangle& t = ws.triangle[j];
      const Eigen::Matrix3d ej = Eigen::Map<const Row9>(ws.e.row(j).data());
      const Eigen::Matrix3d q = t.rs * tangent_[j] * ej.transpose();
      const Eigen::Vector3d qv(q(1, 2) - q(2, 1), q(2, 0) - q(0, 2), q(0, 1) - q(1, 0));
      gq.segment<3>(3 * j) =
          human * area(j) *
          (left_jacobian(t.omega, t.theta, t.sin_theta, t.cos_theta).transpose() * qv);
      const Eigen::Matrix3d pm = t.rot.transpose() * ej * tangent_[j];
      gp.segment<6>(6 * j) << pm(0, 0), pm(0, 1) + pm(1, 0), pm(0, 2) + pm(2, 0), pm(1, 1),
          pm(1, 2) + pm(2, 1), pm(2, 2);
      gp.segment<6>(6 * j) *= human * area(j);
    }
    ws.g.noalias() = ex.d_log_rotation.transpose() * gq;
    ws.g2.noalias() = ex.d_stretch.transpose() * gp;
    ws.g = ws.g + ws.g2 - mu * c;
  };

  res.energy.clear();
  res.energy.reserve(static_cast<size_t>(options_.max_iterations) + 1);
  res.iterations = 0;
  res.converged = false;
  // ws.triangle, ws.a and ws.e always describe the point last evaluated. A rejected trial point
  // is followed by another trial or by the end, never by descent(), so the current point's state
  // needs no restoring (the old code re-evaluated it after each rejection, for nothing).
  ws.c.setZero();
  evaluate(ws.c);
  solver_.solve(ws.a, targets, ws.x);
  double energy = energy_of(ws.x, ws.c);
  res.energy.push_back(energy);
  ws.h = human * human * ex.gauss_newton;
  ws.h.diagonal().array() += mu;
  double damping = 1e-6;
  for (int it = 0; it < options_.max_iterations && k > 0; ++it) {
    descent(ws.c);  // at the current point: the last evaluate() and energy_of() were of it
    bool accepted = false;
    for (int attempt = 0; attempt < 10 && !accepted; ++attempt) {
      ws.hd = ws.h;
      ws.hd.diagonal() += damping * ws.h.diagonal().cwiseAbs().cwiseMax(1e-12);
      ws.ldlt.compute(ws.hd);
      ws.step = ws.ldlt.solve(ws.g);
      if (!ws.step.allFinite()) break;
      ws.cn = ws.c + ws.step;
      evaluate(ws.cn);
      solver_.solve(ws.a, targets, ws.xn);
      const double enew = energy_of(ws.xn, ws.cn);
      if (enew <= energy) {
        const double decrease = energy - enew;
        ws.c.swap(ws.cn);
        ws.x.swap(ws.xn);
        energy = enew;
        res.energy.push_back(energy);
        damping = std::max(1e-9, damping / 4.0);
        accepted = true;
        if (decrease <= options_.tolerance * energy) res.converged = true;
      } else {
        damping = std::max(1e-4, damping * 10.0);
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
  res.vertices = ws.x;
  res.coefficients = ws.c;
  double ss = 0.0;
  for (size_t i = 0; i < constrained.size(); ++i)
    ss += (ws.x.row(constrained[i]) - targets.row(static_cast<Eigen::Index>(i))).squaredNorm();
  res.landmark_rms_mm = constrained.empty() ? 0.0 : std::sqrt(ss / constrained.size());
}

}  // namespace facesketch
