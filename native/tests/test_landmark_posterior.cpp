// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

#include "facesketch/landmarks/landmark_estimator.h"
#include "facesketch/landmarks/landmark_posterior.h"
#include "facesketch/prior/pca.h"
#include "landmark_fixtures.h"

using namespace facesketch;

namespace {

// nl landmarks on a face-like bump, n samples varying in 4 smooth modes, 0.3 mm jitter.
MatrixXdR samples(int n, int nl) { return test::bump_samples(n, nl, 0.3); }

Camera perspective(double f) { return test::perspective_camera(f); }

Camera parallel() {
  Camera cam = perspective(0.0);
  cam.projection = Projection::Parallel;
  return cam;
}

struct PosteriorCase {
  Pca p;
  Eigen::MatrixXd w;
  double sigma2;
  MatrixXdR x;
  Eigen::Vector3d c;
};

PosteriorCase setup(int nl = 8) {
  PosteriorCase s;
  s.p = pca(samples(40, nl), {0.999, 5});
  const LandmarkEstimator est(s.p);
  s.w = est.loadings();
  s.sigma2 = est.sigma2_ml();
  s.x = Eigen::Map<const MatrixXdR>(s.p.mean.data(), nl, 3);
  s.c = Eigen::Vector3d(4.0, -6.0, 500.0);
  return s;
}

// The prior covariance P = W Wᵀ + σ² I.
Eigen::MatrixXd prior(const PosteriorCase& s) {
  Eigen::MatrixXd pr = s.w * s.w.transpose();
  pr.diagonal().array() += s.sigma2;
  return pr;
}

// The brute-force covariance form of the linear-Gaussian posterior (finite camera prior τ):
// Σ_x = P − P J_xᵀ (J_x P J_xᵀ + τ² J_c J_cᵀ + σ_px² I)⁻¹ J_x P.
Eigen::MatrixXd covariance_form(const PosteriorCase& s, const Eigen::MatrixXd& jx,
                                const Eigen::MatrixXd& jc, double spx, double tau) {
  const Eigen::MatrixXd pr = prior(s);
  Eigen::MatrixXd cu = jx * pr * jx.transpose() + tau * tau * jc * jc.transpose();
  cu.diagonal().array() += spx * spx;
  return pr - pr * jx.transpose() * cu.ldlt().solve(jx * pr);
}

}  // namespace

TEST(LandmarkPosterior, JacobiansMatchFiniteDifferencesOfTheProjection) {
  const PosteriorCase s = setup();
  const int nl = static_cast<int>(s.x.rows());
  std::vector<bool> obs(nl, true);
  obs[2] = false;
  for (const Camera& cam : {perspective(2500.0), parallel()}) {
    const bool persp = cam.projection == Projection::Perspective;
    const double sc = persp ? 0.0 : 3.0;
    Eigen::MatrixXd jx, jc;
    projection_jacobians(s.x, obs, cam, s.c, sc, jx, jc);
    auto proj = [&](const MatrixXdR& x, const Eigen::Vector3d& c, double scale) {
      const MatrixXdR uv = LandmarkEstimator::project(x, cam, c, scale);
      Eigen::VectorXd out(jx.rows());
      int k = 0;
      for (int i = 0; i < nl; ++i)
        if (obs[i]) {
          out(2 * k) = uv(i, 0);
          out(2 * k + 1) = uv(i, 1);
          ++k;
        }
      return out;
    };
    const double h = 1e-5;
    for (int j = 0; j < 3 * nl; ++j) {
      MatrixXdR a = s.x, b = s.x;
      a(j / 3, j % 3) += h;
      b(j / 3, j % 3) -= h;
      const Eigen::VectorXd fd = (proj(a, s.c, sc) - proj(b, s.c, sc)) / (2 * h);
      EXPECT_LT((fd - jx.col(j)).cwiseAbs().maxCoeff(), 1e-5) << "x column " << j;
    }
    for (int j = 0; j < 3; ++j) {
      Eigen::Vector3d ca = s.c, cb = s.c;
      double sa = sc, sb = sc;
      if (persp) {
        ca(j) += h;
        cb(j) -= h;
      } else if (j == 0) {
        sa += h;
        sb -= h;
      } else {
        ca(j - 1) += h;
        cb(j - 1) -= h;
      }
      const Eigen::VectorXd fd = (proj(s.x, ca, sa) - proj(s.x, cb, sb)) / (2 * h);
      EXPECT_LT((fd - jc.col(j)).cwiseAbs().maxCoeff(), 1e-5) << "camera column " << j;
    }
  }
}

