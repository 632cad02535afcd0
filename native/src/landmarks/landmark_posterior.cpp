// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/landmarks/landmark_posterior.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "facesketch/error.h"

namespace facesketch {
namespace {

constexpr double kMinDepthMm = 1.0;  // as in the estimator's projection

}  // namespace

void projection_jacobians(const Eigen::Ref<const MatrixXdR>& x, const std::vector<bool>& observed,
                          const Camera& cam, const Eigen::Vector3d& c, double s,
                          Eigen::MatrixXd& jx, Eigen::MatrixXd& jc) {
  const Eigen::Index nl = x.rows();
  if (x.cols() != 3)
    throw std::invalid_argument("projection_jacobians: landmarks must be #L by 3, got #L by " +
                                std::to_string(x.cols()));
  if (static_cast<Eigen::Index>(observed.size()) != nl)
    throw std::invalid_argument("projection_jacobians: expected " + std::to_string(nl) +
                                " observed flags, got " + std::to_string(observed.size()));
  if (!x.allFinite() || !c.allFinite() || !std::isfinite(s))
    throw std::invalid_argument("projection_jacobians: landmarks or camera not finite");
  const Eigen::Index n = std::count(observed.begin(), observed.end(), true);
  jx.setZero(2 * n, 3 * nl);
  jc.setZero(2 * n, 3);
  const bool persp = cam.projection == Projection::Perspective;
  const double f = cam.focal_length_px;
  Eigen::Index k = 0;
  for (Eigen::Index i = 0; i < nl; ++i) {
    if (!observed[static_cast<size_t>(i)]) continue;
    const Eigen::Index ru = 2 * k, rv = 2 * k + 1;
    if (persp) {
      const double zraw = c.z() - x(i, 2);
      const bool clamped = zraw < kMinDepthMm;
      const double z = clamped ? kMinDepthMm : zraw;
      const double dx = x(i, 0) - c.x(), dy = x(i, 1) - c.y();
      // u = cx + f·dx/z, v = cy − f·dy/z, z = Cz − Z: ∂z/∂Z = −1, ∂z/∂Cz = 1.
      const double dudz = clamped ? 0.0 : -f * dx / (z * z);  // ∂u/∂z
      const double dvdz = clamped ? 0.0 : f * dy / (z * z);   // ∂v/∂z
      jx(ru, 3 * i) = f / z;
      jx(ru, 3 * i + 2) = -dudz;
      jx(rv, 3 * i + 1) = -f / z;
      jx(rv, 3 * i + 2) = -dvdz;
      jc(ru, 0) = -f / z;
      jc(ru, 2) = dudz;
      jc(rv, 1) = f / z;
      jc(rv, 2) = dvdz;
    } else {
      jx(ru, 3 * i) = s;
      jx(rv, 3 * i + 1) = -s;
      jc(ru, 0) = x(i, 0) - c.x();
      jc(ru, 1) = -s;
      jc(rv, 0) = -(x(i, 1) - c.y());
      jc(rv, 2) = s;
    }
    ++k;
  }
}

LandmarkPosterior landmark_posterior(const Eigen::Ref<const Eigen::MatrixXd>& w, double sigma2,
                                     const Eigen::Ref<const MatrixXdR>& x,
                                     const std::vector<bool>& observed, const Camera& cam,
                                     const Eigen::Vector3d& centre, double parallel_scale,
                                     const LandmarkPosteriorOptions& opt) {
  const Eigen::Index d = w.rows(), q = w.cols();
  if (x.rows() * 3 != d || x.cols() != 3)
    throw std::invalid_argument("landmark_posterior: landmarks must be " + std::to_string(d / 3) +
                                " by 3, got " + std::to_string(x.rows()) + " by " +
                                std::to_string(x.cols()));
  if (q == 0 || !w.allFinite())
    throw std::invalid_argument("landmark_posterior: W must have finite columns");
  if (!(sigma2 > 0.0) || !std::isfinite(sigma2))
    throw std::invalid_argument("landmark_posterior: σ² must be > 0, got " +
                                std::to_string(sigma2));
  if (!(opt.pixel_noise_px > 0.0) || !std::isfinite(opt.pixel_noise_px))
    throw std::invalid_argument("landmark_posterior: pixel noise must be > 0 px, got " +
                                std::to_string(opt.pixel_noise_px));
  if (!(opt.camera_prior_std > 0.0))
    throw std::invalid_argument("landmark_posterior: camera prior std must be > 0, got " +
                                std::to_string(opt.camera_prior_std));
  if (cam.projection == Projection::Perspective && !(cam.focal_length_px > 0.0))
    throw std::invalid_argument("landmark_posterior: focal length must be > 0 px, got " +
                                std::to_string(cam.focal_length_px));
  Eigen::MatrixXd jx, jc;
  projection_jacobians(x, observed, cam, centre, parallel_scale, jx, jc);
  const Eigen::Index m2 = jx.rows();

  // The precision is P⁻¹ + J_xᵀ N J_x = D − V Vᵀ with
  //   D = I/σ² + J_xᵀJ_x/σ_px²   (block diagonal, 3 by 3 blocks: the rows of placed landmark k
  //                               touch only its own 3 columns of J_x),
  //   V = [W R, (J_xᵀJ_c) S]     (d by #K + 3),  R Rᵀ = M⁻¹/σ²  (P⁻¹ = (I − W M⁻¹ Wᵀ)/σ², the
  //                               Woodbury form, M = WᵀW + σ² I),  S Sᵀ = G⁺/σ_px²,
  // so Σ_x = D⁻¹ + D⁻¹V K⁻¹ VᵀD⁻¹ with K = I − VᵀD⁻¹V (#K + 3 square; positive definite exactly
  // when the precision is). That costs O(#L (#K + 3)²) + d²(#K + 3) rather than the O(d³) of
  // forming and inverting the dense d by d precision.
  Eigen::MatrixXd mmat = w.transpose() * w;
  mmat.diagonal().array() += sigma2;
  const Eigen::LLT<Eigen::MatrixXd> mllt(mmat);
  if (mllt.info() != Eigen::Success) throw Error("landmark_posterior: M is not positive definite");
  // R = L⁻ᵀ/σ for M = L Lᵀ: R Rᵀ = (L Lᵀ)⁻¹/σ².
  const Eigen::MatrixXd r =
      mllt.matrixU().solve(Eigen::MatrixXd::Identity(q, q)) / std::sqrt(sigma2);

  LandmarkPosterior out;
  out.placed = static_cast<int>(m2 / 2);
  const Eigen::Index nl = d / 3;
  const Eigen::Index extra = m2 > 0 ? 3 : 0;
  Eigen::MatrixXd v(d, q + extra);
  v.leftCols(q).noalias() = w * r;
  std::vector<Eigen::Matrix3d> dinv(static_cast<size_t>(nl),
                                    Eigen::Matrix3d::Identity() * sigma2);  // σ² I: not placed
  if (m2 > 0) {
    // N = (I − J_c (λ I + J_cᵀ J_c)⁺ J_cᵀ)/σ_px², λ = σ_px²/τ² (0 for a flat prior).
    const double s2 = opt.pixel_noise_px * opt.pixel_noise_px;
    const double lambda =
        std::isinf(opt.camera_prior_std) ? 0.0 : s2 / (opt.camera_prior_std * opt.camera_prior_std);
    Eigen::Matrix3d g = jc.transpose() * jc;
    g.diagonal().array() += lambda;
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(g);
    const double top = eig.eigenvalues().maxCoeff();
    Eigen::Vector3d root = Eigen::Vector3d::Zero();  // √(G⁺/σ_px²) in G's eigenbasis
    for (int i = 0; i < 3; ++i)
      if (eig.eigenvalues()(i) > 1e-12 * top) root(i) = 1.0 / std::sqrt(eig.eigenvalues()(i) * s2);
    const Eigen::Matrix3d smat = eig.eigenvectors() * root.asDiagonal();
    Eigen::Index k = 0;
    for (Eigen::Index i = 0; i < nl; ++i) {
      v.block<3, 3>(3 * i, q).setZero();
      if (!observed[static_cast<size_t>(i)]) continue;
      const Eigen::Matrix<double, 2, 3> bx = jx.block<2, 3>(2 * k, 3 * i);
      const Eigen::Matrix<double, 2, 3> bc = jc.block<2, 3>(2 * k, 0);
      Eigen::Matrix3d blk = bx.transpose() * bx / s2;
      blk.diagonal().array() += 1.0 / sigma2;
      dinv[static_cast<size_t>(i)] = blk.inverse();  // 3 by 3, positive definite
      v.block<3, 3>(3 * i, q).noalias() = bx.transpose() * bc * smat;
      ++k;
    }
  }
  Eigen::MatrixXd dinv_v(d, q + extra);
  for (Eigen::Index i = 0; i < nl; ++i)
    dinv_v.middleRows<3>(3 * i).noalias() = dinv[static_cast<size_t>(i)] * v.middleRows<3>(3 * i);
  Eigen::MatrixXd kmat = -(v.transpose() * dinv_v);
  kmat.diagonal().array() += 1.0;
  kmat = 0.5 * (kmat + kmat.transpose());
  const Eigen::LLT<Eigen::MatrixXd> kllt(kmat);
  if (kllt.info() != Eigen::Success)
    throw Error("landmark_posterior: the posterior precision is not positive definite");
  out.covariance.noalias() = dinv_v * kllt.solve(dinv_v.transpose());
  for (Eigen::Index i = 0; i < nl; ++i)
    out.covariance.block<3, 3>(3 * i, 3 * i) += dinv[static_cast<size_t>(i)];
  out.covariance = 0.5 * (out.covariance + out.covariance.transpose());
  if (opt.latent_covariance) {
    // Σ_f = σ² M⁻¹ + M⁻¹Wᵀ Σ_x W M⁻¹.
    const Eigen::MatrixXd minv_wt = mllt.solve(w.transpose());  // q by d
    out.latent_covariance = sigma2 * mllt.solve(Eigen::MatrixXd::Identity(q, q));
    out.latent_covariance.noalias() += minv_wt * out.covariance * minv_wt.transpose();
    out.latent_covariance = 0.5 * (out.latent_covariance + out.latent_covariance.transpose());
  }
  out.std_mm.resize(x.rows(), 3);
  for (Eigen::Index i = 0; i < d; ++i)
    out.std_mm(i / 3, i % 3) = std::sqrt(std::max(0.0, out.covariance(i, i)));
  return out;
}

LandmarkPosterior landmark_posterior(const LandmarkEstimator& estimator,
                                     const LandmarkEstimate& estimate,
                                     const std::vector<bool>& observed, const Camera& camera,
                                     const LandmarkPosteriorOptions& options) {
  return landmark_posterior(estimator.loadings(), estimate.sigma2, estimate.landmarks, observed,
                            camera, estimate.camera_centre, estimate.parallel_scale, options);
}

}  // namespace facesketch
