// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include "facesketch/landmarks/landmark_estimator.h"
#include "facesketch/prior/pca.h"
#include "landmark_fixtures.h"

using namespace facesketch;

namespace {

// 30 landmarks on a face-like bump, n samples varying in 3 smooth modes.
MatrixXdR samples(int n, int nl = 30) { return test::bump_samples(n, nl); }

Camera perspective(double f) { return test::perspective_camera(f); }

MatrixXdR row_points(const MatrixXdR& s, int row) {
  const Eigen::RowVectorXd r = s.row(row);
  return Eigen::Map<const MatrixXdR>(r.data(), s.cols() / 3, 3);
}

}  // namespace

TEST(LandmarkEstimator, RecoversTheMeanShapeAndTheCameraExactly) {
  const MatrixXdR s = samples(40);
  const Pca p = pca(s, {0.99, -1});
  const LandmarkEstimator est(p);
  const Eigen::VectorXd mean = p.mean;
  const MatrixXdR x = Eigen::Map<const MatrixXdR>(mean.data(), est.num_landmarks(), 3);
  const Camera cam = perspective(2500.0);
  const Eigen::Vector3d c(4.0, -6.0, 500.0);
  const MatrixXdR uv = LandmarkEstimator::project(x, cam, c, 0.0);
  const LandmarkEstimate e = est.estimate(uv, std::vector<bool>(est.num_landmarks(), true), cam);
  EXPECT_LT((e.landmarks - x).cwiseAbs().maxCoeff(), 1e-3);
  EXPECT_LT((e.camera_centre - c).norm(), 1e-2);
  EXPECT_LT(e.reprojection_rms_px, 1e-6);
  EXPECT_TRUE(e.converged);
  EXPECT_LE(e.iterations, 200);
}

TEST(LandmarkEstimator, PlacedLandmarksReprojectOntoTheirPointsAndDepthFollowsThePrior) {
  const MatrixXdR s = samples(40);
  const Pca p = pca(s, {0.99, -1});
  const LandmarkEstimator est(p);
  const Camera cam = perspective(2000.0);
  for (int subject : {3, 11, 27}) {
    const MatrixXdR x = row_points(s, subject);
    const Eigen::Vector3d c(0, 0, 450.0);
    const MatrixXdR uv = LandmarkEstimator::project(x, cam, c, 0.0);
    const LandmarkEstimate e = est.estimate(uv, std::vector<bool>(est.num_landmarks(), true), cam);
    EXPECT_LT(e.reprojection_rms_px, 1e-6);
    // Up to the size/distance ambiguity (scaling about C), the shape is recovered: compare
    // after the best scale about the estimated camera centre.
    auto shape_error = [&](const MatrixXdR& y) {
      const MatrixXdR a = y.rowwise() - e.camera_centre.transpose();
      const MatrixXdR b = x.rowwise() - e.camera_centre.transpose();
      const double k = (a.array() * b.array()).sum() / a.squaredNorm();
      return (k * a - b).rowwise().norm().mean();
    };
    const Eigen::VectorXd mean = p.mean;
    const MatrixXdR m = Eigen::Map<const MatrixXdR>(mean.data(), est.num_landmarks(), 3);
    EXPECT_LT(shape_error(e.landmarks), 0.5 * shape_error(m)) << "subject " << subject;
    ASSERT_GE(e.energy.size(), 2u);
    EXPECT_LT(e.energy.back(), e.energy.front());
  }
}

TEST(LandmarkEstimator, MissingLandmarksArePredictedByThePrior) {
  const MatrixXdR s = samples(40);
  const Pca p = pca(s, {0.99, -1});
  const LandmarkEstimator est(p);
  const Camera cam = perspective(2000.0);
  const MatrixXdR x = row_points(s, 5);
  const MatrixXdR uv = LandmarkEstimator::project(x, cam, Eigen::Vector3d(0, 0, 500), 0.0);
  std::vector<bool> observed(est.num_landmarks(), true);
  for (int i = 0; i < est.num_landmarks(); i += 2) observed[i] = false;
  const LandmarkEstimate e = est.estimate(uv, observed, cam);
  ASSERT_TRUE(e.landmarks.allFinite());
  const Eigen::VectorXd mean = p.mean;
  const MatrixXdR m = Eigen::Map<const MatrixXdR>(mean.data(), est.num_landmarks(), 3);
  // Unplaced landmarks end up nearer the truth than the mean shape is (after centring).
  double err = 0, err_mean = 0;
  const Eigen::RowVector3d ce = e.landmarks.colwise().mean(), cx = x.colwise().mean(),
                           cm = m.colwise().mean();
  for (int i = 0; i < est.num_landmarks(); i += 2) {
    err += (e.landmarks.row(i) - ce - (x.row(i) - cx)).norm();
    err_mean += (m.row(i) - cm - (x.row(i) - cx)).norm();
  }
  EXPECT_LT(err, err_mean);
}

