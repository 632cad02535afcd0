// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/prior/deformation_gradients.h"

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>
#include <stdexcept>
#include <string>

#include "facesketch/prior/polar_decomposition.h"

namespace facesketch {
namespace {

Eigen::Matrix3d frame(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                      const Eigen::Vector3d& c) {
  const Eigen::Vector3d e1 = b - a, e2 = c - a;
  const Eigen::Vector3d n = e1.cross(e2);
  const double len = n.norm();
  Eigen::Matrix3d m;
  m.col(0) = e1;
  m.col(1) = e2;
  m.col(2) = len > 0.0 ? Eigen::Vector3d(n / std::sqrt(len)) : Eigen::Vector3d::Zero();
  return m;
}

}  // namespace

MatrixXdR deformation_gradients(const Eigen::Ref<const MatrixXdR>& rest,
                                const Eigen::Ref<const MatrixXdR>& deformed,
                                const Eigen::Ref<const MatrixXiR>& triangles) {
  if (rest.cols() != 3 || deformed.cols() != 3 || triangles.cols() != 3)
    throw std::invalid_argument(
        "deformation_gradients: vertices must be #V by 3, triangles #F by 3");
  if (rest.rows() != deformed.rows())
    throw std::invalid_argument("deformation_gradients: rest has " + std::to_string(rest.rows()) +
                                " vertices, deformed " + std::to_string(deformed.rows()));
  if (triangles.size() && (triangles.minCoeff() < 0 || triangles.maxCoeff() >= rest.rows()))
    throw std::invalid_argument("deformation_gradients: triangle index out of range");
  MatrixXdR out(triangles.rows(), 9);
  for (Eigen::Index j = 0; j < triangles.rows(); ++j) {
    const int a = triangles(j, 0), b = triangles(j, 1), c = triangles(j, 2);
    const Eigen::Matrix3d v =
        frame(rest.row(a).transpose(), rest.row(b).transpose(), rest.row(c).transpose());
    const Eigen::Matrix3d w = frame(deformed.row(a).transpose(), deformed.row(b).transpose(),
                                    deformed.row(c).transpose());
    const double det = v.determinant();
    if (!(std::abs(det) > 1e-14))
      throw std::invalid_argument("deformation_gradients: rest triangle " + std::to_string(j) +
                                  " is degenerate");
    const Eigen::Matrix<double, 3, 3, Eigen::RowMajor> grad = w * v.inverse();
    out.row(j) = Eigen::Map<const Eigen::Matrix<double, 1, 9>>(grad.data());
  }
  return out;
}

DeformationFeatures deformation_features(const Eigen::Ref<const MatrixXdR>& gradients) {
  if (gradients.cols() != 9)
    throw std::invalid_argument("deformation_features: gradients must be #F by 9");
  DeformationFeatures f;
  f.log_rotation.resize(gradients.rows(), 3);
  f.stretch.resize(gradients.rows(), 6);
  for (Eigen::Index j = 0; j < gradients.rows(); ++j) {
    const Eigen::Matrix<double, 3, 3, Eigen::RowMajor> a =
        Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(gradients.row(j).data());
    const PolarDecomposition pd = polar_decomposition(a);
    f.log_rotation.row(j) = rotation_log(pd.rotation).transpose();
    f.stretch.row(j) = symmetric_to_vector(pd.stretch).transpose();
  }
  return f;
}

MatrixXdR compose_deformation_gradients(const Eigen::Ref<const MatrixXdR>& log_rotation,
                                        const Eigen::Ref<const MatrixXdR>& stretch) {
  if (log_rotation.cols() != 3 || stretch.cols() != 6 || log_rotation.rows() != stretch.rows())
    throw std::invalid_argument(
        "compose_deformation_gradients: need #F by 3 log-rotations and #F by 6 stretches");
  MatrixXdR out(log_rotation.rows(), 9);
  for (Eigen::Index j = 0; j < log_rotation.rows(); ++j) {
    const Eigen::Matrix<double, 6, 1> s = stretch.row(j).transpose();
    const Eigen::Matrix<double, 3, 3, Eigen::RowMajor> a =
        rotation_exp(log_rotation.row(j).transpose()) * vector_to_symmetric(s);
    out.row(j) = Eigen::Map<const Eigen::Matrix<double, 1, 9>>(a.data());
  }
  return out;
}

Eigen::VectorXd flatten_features(const DeformationFeatures& f) {
  const Eigen::Index nf = f.log_rotation.rows();
  Eigen::VectorXd v(9 * nf);
  v.head(3 * nf) = Eigen::Map<const Eigen::VectorXd>(f.log_rotation.data(), 3 * nf);
  v.tail(6 * nf) = Eigen::Map<const Eigen::VectorXd>(f.stretch.data(), 6 * nf);
  return v;
}

}  // namespace facesketch