TEST(LandmarkPosterior, NoObservationsGivesThePrior) {
  const PosteriorCase s = setup();
  const int nl = static_cast<int>(s.x.rows());
  LandmarkPosteriorOptions with_latent;
  with_latent.latent_covariance = true;
  const LandmarkPosterior post = landmark_posterior(
      s.w, s.sigma2, s.x, std::vector<bool>(nl, false), perspective(2500.0), s.c, 0.0, with_latent);
  EXPECT_EQ(post.placed, 0);
  EXPECT_LT((post.covariance - prior(s)).cwiseAbs().maxCoeff(), 1e-8 * prior(s).norm());
  const Eigen::MatrixXd id = Eigen::MatrixXd::Identity(s.w.cols(), s.w.cols());
  EXPECT_LT((post.latent_covariance - id).cwiseAbs().maxCoeff(), 1e-8);
}

TEST(LandmarkPosterior, LatentCovarianceOnlyWhenAsked) {
  const PosteriorCase s = setup();
  const int nl = static_cast<int>(s.x.rows());
  const std::vector<bool> obs(nl, true);
  const LandmarkPosterior plain =
      landmark_posterior(s.w, s.sigma2, s.x, obs, perspective(2500.0), s.c, 0.0);
  EXPECT_EQ(plain.latent_covariance.size(), 0);
  LandmarkPosteriorOptions o;
  o.latent_covariance = true;
  const LandmarkPosterior full =
      landmark_posterior(s.w, s.sigma2, s.x, obs, perspective(2500.0), s.c, 0.0, o);
  EXPECT_EQ(full.latent_covariance.rows(), s.w.cols());
  EXPECT_EQ((plain.covariance - full.covariance).cwiseAbs().maxCoeff(), 0.0);
}

TEST(LandmarkPosterior, EqualsTheBruteForceCovarianceAndLatentForms) {
  const PosteriorCase s = setup();
  const int nl = static_cast<int>(s.x.rows());
  std::vector<bool> obs(nl, true);
  obs[1] = obs[5] = false;
  const double spx = 1.5;
  for (const Camera& cam : {perspective(2500.0), parallel()}) {
    const double sc = cam.projection == Projection::Parallel ? 3.0 : 0.0;
    Eigen::MatrixXd jx, jc;
    projection_jacobians(s.x, obs, cam, s.c, sc, jx, jc);
    for (double tau : {0.5, 20.0}) {
      LandmarkPosteriorOptions o;
      o.pixel_noise_px = spx;
      o.camera_prior_std = tau;
      o.latent_covariance = true;
      const LandmarkPosterior post = landmark_posterior(s.w, s.sigma2, s.x, obs, cam, s.c, sc, o);
      const Eigen::MatrixXd brute = covariance_form(s, jx, jc, spx, tau);
      EXPECT_LT((post.covariance - brute).cwiseAbs().maxCoeff(), 1e-7 * brute.norm()) << tau;
      // The latent form Σ_f = (I + (J_x W)ᵀ Ψ⁻¹ (J_x W))⁻¹, Ψ = σ_px² I + τ² J_c J_cᵀ + σ² J_x
      // J_xᵀ.
      Eigen::MatrixXd psi = tau * tau * jc * jc.transpose() + s.sigma2 * jx * jx.transpose();
      psi.diagonal().array() += spx * spx;
      const Eigen::MatrixXd h = jx * s.w;
      Eigen::MatrixXd lat = h.transpose() * psi.ldlt().solve(h);
      lat.diagonal().array() += 1.0;
      const Eigen::MatrixXd sigma_f = lat.inverse();
      EXPECT_LT((post.latent_covariance - sigma_f).cwiseAbs().maxCoeff(), 1e-7) << tau;
    }
    // The flat camera prior is the limit τ → ∞.
    LandmarkPosteriorOptions o;
    o.pixel_noise_px = spx;
    const LandmarkPosterior flat = landmark_posterior(s.w, s.sigma2, s.x, obs, cam, s.c, sc, o);
    const Eigen::MatrixXd big = covariance_form(s, jx, jc, spx, 1e4);
    EXPECT_LT((flat.covariance - big).cwiseAbs().maxCoeff(), 1e-4 * big.norm());
  }
}

