// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/landmarks/landmark_estimator.h"

#include "facesketch/error.h"

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace facesketch {
namespace {

constexpr double kMinDepthMm = 1.0;
constexpr double kOverRelaxation = 1.5;

struct Observed {
  std::vector<int> ids;  // landmark indices
  Eigen::MatrixXd uv;    // n × 2
};

// Perspective camera centre minimising the reprojection error of X (model frame) for fixed X:
// a few Gauss–Newton steps on C.
Eigen::Vector3d fit_perspective_centre(const Observed& o, const Eigen::MatrixXd& x,
                                       const Camera& cam, Eigen::Vector3d c) {
  const double f = cam.focal_length_px;
  for (int it = 0; it < 8; ++it) {
    Eigen::Matrix3d jtj = Eigen::Matrix3d::Zero();
    Eigen::Vector3d jtr = Eigen::Vector3d::Zero();
    for (size_t k = 0; k < o.ids.size(); ++k) {
      const Eigen::Vector3d p = x.row(o.ids[k]).transpose();
      const double z = std::max(kMinDepthMm, c.z() - p.z());
      const double ru = cam.principal_point.x() + f * (p.x() - c.x()) / z - o.uv(k, 0);
      const double rv = cam.principal_point.y() - f * (p.y() - c.y()) / z - o.uv(k, 1);
      // d/dC of the projections.
      const Eigen::Vector3d ju(-f / z, 0.0, -f * (p.x() - c.x()) / (z * z));
      const Eigen::Vector3d jv(0.0, f / z, f * (p.y() - c.y()) / (z * z));
      jtj += ju * ju.transpose() + jv * jv.transpose();
      jtr += ju * ru + jv * rv;
    }
    const Eigen::Vector3d step = jtj.ldlt().solve(-jtr);
    if (!step.allFinite()) break;
    c += step;
    if (step.norm() < 1e-9 * (1.0 + c.norm())) break;
  }
  return c;
}

// Parallel camera: u − cx = s·X − s·Cx, v − cy = −s·Y + s·Cy, linear in (s, s·Cx, s·Cy).
void fit_parallel(const Observed& o, const Eigen::MatrixXd& x, const Camera& cam, double& s,
                  Eigen::Vector3d& c) {
  const Eigen::Index n = static_cast<Eigen::Index>(o.ids.size());
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(2 * n, 3);
  Eigen::VectorXd b(2 * n);
  for (Eigen::Index k = 0; k < n; ++k) {
    a(2 * k, 0) = x(o.ids[k], 0);
    a(2 * k, 1) = -1.0;
    b(2 * k) = o.uv(k, 0) - cam.principal_point.x();
    a(2 * k + 1, 0) = -x(o.ids[k], 1);
    a(2 * k + 1, 2) = 1.0;
    b(2 * k + 1) = o.uv(k, 1) - cam.principal_point.y();
  }
  const Eigen::Vector3d sol = a.colPivHouseholderQr().solve(b);
  s = sol(0);
  if (!(s > 1e-9)) s = 1e-9;
  c = Eigen::Vector3d(sol(1) / s, sol(2) / s, 0.0);
}

}  // namespace

LandmarkEstimator::LandmarkEstimator(const Pca& pca) {
  if (pca.dimension() == 0 || pca.dimension() % 3 != 0)
    throw std::invalid_argument("LandmarkEstimator: PCA dimension must be a multiple of 3, got " +
                                std::to_string(pca.dimension()));
  if (pca.num_components() == 0)
    throw std::invalid_argument("LandmarkEstimator: the landmark PCA has no components");
  num_landmarks_ = pca.dimension() / 3;
  mean_ = pca.mean;
  const int d = pca.dimension(), q = pca.num_components();
  sigma2_ml_ = d > q ? std::max(0.0, pca.total_variance - pca.variances.sum()) / (d - q) : 0.0;
  sigma2_ml_ = std::max(sigma2_ml_, 1e-6 * pca.variances(0));
  w_.resize(d, q);
  for (int k = 0; k < q; ++k)
    w_.col(k) =
        pca.components.row(k).transpose() * std::sqrt(std::max(0.0, pca.variances(k) - sigma2_ml_));
}

MatrixXdR LandmarkEstimator::project(const Eigen::Ref<const MatrixXdR>& x, const Camera& cam,
                                     const Eigen::Vector3d& c, double s) {
  if (x.cols() != 3)
    throw std::invalid_argument("LandmarkEstimator::project: points must be #L by 3, got #L by " +
                                std::to_string(x.cols()));
  if (!c.allFinite() || !std::isfinite(s))
    throw std::invalid_argument("LandmarkEstimator::project: camera is not finite");
  MatrixXdR uv(x.rows(), 2);
  for (Eigen::Index i = 0; i < x.rows(); ++i) {
    if (cam.projection == Projection::Perspective) {
      const double z = std::max(kMinDepthMm, c.z() - x(i, 2));
      uv(i, 0) = cam.principal_point.x() + cam.focal_length_px * (x(i, 0) - c.x()) / z;
      uv(i, 1) = cam.principal_point.y() - cam.focal_length_px * (x(i, 1) - c.y()) / z;
    } else {
      uv(i, 0) = cam.principal_point.x() + s * (x(i, 0) - c.x());
      uv(i, 1) = cam.principal_point.y() - s * (x(i, 1) - c.y());
    }
  }
  return uv;
}

LandmarkEstimate LandmarkEstimator::estimate(const Eigen::Ref<const MatrixXdR>& points,
                                             const std::vector<bool>& observed, const Camera& cam,
                                             const LandmarkEstimatorOptions& opt) const {
  const int nl = num_landmarks_;
  if (points.rows() != nl || points.cols() != 2)
    throw std::invalid_argument("LandmarkEstimator: expected " + std::to_string(nl) +
                                " by 2 points, got " + std::to_string(points.rows()) + " by " +
                                std::to_string(points.cols()));
  if (static_cast<int>(observed.size()) != nl)
    throw std::invalid_argument("LandmarkEstimator: expected " + std::to_string(nl) +
                                " observed flags, got " + std::to_string(observed.size()));
  if (cam.width <= 0 || cam.height <= 0)
    throw std::invalid_argument("LandmarkEstimator: image size must be positive, got " +
                                std::to_string(cam.width) + "x" + std::to_string(cam.height));
  if (cam.projection == Projection::Perspective &&
      !(cam.focal_length_px > 0.0 && std::isfinite(cam.focal_length_px)))
    throw std::invalid_argument("LandmarkEstimator: focal length must be > 0 px, got " +
                                std::to_string(cam.focal_length_px));
  if (!cam.principal_point.allFinite())
    throw std::invalid_argument("LandmarkEstimator: principal point is not finite");
  if (opt.max_iterations < 1) throw std::invalid_argument("LandmarkEstimator: max_iterations < 1");
  if (opt.prior_mean.size() != 0 &&
      (opt.prior_mean.size() != mean_.size() || !opt.prior_mean.allFinite()))
    throw std::invalid_argument("LandmarkEstimator: prior mean must have " +
                                std::to_string(mean_.size()) + " finite values, got " +
                                std::to_string(opt.prior_mean.size()));
  const Eigen::VectorXd& mean = opt.prior_mean.size() ? opt.prior_mean : mean_;

  Observed o;
  for (int i = 0; i < nl; ++i)
    if (observed[i]) {
      if (!points.row(i).allFinite())
        throw std::invalid_argument("LandmarkEstimator: landmark " + std::to_string(i) +
                                    " is not finite");
      o.ids.push_back(i);
    }
  const int n = static_cast<int>(o.ids.size());
  if (n < 3)
    throw std::invalid_argument("LandmarkEstimator: need at least 3 placed landmarks, got " +
                                std::to_string(n));
  o.uv.resize(n, 2);
  for (int k = 0; k < n; ++k) o.uv.row(k) = points.row(o.ids[k]);
  {
    const Eigen::RowVector2d centroid = o.uv.colwise().mean();
    const Eigen::MatrixXd centred = o.uv.rowwise() - centroid;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(centred.transpose() * centred / n);
    const double extent = std::sqrt(std::max(0.0, eig.eigenvalues()(1)));
    if (extent < 1e-6)
      throw std::invalid_argument("LandmarkEstimator: all placed landmarks are at the same point");
    if (std::sqrt(std::max(0.0, eig.eigenvalues()(0))) < 1e-3 * extent)
      throw std::invalid_argument("LandmarkEstimator: the placed landmarks are collinear");
  }

  // Observed coordinates of the PPCA: x and y of every placed landmark.
  const int dobs = 2 * n;
  std::vector<int> dims(dobs);
  for (int k = 0; k < n; ++k) {
    dims[2 * k] = 3 * o.ids[k];
    dims[2 * k + 1] = 3 * o.ids[k] + 1;
  }
  const int q = static_cast<int>(w_.cols());
  Eigen::MatrixXd wo(dobs, q);
  Eigen::VectorXd mo(dobs);
  for (int r = 0; r < dobs; ++r) {
    wo.row(r) = w_.row(dims[r]);
    mo(r) = mean(dims[r]);
  }
  const Eigen::MatrixXd wtw = wo.transpose() * wo;

  LandmarkEstimate est;
  Eigen::VectorXd flat = mean;
  auto as_points = [&](const Eigen::VectorXd& v) {
    return Eigen::MatrixXd(Eigen::Map<const MatrixXdR>(v.data(), nl, 3));
  };
  Eigen::MatrixXd x = as_points(flat);
  const bool persp = cam.projection == Projection::Perspective;
  const double f = cam.focal_length_px;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  double s = 1.0;
  // Initial camera from the mean shape: the distance that makes the 2D spread match.
  {
    Eigen::RowVector2d uv_mean = o.uv.colwise().mean();
    Eigen::RowVector3d p_mean = Eigen::RowVector3d::Zero();
    for (int k = 0; k < n; ++k) p_mean += x.row(o.ids[k]);
    p_mean /= n;
    double s2 = 0.0, s3 = 0.0;
    for (int k = 0; k < n; ++k) {
      s2 += (o.uv.row(k) - uv_mean).squaredNorm();
      s3 += (x.row(o.ids[k]).head<2>() - p_mean.head<2>()).squaredNorm();
    }
    const double ratio = std::sqrt(s2 / std::max(s3, 1e-12));  // pixels per mm
    if (persp) {
      const double zbar = f / ratio;
      c = Eigen::Vector3d(p_mean.x() - (uv_mean.x() - cam.principal_point.x()) * zbar / f,
                          p_mean.y() + (uv_mean.y() - cam.principal_point.y()) * zbar / f,
                          p_mean.z() + zbar);
      c = fit_perspective_centre(o, x, cam, c);
    } else {
      fit_parallel(o, x, cam, s, c);
    }
  }
  double sigma2 = sigma2_ml_;
  Eigen::VectorXd fcoef = Eigen::VectorXd::Zero(q);
  double prev = std::numeric_limits<double>::infinity();
  for (int it = 1; it <= opt.max_iterations; ++it) {
    // (1) The paper's x/y update: place every observed landmark on its viewing ray at its depth.
    Eigen::VectorXd xo(dobs);
    for (int k = 0; k < n; ++k) {
      const int i = o.ids[k];
      if (persp) {
        const double z = std::max(kMinDepthMm, c.z() - x(i, 2));
        xo(2 * k) = c.x() + (o.uv(k, 0) - cam.principal_point.x()) * z / f;
        xo(2 * k + 1) = c.y() - (o.uv(k, 1) - cam.principal_point.y()) * z / f;
      } else {
        xo(2 * k) = c.x() + (o.uv(k, 0) - cam.principal_point.x()) / s;
        xo(2 * k + 1) = c.y() - (o.uv(k, 1) - cam.principal_point.y()) / s;
      }
    }
    // (2) PPCA with z and unplaced landmarks missing: E-step for f, M-step for σ².
    const Eigen::MatrixXd m = wtw + sigma2 * Eigen::MatrixXd::Identity(q, q);
    const Eigen::LLT<Eigen::MatrixXd> llt(m);
    const Eigen::VectorXd r = xo - mo;
    // Exact E-step f* = M⁻¹W_oᵀr (the energy and the σ² M-step use it); the iterate is
    // over-relaxed, f ← f + ω(f* − f) with ω = 1.5 after the first iteration, which shortens the
    // slow linear tail of the alternation along the size/distance direction.
    const Eigen::VectorXd fem = llt.solve(wo.transpose() * r);
    const Eigen::MatrixXd minv = llt.solve(Eigen::MatrixXd::Identity(q, q));
    const double resid = (r - wo * fem).squaredNorm();
    const double trace = sigma2 * (wtw * minv).trace();
    // Negative log-likelihood of the observed coordinates under the PPCA (Woodbury forms).
    const Eigen::MatrixXd lm = llt.matrixL();
    const double logdet_m = 2.0 * lm.diagonal().array().log().sum();
    const double logdet_c = (dobs - q) * std::log(sigma2) + logdet_m;
    const double quad = (r.squaredNorm() - r.dot(wo * fem)) / sigma2;
    const double energy = 0.5 * (dobs * std::log(2.0 * M_PI) + logdet_c + quad);
    est.energy.push_back(energy);
    sigma2 = std::max(sigma2_ml_, (resid + trace) / dobs);
    fcoef += (it > 1 ? kOverRelaxation : 1.0) * (fem - fcoef);
    flat = mean + w_ * fcoef;
    x = as_points(flat);
    // (3) Camera for the new 3D landmarks.
    if (persp) {
      c = fit_perspective_centre(o, x, cam, c);
    } else {
      fit_parallel(o, x, cam, s, c);
    }
    est.iterations = it;
    if (std::abs(prev - energy) < opt.tolerance * (1.0 + std::abs(energy))) {
      est.converged = true;
      break;
    }
    prev = energy;
  }
  // The placed landmarks keep the x, y of their viewing rays (the paper's x/y update) at the
  // PPCA depth; z and the unplaced landmarks come from the PPCA.
  for (int k = 0; k < n; ++k) {
    const int i = o.ids[k];
    if (persp) {
      const double z = std::max(kMinDepthMm, c.z() - x(i, 2));
      x(i, 0) = c.x() + (o.uv(k, 0) - cam.principal_point.x()) * z / f;
      x(i, 1) = c.y() - (o.uv(k, 1) - cam.principal_point.y()) * z / f;
    } else {
      x(i, 0) = c.x() + (o.uv(k, 0) - cam.principal_point.x()) / s;
      x(i, 1) = c.y() - (o.uv(k, 1) - cam.principal_point.y()) / s;
    }
  }
  flat = Eigen::Map<const Eigen::VectorXd>(MatrixXdR(x).data(), 3 * nl);
  est.landmarks = Eigen::Map<const MatrixXdR>(flat.data(), nl, 3);
  if (!est.landmarks.allFinite() || !c.allFinite() || !std::isfinite(sigma2))
    throw Error("LandmarkEstimator: the estimation diverged (check the camera: focal length " +
                std::to_string(cam.focal_length_px) + " px)");
  // Landmarks that cannot be a face seen from the front (e.g. y pointing up instead of down,
  // mirrored or normalised coordinates) end with the camera behind the face or an absurd size.
  {
    const Eigen::VectorXd& m = mean;
    const MatrixXdR mp = Eigen::Map<const MatrixXdR>(m.data(), nl, 3);
    const double r_est = std::sqrt((est.landmarks.rowwise() - est.landmarks.colwise().mean()).squaredNorm() / nl);
    const double r_mean = std::sqrt((mp.rowwise() - mp.colwise().mean()).squaredNorm() / nl);
    const bool behind = persp && c.z() - est.landmarks.col(2).maxCoeff() < 10.0 * kMinDepthMm;
    if (behind || !(r_est > 0.5 * r_mean && r_est < 2.0 * r_mean))
      throw std::invalid_argument(
          "the landmarks do not fit a face seen from the front (" +
          std::string(behind ? "the camera would be behind the face"
                             : "the face would be " + std::to_string(r_est / r_mean) +
                                   " times the average size") +
          "); check that the points are in pixels with y pointing down, in landmarks83 order");
  }
  est.coefficients = fcoef;
  est.camera_centre = c;
  est.parallel_scale = persp ? 0.0 : s;
  est.sigma2 = sigma2;
  const MatrixXdR proj = project(est.landmarks, cam, c, s);
  double ss = 0.0;
  for (int k = 0; k < n; ++k) ss += (proj.row(o.ids[k]) - o.uv.row(k)).squaredNorm();
  est.reprojection_rms_px = std::sqrt(ss / n);
  return est;
}

}  // namespace facesketch
