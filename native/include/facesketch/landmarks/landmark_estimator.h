// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/QR>
#include <vector>

#include "facesketch/landmarks/camera.h"
#include "facesketch/prior/pca.h"
#include "facesketch/shared_workspace.h"
#include "facesketch/types.h"

namespace facesketch {

struct LandmarkEstimatorOptions {
  int max_iterations = 200;
  double tolerance = 1e-4;  ///< stop when the energy changes by less than tolerance·(1 + |E|)
  /// Mean of the landmark prior (3·#L), e.g. the chosen gender × ethnicity group's mean
  /// landmarks; empty: the PCA mean. The PCA's components (the covariance) are kept.
  Eigen::VectorXd prior_mean;
};

/// The 3D landmarks estimated from one sketch.
struct LandmarkEstimate {
  MatrixXdR landmarks;            ///< #L by 3, mm, model frame
  Eigen::VectorXd coefficients;   ///< PPCA latent f (#K)
  Eigen::Vector3d camera_centre;  ///< C in the model frame (perspective); (Cx, Cy, 0) for parallel
  double parallel_scale = 0.0;    ///< s, pixels per mm (parallel only)
  double sigma2 = 0.0;            ///< PPCA noise variance σ² at convergence (mm²)
  double reprojection_rms_px = 0.0;  ///< over the observed landmarks
  int iterations = 0;
  bool converged = false;
  std::vector<double> energy;  ///< negative PPCA log-likelihood of the observations per iteration
};

/// 3D facial landmarks from 2D sketch landmarks (paper section 5).
///
/// The model frame's landmarks x are PPCA-distributed (Tipping & Bishop): x = μ + W f + ε with
/// f ~ N(0, I), ε ~ N(0, σ²I), W = U_q (Λ_q − σ²_ML I)^½ from the landmark PCA α_LM. Starting from
/// the mean landmarks, each iteration (1) moves x, y of every placed landmark so that it projects
/// onto its 2D point at its current depth — the paper's update x ← x − α_x·z/d, y ← y − α_y·z/d,
/// which it reaches in one step — (2) treats z (and every coordinate of unplaced landmarks) as
/// missing and re-estimates f by the PPCA E-step, σ² by the M-step (floored at σ²_ML), and so all
/// 3D coordinates, and (3) re-fits the camera centre (perspective: Gauss–Newton on C; parallel:
/// linear least squares on s and C), which is how the unknown scale and position of the sketch
/// in the image are estimated together with the depth. (Scaling the face about the camera
/// centre changes no projection, so the absolute size comes from the prior alone: expect the
/// size error of the prior, a few per cent.) The E-step is over-relaxed (ω = 1.5), which shortens
/// the slow linear tail of the alternation along that size/distance direction. It stops when the
/// negative log-likelihood of the observations changes by less than the tolerance, or at the
/// iteration cap. The placed landmarks finally keep the x, y of their viewing rays at the PPCA
/// depth (reprojection error 0 for them); unplaced ones are the PPCA's prediction.
///
/// Construct once per model (precomputes W); estimate() takes about 2–3 ms for 83 landmarks.
///
/// Memory: the estimate() that takes a Workspace and a result allocates nothing once both have
/// been through one estimate with the same number of placed landmarks (and max_iterations no
/// larger than before). Thread safety: the estimator is immutable after construction; a
/// Workspace (and a result) must be used by one call at a time, so give each thread its own. The
/// estimate() without one uses the estimator's internal workspace when it is free, a private one
/// otherwise (see SharedWorkspace): it is safe to call concurrently, and allocates only its
/// result when uncontended. Results are bit-identical either way.
class LandmarkEstimator {
 public:
  /// Per-estimate scratch memory (a few kB), sized by the first estimate that uses it.
  class Workspace {
   public:
    Workspace() = default;

   private:
    friend class LandmarkEstimator;
    std::vector<int> ids, dims;        // placed landmarks; their x, y coordinates in the PPCA
    Eigen::MatrixXd uv, centred, cov;  // placed 2D points (n by 2)
    Eigen::MatrixXd wo, wtw, m, minv;  // W of the observed coordinates, WᵀW, M, M⁻¹
    Eigen::VectorXd mo, flat, xo, r, wtr, fem, wf, fcoef;
    Eigen::LLT<Eigen::MatrixXd> llt;
    Eigen::MatrixXd a;  // the parallel camera's least squares
    Eigen::VectorXd b;
    Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr;
    MatrixXdR mean_points, projected;
    Eigen::RowVectorXd centroid, mean_centroid;
  };

  /// landmark_pca: PCA of #L·3 coordinates (x0 y0 z0 x1 ...). Throws std::invalid_argument if its
  /// dimension is not a multiple of 3 or it has no components.
  explicit LandmarkEstimator(const Pca& landmark_pca);

  /// points: #L by 2 pixels; observed: #L flags (false = not placed, the point is ignored).
  /// Throws std::invalid_argument for wrong sizes, non-finite placed points, fewer than 3 placed
  /// landmarks, placed landmarks that are all identical or collinear, a bad camera (size ≤ 0,
  /// perspective focal length ≤ 0).
  LandmarkEstimate estimate(const Eigen::Ref<const MatrixXdR>& points,
                            const std::vector<bool>& observed, const Camera& camera,
                            const LandmarkEstimatorOptions& options = {}) const;
  /// The same into `result` with the caller's workspace: no allocation after the first call.
  /// On an exception `result` is left unspecified.
  void estimate(const Eigen::Ref<const MatrixXdR>& points, const std::vector<bool>& observed,
                const Camera& camera, const LandmarkEstimatorOptions& options, Workspace& workspace,
                LandmarkEstimate& result) const;

  /// Project #L by 3 model-frame points with a camera (centre C or parallel scale s): #L by 2.
  static MatrixXdR project(const Eigen::Ref<const MatrixXdR>& points, const Camera& camera,
                           const Eigen::Vector3d& centre, double parallel_scale);

  int num_landmarks() const { return num_landmarks_; }
  double sigma2_ml() const { return sigma2_ml_; }
  /// The PPCA loadings W = U_q (Λ_q − σ²_ML I)^½: 3·#L by #K (landmark_posterior.h uses them).
  const Eigen::MatrixXd& loadings() const { return w_; }

 private:
  static void project_into(const Eigen::Ref<const MatrixXdR>& points, const Camera& camera,
                           const Eigen::Vector3d& centre, double parallel_scale, MatrixXdR& uv);

  int num_landmarks_ = 0;
  Eigen::VectorXd mean_;
  Eigen::MatrixXd w_;  // D × q
  double sigma2_ml_ = 0.0;
  SharedWorkspace<Workspace> workspace_;  // for the estimate() without a Workspace
};

}  // namespace facesketch