TEST(LandmarkPosterior, MatchesAMonteCarloEstimateOfTheLinearisedModel) {
  // Draw (f, ε, c, η) from the model, u = J_x x + J_c c + η, and estimate Cov(x | u) as the
  // residual covariance of the linear regression of x on u.
  const PosteriorCase s = setup(6);
  const int nl = static_cast<int>(s.x.rows()), d = 3 * nl;
  const std::vector<bool> obs(nl, true);
  const Camera cam = perspective(2000.0);
  const double spx = 2.0, tau = 10.0;
  Eigen::MatrixXd jx, jc;
  projection_jacobians(s.x, obs, cam, s.c, 0.0, jx, jc);
  const int n = 200000, m = static_cast<int>(jx.rows()), q = static_cast<int>(s.w.cols());
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::MatrixXd xs(d, n), us(m, n);
  const double sg = std::sqrt(s.sigma2);
  for (int k = 0; k < n; ++k) {
    Eigen::VectorXd f(q), e(d), c(3), eta(m);
    for (int i = 0; i < q; ++i) f(i) = g(rng);
    for (int i = 0; i < d; ++i) e(i) = sg * g(rng);
    for (int i = 0; i < 3; ++i) c(i) = tau * g(rng);
    for (int i = 0; i < m; ++i) eta(i) = spx * g(rng);
    xs.col(k) = s.w * f + e;
    us.col(k) = jx * xs.col(k) + jc * c + eta;
  }
  const Eigen::MatrixXd cxx = xs * xs.transpose() / n, cxu = xs * us.transpose() / n,
                        cuu = us * us.transpose() / n;
  const Eigen::MatrixXd mc = cxx - cxu * cuu.ldlt().solve(cxu.transpose());
  LandmarkPosteriorOptions o;
  o.pixel_noise_px = spx;
  o.camera_prior_std = tau;
  const LandmarkPosterior post = landmark_posterior(s.w, s.sigma2, s.x, obs, cam, s.c, 0.0, o);
  // Variances agree to a few per cent (200k draws).
  for (int i = 0; i < d; ++i)
    EXPECT_NEAR(mc(i, i), post.covariance(i, i), 0.03 * post.covariance(i, i) + 1e-3) << i;
  EXPECT_LT((mc - post.covariance).norm(), 0.03 * post.covariance.norm());
}

TEST(LandmarkPosterior, MoreObservedLandmarksAndLessNoiseShrinkTheUncertainty) {
  const PosteriorCase s = setup(10);
  const int nl = static_cast<int>(s.x.rows());
  const Camera cam = perspective(2500.0);
  std::vector<bool> few(nl, false), more(nl, false);
  for (int i = 0; i < nl; ++i) {
    few[i] = i % 2 == 0;
    more[i] = i % 2 == 0 || i == 3 || i == 7;
  }
  LandmarkPosteriorOptions with_latent;
  with_latent.latent_covariance = true;
  const LandmarkPosterior a =
      landmark_posterior(s.w, s.sigma2, s.x, few, cam, s.c, 0.0, with_latent);
  const LandmarkPosterior b =
      landmark_posterior(s.w, s.sigma2, s.x, more, cam, s.c, 0.0, with_latent);
  // Loewner order: Σ_more ≤ Σ_few (the difference is positive semi-definite) ...
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> diff(a.covariance - b.covariance);
  EXPECT_GT(diff.eigenvalues().minCoeff(), -1e-9 * a.covariance.norm());
  // ... strictly for the newly placed landmarks' x, y.
  EXPECT_LT(b.std_mm(3, 0), a.std_mm(3, 0));
  EXPECT_LT(b.std_mm(7, 1), a.std_mm(7, 1));
  EXPECT_LT(b.latent_covariance.trace(), a.latent_covariance.trace());
  // Less pixel noise: less uncertainty; everything is within the prior.
  LandmarkPosteriorOptions lo;
  lo.pixel_noise_px = 0.2;
  const LandmarkPosterior c = landmark_posterior(s.w, s.sigma2, s.x, more, cam, s.c, 0.0, lo);
  EXPECT_LT(c.covariance.trace(), b.covariance.trace());
  EXPECT_LT(b.covariance.trace(), prior(s).trace());
  for (int i = 0; i < 3 * nl; ++i) EXPECT_LE(b.covariance(i, i), prior(s)(i, i) * (1 + 1e-9));
}