TEST(LandmarkEstimator, ParallelProjectionRecoversTheScale) {
  const MatrixXdR s = samples(40);
  const Pca p = pca(s, {0.99, -1});
  const LandmarkEstimator est(p);
  Camera cam = perspective(1.0);
  cam.projection = Projection::Parallel;
  const Eigen::VectorXd mean = p.mean;
  const MatrixXdR x = Eigen::Map<const MatrixXdR>(mean.data(), est.num_landmarks(), 3);
  const MatrixXdR uv = LandmarkEstimator::project(x, cam, Eigen::Vector3d(3, 2, 0), 4.0);
  const LandmarkEstimate e = est.estimate(uv, std::vector<bool>(est.num_landmarks(), true), cam);
  EXPECT_NEAR(e.parallel_scale, 4.0, 1e-6);
  EXPECT_LT((e.landmarks - x).cwiseAbs().maxCoeff(), 1e-3);
}

TEST(LandmarkEstimator, PerspectiveBeatsParallelWhenTheCameraIsClose) {
  const MatrixXdR s = samples(40);
  const Pca p = pca(s, {0.99, -1});
  const LandmarkEstimator est(p);
  const Camera cam = perspective(900.0);
  Camera par = cam;
  par.projection = Projection::Parallel;
  double ep = 0, eo = 0;
  for (int subject = 0; subject < 10; ++subject) {
    const MatrixXdR x = row_points(s, subject);
    const MatrixXdR uv = LandmarkEstimator::project(x, cam, Eigen::Vector3d(0, 0, 250), 0.0);
    const std::vector<bool> all(est.num_landmarks(), true);
    auto shape_error = [&](const MatrixXdR& y) {  // after centring and best scale
      const MatrixXdR a = y.rowwise() - y.colwise().mean(), b = x.rowwise() - x.colwise().mean();
      const double k = (a.array() * b.array()).sum() / a.squaredNorm();
      return (k * a - b).rowwise().norm().mean();
    };
    ep += shape_error(est.estimate(uv, all, cam).landmarks);
    eo += shape_error(est.estimate(uv, all, par).landmarks);
  }
  EXPECT_LT(ep, eo);
}

TEST(LandmarkEstimator, RejectsBadInput) {
  const Pca p = pca(samples(20), {0.99, -1});
  const LandmarkEstimator est(p);
  const int nl = est.num_landmarks();
  const Camera cam = perspective(2000.0);
  MatrixXdR uv = test::random_matrix(nl, 2, 3, 50.0);
  uv.array() += 512;
  const std::vector<bool> all(nl, true);
  EXPECT_THROW(est.estimate(uv.topRows(nl - 1), all, cam), std::invalid_argument);
  std::vector<bool> two(nl, false);
  two[0] = two[1] = true;
  EXPECT_THROW(est.estimate(uv, two, cam), std::invalid_argument);
  MatrixXdR same = MatrixXdR::Constant(nl, 2, 100.0);
  EXPECT_THROW(est.estimate(same, all, cam), std::invalid_argument);
  MatrixXdR line(nl, 2);
  for (int i = 0; i < nl; ++i) line.row(i) << i, 2.0 * i;
  EXPECT_THROW(est.estimate(line, all, cam), std::invalid_argument);
  MatrixXdR bad = uv;
  bad(4, 1) = std::nan("");
  EXPECT_THROW(est.estimate(bad, all, cam), std::invalid_argument);
  Camera nocam = cam;
  nocam.focal_length_px = 0.0;
  EXPECT_THROW(est.estimate(uv, all, nocam), std::invalid_argument);
  nocam = cam;
  nocam.width = 0;
  EXPECT_THROW(est.estimate(uv, all, nocam), std::invalid_argument);
  // An unplaced NaN point is fine: it is ignored.
  const Eigen::VectorXd mean = p.mean;
  const MatrixXdR x = Eigen::Map<const MatrixXdR>(mean.data(), nl, 3);
  MatrixXdR face = LandmarkEstimator::project(x, cam, Eigen::Vector3d(0, 0, 500), 0.0);
  std::vector<bool> most = all;
  most[4] = false;
  face(4, 1) = std::nan("");
  EXPECT_NO_THROW(est.estimate(face, most, cam));
  // The same face with y pointing up (a convention mistake) does not fit a frontal face.
  MatrixXdR flipped = LandmarkEstimator::project(x, cam, Eigen::Vector3d(0, 0, 500), 0.0);
  flipped.col(1) = 1024.0 - flipped.col(1).array();
  EXPECT_THROW(est.estimate(flipped, all, cam), std::invalid_argument);
}
