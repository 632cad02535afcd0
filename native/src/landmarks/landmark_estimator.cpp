// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/landmarks/landmark_estimator.h"

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "facesketch/error.h"

namespace facesketch {
namespace {

constexpr double kMinDepthMm = 1.0;
constexpr double kOverRelaxation = 1.5;

// Perspective camera centre minimising the reprojection error of X (model frame, x: #L by 3) for
// fixed X: a few Gauss–Newton steps on C over the placed landmarks ids (2D points uv).
Eigen::Vector3d fit_perspective_centre(const std::vector<int>& ids, const Eigen::MatrixXd& uv,
                                       const Eigen::Ref<const MatrixXdR>& x, const Camera& cam,
                                       Eigen::Vector3d c) {
  const double f = cam.focal_length_px;
  for (int it = 0; it < 8; ++it) {
    // JᵀJ += ju·juᵀ + jv·jvᵀ and Jᵀr += ju·ru + jv·rv with ju = (a0, 0, a2), jv = (0, b1, b2),
    // entry by entry as Eigen evaluates them (each entry of an outer product ju(j)·ju(i), the
    // two products summed, then added): the same bits with the work of the structural zeros left
    // out where that is exact (0·0 added to a square) and JᵀJ's upper triangle mirrored (both
    // triangles get identical increments).
    double j00 = 0.0, j11 = 0.0, j22 = 0.0, j01 = 0.0, j02 = 0.0, j12 = 0.0;
    double r0 = 0.0, r1 = 0.0, r2 = 0.0;
    for (size_t k = 0; k < ids.size(); ++k) {
      const double* p = x.row(ids[k]).data();
      const double z = std::max(kMinDepthMm, c.z() - p[2]);
      const double fdx = f * (p[0] - c.x()), fdy = f * (p[1] - c.y());
      const double ru = cam.principal_point.x() + fdx / z - uv(k, 0);
      const double rv = cam.principal_point.y() - fdy / z - uv(k, 1);
      // d/dC of the projections: ju = (−f/z, 0, −f·dx/z²), jv = (0, f/z, f·dy/z²); (−f)/z is
      // −(f/z) and (−f·dx)/z² is −(f·dx/z²) exactly.
      const double b1 = f / z, a0 = -b1;
      const double zz = z * z;
      const double a2 = -(fdx / zz), b2 = fdy / zz;
      j00 += a0 * a0;
      j11 += b1 * b1;
      j22 += a2 * a2 + b2 * b2;
      j01 += 0.0 * a0 + b1 * 0.0;
      j02 += a2 * a0 + b2 * 0.0;
      j12 += a2 * 0.0 + b2 * b1;
      r0 += a0 * ru + 0.0 * rv;
      r1 += 0.0 * ru + b1 * rv;
      r2 += a2 * ru + b2 * rv;
    }
    Eigen::Matrix3d jtj;
    jtj << j00, j01, j02, j01, j11, j12, j02, j12, j22;
    const Eigen::Vector3d jtr(r0, r1, r2);
    const Eigen::Vector3d step = jtj.ldlt().solve(-jtr);
    if (!step.allFinite()) break;
    c += step;
    if (step.norm() < 1e-9 * (1.0 + c.norm())) break;
  }
  return c;
}

// Parallel camera: u − cx = s·X − s·Cx, v − cy = −s·Y + s·Cy, linear in (s, s·Cx, s·Cy): the
// least-squares solution of a.colPivHouseholderQr().solve(b), with a, b and the factorisation in
// preallocated storage.
void fit_parallel(const std::vector<int>& ids, const Eigen::MatrixXd& uv,
                  const Eigen::Ref<const MatrixXdR>& x, const Camera& cam, double& s,
                  Eigen::Vector3d& c, Eigen::MatrixXd& a, Eigen::VectorXd& b,
                  Eigen::ColPivHouseholderQR<Eigen::MatrixXd>& qr) {
  const Eigen::Index n = static_cast<Eigen::Index>(ids.size());
  a.setZero(2 * n, 3);
  b.resize(2 * n);
  for (Eigen::Index k = 0; k < n; ++k) {
    a(2 * k, 0) = x(ids[k], 0);
    a(2 * k, 1) = -1.0;
    b(2 * k) = uv(k, 0) - cam.principal_point.x();
    a(2 * k + 1, 0) = -x(ids[k], 1);
    a(2 * k + 1, 2) = 1.0;
    b(2 * k + 1) = uv(k, 1) - cam.principal_point.y();
  }
  qr.compute(a);
  // ColPivHouseholderQR::_solve_impl step by step, in place on b. Qᵀb applies the reflectors
  // H_k = I − τ_k v_k v_kᵀ (v_k = [1; essential_k]) for k = 0, 1, ... with the arithmetic of
  // MatrixBase::applyHouseholderOnTheLeft — w = v_kᵀb, b −= (τ_k v_k)·w — but without the
  // temporary τ_k·essential_k that Eigen's lazy outer product allocates.
  Eigen::Vector3d sol;
  const Eigen::Index nz = qr.nonzeroPivots();
  if (nz == 0) {
    sol.setZero();
  } else {
    const Eigen::MatrixXd& v = qr.matrixQR();
    const Eigen::Index rows = v.rows();
    for (Eigen::Index k = 0; k < nz; ++k) {
      const Eigen::Index len = rows - k;
      const double tau = qr.hCoeffs()(k);
      if (len == 1) {
        b(k) *= 1.0 - tau;
      } else if (tau != 0.0) {
        double w = 0.0;
        w += 1.0 * v.col(k).tail(len - 1).dot(b.segment(k + 1, len - 1));
        w += b(k);
        b(k) -= tau * w;
        for (Eigen::Index i = k + 1; i < rows; ++i) b(i) -= (tau * v(i, k)) * w;
      }
    }
    v.topLeftCorner(nz, nz).triangularView<Eigen::Upper>().solveInPlace(b.topRows(nz));
    for (Eigen::Index i = 0; i < nz; ++i)
      sol.row(qr.colsPermutation().indices().coeff(i)) = b.row(i);
    for (Eigen::Index i = nz; i < 3; ++i)
      sol.row(qr.colsPermutation().indices().coeff(i)).setZero();
  }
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
  MatrixXdR uv;
  project_into(x, cam, c, s, uv);
  return uv;
}

void LandmarkEstimator::project_into(const Eigen::Ref<const MatrixXdR>& x, const Camera& cam,
                                     const Eigen::Vector3d& c, double s, MatrixXdR& uv) {
  uv.resize(x.rows(), 2);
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
}

LandmarkEstimate LandmarkEstimator::estimate(const Eigen::Ref<const MatrixXdR>& points,
                                             const std::vector<bool>& observed, const Camera& cam,
                                             const LandmarkEstimatorOptions& opt) const {
  LandmarkEstimate est;
  workspace_.use([&](Workspace& ws) { estimate(points, observed, cam, opt, ws, est); });
  return est;
}

void LandmarkEstimator::estimate(const Eigen::Ref<const MatrixXdR>& points,
                                 const std::vector<bool>& observed, const Camera& cam,
                                 const LandmarkEstimatorOptions& opt, Workspace& ws,
                                 LandmarkEstimate& est) const {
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

  std::vector<int>& ids = ws.ids;
  ids.clear();
  ids.reserve(static_cast<size_t>(nl));
  for (int i = 0; i < nl; ++i)
    if (observed[i]) {
      if (!points.row(i).allFinite())
        throw std::invalid_argument("LandmarkEstimator: landmark " + std::to_string(i) +
                                    " is not finite");
      ids.push_back(i);
    }
  const int n = static_cast<int>(ids.size());
  if (n < 3)
    throw std::invalid_argument("LandmarkEstimator: need at least 3 placed landmarks, got " +
                                std::to_string(n));
  Eigen::MatrixXd& uv = ws.uv;
  uv.resize(n, 2);
  for (int k = 0; k < n; ++k) uv.row(k) = points.row(ids[k]);
  {
    const Eigen::RowVector2d centroid = uv.colwise().mean();
    ws.centred = uv.rowwise() - centroid;
    ws.cov.noalias() = ws.centred.transpose() * ws.centred;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(ws.cov / n);
    const double extent = std::sqrt(std::max(0.0, eig.eigenvalues()(1)));
    if (extent < 1e-6)
      throw std::invalid_argument("LandmarkEstimator: all placed landmarks are at the same point");
    if (std::sqrt(std::max(0.0, eig.eigenvalues()(0))) < 1e-3 * extent)
      throw std::invalid_argument("LandmarkEstimator: the placed landmarks are collinear");
  }

  // Observed coordinates of the PPCA: x and y of every placed landmark.
  const int dobs = 2 * n;
  ws.dims.resize(static_cast<size_t>(dobs));
  for (int k = 0; k < n; ++k) {
    ws.dims[2 * k] = 3 * ids[k];
    ws.dims[2 * k + 1] = 3 * ids[k] + 1;
  }
  const int q = static_cast<int>(w_.cols());
  Eigen::MatrixXd& wo = ws.wo;
  Eigen::VectorXd& mo = ws.mo;
  wo.resize(dobs, q);
  mo.resize(dobs);
  for (int r = 0; r < dobs; ++r) {
    wo.row(r) = w_.row(ws.dims[r]);
    mo(r) = mean(ws.dims[r]);
  }
  Eigen::MatrixXd& wtw = ws.wtw;
  wtw.noalias() = wo.transpose() * wo;

  est.energy.clear();
  est.energy.reserve(static_cast<size_t>(opt.max_iterations));
  est.iterations = 0;
  est.converged = false;
  // The 3D landmarks, #L by 3 row-major over the PPCA vector `flat` (x0 y0 z0 x1 ...).
  Eigen::VectorXd& flat = ws.flat;
  flat = mean;
  Eigen::Map<MatrixXdR> x(flat.data(), nl, 3);
  const bool persp = cam.projection == Projection::Perspective;
  const double f = cam.focal_length_px;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  double s = 1.0;
  auto fit_camera = [&] {
    if (persp) {
      c = fit_perspective_centre(ids, uv, x, cam, c);
    } else {
      fit_parallel(ids, uv, x, cam, s, c, ws.a, ws.b, ws.qr);
    }
  };
  // Initial camera from the mean shape: the distance that makes the 2D spread match.
  {
    Eigen::RowVector2d uv_mean = uv.colwise().mean();
    Eigen::RowVector3d p_mean = Eigen::RowVector3d::Zero();
    for (int k = 0; k < n; ++k) p_mean += x.row(ids[k]);
    p_mean /= n;
    double s2 = 0.0, s3 = 0.0;
    for (int k = 0; k < n; ++k) {
      s2 += (uv.row(k) - uv_mean).squaredNorm();
      s3 += (x.row(ids[k]).head<2>() - p_mean.head<2>()).squaredNorm();
    }
    const double ratio = std::sqrt(s2 / std::max(s3, 1e-12));  // pixels per mm
    if (persp) {
      const double zbar = f / ratio;
      c = Eigen::Vector3d(p_mean.x() - (uv_mean.x() - cam.principal_point.x()) * zbar / f,
                          p_mean.y() + (uv_mean.y() - cam.principal_point.y()) * zbar / f,
                          p_mean.z() + zbar);
    }
    fit_camera();
  }
  double sigma2 = sigma2_ml_;
  Eigen::VectorXd& fcoef = ws.fcoef;
  fcoef.setZero(q);
  ws.xo.resize(dobs);
  double prev = std::numeric_limits<double>::infinity();
  for (int it = 1; it <= opt.max_iterations; ++it) {
    // (1) The paper's x/y update: place every observed landmark on its viewing ray at its depth.
    Eigen::VectorXd& xo = ws.xo;
    for (int k = 0; k < n; ++k) {
      const int i = ids[k];
      if (persp) {
        const double z = std::max(kMinDepthMm, c.z() - x(i, 2));
        xo(2 * k) = c.x() + (uv(k, 0) - cam.principal_point.x()) * z / f;
        xo(2 * k + 1) = c.y() - (uv(k, 1) - cam.principal_point.y()) * z / f;
      } else {
        xo(2 * k) = c.x() + (uv(k, 0) - cam.principal_point.x()) / s;
        xo(2 * k + 1) = c.y() - (uv(k, 1) - cam.principal_point.y()) / s;
      }
    }
    // (2) PPCA with z and unplaced landmarks missing: E-step for f, M-step for σ².
    ws.m = wtw + sigma2 * Eigen::MatrixXd::Identity(q, q);
    const Eigen::LLT<Eigen::MatrixXd>& llt = ws.llt.compute(ws.m);
    Eigen::VectorXd& r = ws.r;
    r = xo - mo;
    // Exact E-step f* = M⁻¹W_oᵀr (the energy and the σ² M-step use it); the iterate is
    // over-relaxed, f ← f + ω(f* − f) with ω = 1.5 after the first iteration, which shortens the
    // slow linear tail of the alternation along the size/distance direction.
    Eigen::VectorXd& fem = ws.fem;
    ws.wtr.noalias() = wo.transpose() * r;
    fem = ws.wtr;
    llt.solveInPlace(fem);
    ws.minv.setIdentity(q, q);
    llt.solveInPlace(ws.minv);
    ws.wf.noalias() = wo * fem;  // W_o f*
    const double resid = (r - ws.wf).squaredNorm();
    const double trace = sigma2 * (wtw * ws.minv).trace();
    // Negative log-likelihood of the observed coordinates under the PPCA (Woodbury forms).
    const double logdet_m = 2.0 * llt.matrixLLT().diagonal().array().log().sum();
    const double logdet_c = (dobs - q) * std::log(sigma2) + logdet_m;
    const double quad = (r.squaredNorm() - r.dot(ws.wf)) / sigma2;
    const double energy = 0.5 * (dobs * std::log(2.0 * M_PI) + logdet_c + quad);
    est.energy.push_back(energy);
    sigma2 = std::max(sigma2_ml_, (resid + trace) / dobs);
    fcoef += (it > 1 ? kOverRelaxation : 1.0) * (fem - fcoef);
    flat = mean;
    flat.noalias() += w_ * fcoef;  // x follows: it is a view of flat
    // (3) Camera for the new 3D landmarks.
    fit_camera();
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
    const int i = ids[k];
    if (persp) {
      const double z = std::max(kMinDepthMm, c.z() - x(i, 2));
      x(i, 0) = c.x() + (uv(k, 0) - cam.principal_point.x()) * z / f;
      x(i, 1) = c.y() - (uv(k, 1) - cam.principal_point.y()) * z / f;
    } else {
      x(i, 0) = c.x() + (uv(k, 0) - cam.principal_point.x()) / s;
      x(i, 1) = c.y() - (uv(k, 1) - cam.principal_point.y()) / s;
    }
  }
  est.landmarks = x;
  if (!est.landmarks.allFinite() || !c.allFinite() || !std::isfinite(sigma2))
    throw Error("LandmarkEstimator: the estimation diverged (check the camera: focal length " +
                std::to_string(cam.focal_length_px) + " px)");
  // Landmarks that cannot be a face seen from the front (e.g. y pointing up instead of down,
  // mirrored or normalised coordinates) end with the camera behind the face or an absurd size.
  {
    MatrixXdR& mp = ws.mean_points;
    mp = Eigen::Map<const MatrixXdR>(mean.data(), nl, 3);
    ws.centroid = est.landmarks.colwise().mean();
    ws.mean_centroid = mp.colwise().mean();
    const double r_est = std::sqrt((est.landmarks.rowwise() - ws.centroid).squaredNorm() / nl);
    const double r_mean = std::sqrt((mp.rowwise() - ws.mean_centroid).squaredNorm() / nl);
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
  project_into(est.landmarks, cam, c, s, ws.projected);
  const MatrixXdR& proj = ws.projected;
  double ss = 0.0;
  for (int k = 0; k < n; ++k) ss += (proj.row(ids[k]) - uv.row(k)).squaredNorm();
  est.reprojection_rms_px = std::sqrt(ss / n);
}

}  // namespace facesketch