TEST(LandmarkPosterior, TheSizeAlongTheViewingRaysKeepsThePriorsUncertainty) {
  // Scaling the face about the camera centre changes no projection: with a flat camera prior
  // and near-zero pixel noise the posterior variance along that direction equals the prior's
  // conditional variance there (it does not collapse), while the variance of a direction the
  // image does see collapses.
  const PosteriorCase s = setup(10);
  const int nl = static_cast<int>(s.x.rows()), d = 3 * nl;
  const Camera cam = perspective(2500.0);
  LandmarkPosteriorOptions o;
  o.pixel_noise_px = 1e-4;
  const LandmarkPosterior post =
      landmark_posterior(s.w, s.sigma2, s.x, std::vector<bool>(nl, true), cam, s.c, 0.0, o);
  Eigen::VectorXd ray(d), lateral = Eigen::VectorXd::Zero(d);
  for (int i = 0; i < nl; ++i) {
    ray.segment<3>(3 * i) = s.x.row(i).transpose() - s.c;
  }
  ray.normalize();
  lateral(0) = 1.0;  // landmark 0's x alone: seen in the image
  const double v_ray = ray.dot(post.covariance * ray);
  const double v_lat = lateral.dot(post.covariance * lateral);
  EXPECT_GT(v_ray, 0.05 * ray.dot(prior(s) * ray));
  EXPECT_LT(v_lat, 0.05 * prior(s)(0, 0));
}

TEST(LandmarkPosterior, WorksOnAnEstimateAndRejectsBadInput) {
  const PosteriorCase s = setup(10);
  const int nl = static_cast<int>(s.x.rows());
  const LandmarkEstimator est(s.p);
  const Camera cam = perspective(2500.0);
  const MatrixXdR uv = LandmarkEstimator::project(s.x, cam, s.c, 0.0);
  const std::vector<bool> obs(nl, true);
  const LandmarkEstimate e = est.estimate(uv, obs, cam);
  const LandmarkPosterior post = landmark_posterior(est, e, obs, cam);
  EXPECT_EQ(post.placed, nl);
  EXPECT_EQ(post.std_mm.rows(), nl);
  EXPECT_TRUE(post.covariance.allFinite());
  EXPECT_GT(post.std_mm.minCoeff(), 0.0);
  LandmarkPosteriorOptions bad;
  bad.pixel_noise_px = 0.0;
  EXPECT_THROW(landmark_posterior(est, e, obs, cam, bad), std::invalid_argument);
  bad.pixel_noise_px = 1.0;
  bad.camera_prior_std = -1.0;
  EXPECT_THROW(landmark_posterior(est, e, obs, cam, bad), std::invalid_argument);
  EXPECT_THROW(landmark_posterior(est, e, std::vector<bool>(nl - 1, true), cam),
               std::invalid_argument);
  EXPECT_THROW(landmark_posterior(s.w, 0.0, s.x, obs, cam, s.c, 0.0), std::invalid_argument);
  const MatrixXdR wrong = MatrixXdR::Zero(nl - 1, 3);
  EXPECT_THROW(landmark_posterior(s.w, s.sigma2, wrong, obs, cam, s.c, 0.0), std::invalid_argument);
}
