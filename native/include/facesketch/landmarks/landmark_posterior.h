// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <limits>
#include <vector>

#include "facesketch/landmarks/camera.h"
#include "facesketch/landmarks/landmark_estimator.h"
#include "facesketch/types.h"

namespace facesketch {

struct LandmarkPosteriorOptions {
  /// σ_px: the standard deviation of each placed 2D coordinate (pixels), > 0.
  double pixel_noise_px = 1.0;
  /// τ: the standard deviation of the Gaussian prior on the camera parameters c about the
  /// estimate (perspective: the centre C, mm; parallel: s in px/mm and Cx, Cy in mm). Infinity
  /// (the default): a flat prior, i.e. the camera is unknown and marginalised out exactly.
  double camera_prior_std = std::numeric_limits<double>::infinity();
  /// Also compute the latent covariance Σ_f (#K by #K; off by default: the runtime needs only
  /// Σ_x, and Σ_f costs two more #K by 3·#L by 3·#L products).
  bool latent_covariance = false;
};

/// The Gaussian posterior of the 3D landmarks given the placed 2D landmarks.
struct LandmarkPosterior {
  Eigen::MatrixXd covariance;         ///< Σ_x: 3·#L by 3·#L, mm², coordinates x0 y0 z0 x1 ...
  Eigen::MatrixXd latent_covariance;  ///< Σ_f: #K by #K, of the PPCA latent f (empty unless
                                      ///< LandmarkPosteriorOptions::latent_covariance)
  MatrixXdR std_mm;                   ///< #L by 3: √diag Σ_x per landmark and axis (mm)
  int placed = 0;                     ///< the number of placed landmarks used
};

/// The projection's Jacobians at the landmarks x (#L by 3, mm) and camera c, over the placed
/// landmarks k (in order): jx (2n by 3·#L) = ∂(u_k, v_k)/∂x, jc (2n by 3) = ∂(u_k, v_k)/∂c, with
/// c = (Cx, Cy, Cz) for a perspective camera (u = cx + f·(X − Cx)/z, v = cy − f·(Y − Cy)/z,
/// z = Cz − Z clamped at 1 mm as in the estimator) and c = (s, Cx, Cy) for a parallel one
/// (u = cx + s·(X − Cx), v = cy − s·(Y − Cy)). Throws std::invalid_argument on bad sizes.
void projection_jacobians(const Eigen::Ref<const MatrixXdR>& landmarks,
                          const std::vector<bool>& observed, const Camera& camera,
                          const Eigen::Vector3d& centre, double parallel_scale, Eigen::MatrixXd& jx,
                          Eigen::MatrixXd& jc);

/// The posterior covariance of the 3D landmarks of one estimate (paper section 5's PPCA model,
/// linearised at the estimate; issue 14 item 5).
///
/// Model: the latent f ~ N(0, I_K), x = μ + W f + ε with ε ~ N(0, σ² I) (the PPCA of the
/// landmark estimator, W: 3·#L by #K, σ² its noise variance at convergence), the camera
/// c ~ N(ĉ, τ² I_3), and each placed landmark's pixels u_k = π_k(x, c) + η_k with
/// η_k ~ N(0, σ_px² I_2). With π linearised at the estimate (x̂, ĉ), u ≈ J_x x + J_c c + const
/// (projection_jacobians), the posterior is Gaussian with
///
///   Σ_x = (P⁻¹ + J_xᵀ N J_x)⁻¹,   P = W Wᵀ + σ² I,   N = (σ_px² I + τ² J_c J_cᵀ)⁻¹,
///
/// where P⁻¹ = (I − W M⁻¹ Wᵀ)/σ² (Woodbury, M = WᵀW + σ² I) and, for the flat camera prior
/// τ = ∞, N = (I − J_c (J_cᵀ J_c)⁺ J_cᵀ)/σ_px²: the image directions a change of camera explains
/// carry no information. This is the information form of the latent posterior
/// Σ_f = (I + (J_x W)ᵀ Ψ⁻¹ (J_x W))⁻¹ with Ψ = N⁻¹ + σ² J_x J_xᵀ; Σ_f is returned as
/// Σ_f = σ² M⁻¹ + M⁻¹ Wᵀ Σ_x W M⁻¹ (f depends on u only through x). Scaling the face about the
/// camera centre changes no projection, so the size uncertainty along that direction is the
/// prior's. With no placed landmark Σ_x = P and Σ_f = I.
///
/// w: 3·#L by #K; sigma2 > 0 (mm²); landmarks: #L by 3 (the linearisation point, mm);
/// observed: #L flags; centre, parallel_scale: the estimated camera. Throws
/// std::invalid_argument on bad sizes, σ² ≤ 0, σ_px ≤ 0 or τ ≤ 0 / NaN.
///
/// Cost: the precision is a block-diagonal matrix minus a rank #K + 3 term (the source says how),
/// so Σ_x is formed by Woodbury in O(#L (#K + 3)²) + (3·#L)²(#K + 3) operations. Measured on the
/// paper model (83 landmarks, #K = 17, Release, one thread, median of 21 calls through the Python
/// binding): 0.3 ms, 0.5 ms on a busy machine (the first version, dense products and a 249 by
/// 249 inverse: 5.5 ms).
/// latent_covariance adds two #K by 3·#L by 3·#L products: only on request. Compute it on a full
/// reconstruction, not on each live re-solve.
LandmarkPosterior landmark_posterior(const Eigen::Ref<const Eigen::MatrixXd>& w, double sigma2,
                                     const Eigen::Ref<const MatrixXdR>& landmarks,
                                     const std::vector<bool>& observed, const Camera& camera,
                                     const Eigen::Vector3d& centre, double parallel_scale,
                                     const LandmarkPosteriorOptions& options = {});

/// The same for an estimate of `estimator` (its W, the estimate's σ², landmarks and camera).
LandmarkPosterior landmark_posterior(const LandmarkEstimator& estimator,
                                     const LandmarkEstimate& estimate,
                                     const std::vector<bool>& observed, const Camera& camera,
                                     const LandmarkPosteriorOptions& options = {});

}  // namespace facesketch
