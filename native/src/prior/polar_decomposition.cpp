// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/prior/polar_decomposition.h"

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <cmath>
#include <stdexcept>

namespace facesketch {

PolarDecomposition polar_decomposition(const Eigen::Matrix3d& a) {
  if (!a.allFinite()) throw std::invalid_argument("polar_decomposition: matrix is not finite");
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(a, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d u = svd.matrixU();
  const Eigen::Matrix3d v = svd.matrixV();
  Eigen::Vector3d sigma = svd.singularValues();
  if ((u * v.transpose()).determinant() < 0.0) {
    u.col(2) *= -1.0;
    sigma(2) *= -1.0;
  }
  PolarDecomposition out;
  out.rotation = u * v.transpose();
  out.stretch = v * sigma.asDiagonal() * v.transpose();
  out.stretch = 0.5 * (out.stretch + out.stretch.transpose()).eval();
  return out;
}

Eigen::Vector3d rotation_log(const Eigen::Matrix3d& r) {
  const double cos_theta = std::clamp(0.5 * (r.trace() - 1.0), -1.0, 1.0);
  const double theta = std::acos(cos_theta);
  const Eigen::Vector3d w(r(2, 1) - r(1, 2), r(0, 2) - r(2, 0), r(1, 0) - r(0, 1));
  if (theta < 1e-6) return 0.5 * w;  // first-order: R ≈ I + ω̂
  if (M_PI - theta > 1e-6) return theta / (2.0 * std::sin(theta)) * w;
  // Near π: the axis is the dominant eigenvector of (R + I) / 2 = n nᵀ.
  const Eigen::AngleAxisd aa(r);
  return aa.angle() * aa.axis();
}

Eigen::Matrix3d rotation_exp(const Eigen::Vector3d& omega) {
  const double theta = omega.norm();
  if (theta < 1e-12) {
    Eigen::Matrix3d k;
    k << 0, -omega(2), omega(1), omega(2), 0, -omega(0), -omega(1), omega(0), 0;
    return Eigen::Matrix3d::Identity() + k;
  }
  return Eigen::AngleAxisd(theta, omega / theta).toRotationMatrix();
}

Eigen::Matrix<double, 6, 1> symmetric_to_vector(const Eigen::Matrix3d& s) {
  Eigen::Matrix<double, 6, 1> v;
  v << s(0, 0), s(0, 1), s(0, 2), s(1, 1), s(1, 2), s(2, 2);
  return v;
}

Eigen::Matrix3d vector_to_symmetric(const Eigen::Ref<const Eigen::Matrix<double, 6, 1>>& v) {
  Eigen::Matrix3d s;
  s << v(0), v(1), v(2), v(1), v(3), v(4), v(2), v(4), v(5);
  return s;
}

}  // namespace facesketch
