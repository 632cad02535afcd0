// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cmath>

#include "facesketch/landmarks/landmark_estimator.h"
#include "test_support.h"

namespace facesketch::test {

/// n samples (n by 3 nl, x0 y0 z0 x1 ...) of nl landmarks on a face-like bump varying in 3
/// smooth modes (seed 7), or in 4 (seed 11, a depth shift too) with ``jitter`` mm of
/// independent noise per coordinate (seed 12) when ``jitter`` > 0.
inline MatrixXdR bump_samples(int n, int nl, double jitter = 0.0) {
  MatrixXdR base(nl, 3);
  for (int i = 0; i < nl; ++i) {
    const double a = 2.0 * M_PI * i / nl, r = 40.0 + 15.0 * (i % 3);
    base.row(i) << r * std::cos(a), 1.2 * r * std::sin(a), 60.0 * std::exp(-r * r / 3000.0);
  }
  const bool noisy = jitter > 0.0;
  const MatrixXdR c = random_matrix(n, noisy ? 4 : 3, noisy ? 11 : 7, 1.0);
  const MatrixXdR e = noisy ? random_matrix(n, 3 * nl, 12, jitter) : MatrixXdR::Zero(n, 3 * nl);
  MatrixXdR out(n, 3 * nl);
  for (int s = 0; s < n; ++s)
    for (int i = 0; i < nl; ++i) {
      const double x = base(i, 0), y = base(i, 1), z = base(i, 2);
      out(s, 3 * i) = x * (1 + 0.05 * c(s, 0)) + e(s, 3 * i);
      out(s, 3 * i + 1) = y + 3.0 * c(s, 1) * std::cos(x / 30.0) + e(s, 3 * i + 1);
      out(s, 3 * i + 2) = z * (1 + 0.1 * c(s, 2)) + (noisy ? 2.0 * c(s, 3) : 0.0) + e(s, 3 * i + 2);
    }
  return out;
}

/// A 1024 by 1024 perspective camera of focal length ``f`` px, principal point at the centre.
inline Camera perspective_camera(double f) {
  Camera cam;
  cam.projection = Projection::Perspective;
  cam.focal_length_px = f;
  cam.principal_point = Eigen::Vector2d(512, 512);
  cam.width = cam.height = 1024;
  return cam;
}

}  // namespace facesketch::test
