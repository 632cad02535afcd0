// SPDX-License-Identifier: GPL-3.0-or-later
#include <Eigen/Dense>
#include <stdexcept>
#include <string>

#include "facesketch/surface/linear_landmark_fit.h"
#include "facesketch/surface/rbf_deformation.h"
#include "facesketch/surface/similarity_transform.h"

namespace facesketch {

MatrixXdR SimilarityTransform::apply(const Eigen::Ref<const MatrixXdR>& p) const {
  if (p.cols() != 3)
    throw std::invalid_argument("SimilarityTransform::apply: points must be #N by 3, got #N by " +
                                std::to_string(p.cols()));
  MatrixXdR out = (scale * (p * rotation.transpose())).rowwise() + translation.transpose();
  return out;
}

SimilarityTransform similarity_transform(const Eigen::Ref<const MatrixXdR>& src,
                                         const Eigen::Ref<const MatrixXdR>& dst, bool with_scale) {
  if (src.cols() != 3 || dst.cols() != 3 || src.rows() != dst.rows() || src.rows() < 3)
    throw std::invalid_argument("similarity_transform: need two #N by 3 point sets, N >= 3");
  if (!src.allFinite() || !dst.allFinite())
    throw std::invalid_argument("similarity_transform: points are not finite");
  const Eigen::RowVector3d ms = src.colwise().mean(), md = dst.colwise().mean();
  const Eigen::MatrixXd a = src.rowwise() - ms, b = dst.rowwise() - md;
  const Eigen::Matrix3d cov = b.transpose() * a / static_cast<double>(src.rows());
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) d(2, 2) = -1.0;
  SimilarityTransform t;
  t.rotation = svd.matrixU() * d * svd.matrixV().transpose();
  const double var = a.squaredNorm() / static_cast<double>(src.rows());
  if (!(var > 0.0)) throw std::invalid_argument("similarity_transform: source points coincide");
  t.scale = with_scale ? (svd.singularValues().asDiagonal() * d).trace() / var : 1.0;
  t.translation = md.transpose() - t.scale * t.rotation * ms.transpose();
  return t;
}

MatrixXdR rbf_deformation(const Eigen::Ref<const MatrixXdR>& v,
                          const Eigen::Ref<const MatrixXdR>& c,
                          const Eigen::Ref<const MatrixXdR>& t, double reg) {
  if (v.cols() != 3 || c.cols() != 3 || t.cols() != 3 || c.rows() != t.rows())
    throw std::invalid_argument("rbf_deformation: vertices, controls and targets must be N by 3");
  const Eigen::Index n = c.rows();
  if (n < 4) throw std::invalid_argument("rbf_deformation: need at least 4 control points");
  if (!c.allFinite() || !t.allFinite() || !v.allFinite())
    throw std::invalid_argument("rbf_deformation: points are not finite");
  Eigen::MatrixXd sys = Eigen::MatrixXd::Zero(n + 4, n + 4);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index j = 0; j < n; ++j) sys(i, j) = (c.row(i) - c.row(j)).norm();
    sys(i, i) += reg;
    sys(i, n) = sys(n, i) = 1.0;
    for (int k = 0; k < 3; ++k) sys(i, n + 1 + k) = sys(n + 1 + k, i) = c(i, k);
  }
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(n + 4, 3);
  rhs.topRows(n) = t - c;
  const Eigen::FullPivLU<Eigen::MatrixXd> lu(sys);
  if (!lu.isInvertible())
    throw std::invalid_argument("rbf_deformation: control points are degenerate (coplanar?)");
  const Eigen::MatrixXd w = lu.solve(rhs);
  MatrixXdR out(v.rows(), 3);
  for (Eigen::Index p = 0; p < v.rows(); ++p) {
    Eigen::RowVector3d d = w.row(n) + v.row(p) * w.middleRows(n + 1, 3);
    for (Eigen::Index i = 0; i < n; ++i) d += (v.row(p) - c.row(i)).norm() * w.row(i);
    out.row(p) = v.row(p) + d;
  }
  return out;
}

MatrixXdR linear_landmark_fit(const Pca& pca, const std::vector<int>& lm,
                              const Eigen::Ref<const MatrixXdR>& targets, double noise) {
  if (pca.dimension() % 3 != 0 || pca.num_components() == 0)
    throw std::invalid_argument("linear_landmark_fit: need a vertex PCA of dimension 3·#V");
  const int nv = pca.dimension() / 3;
  if (targets.rows() != static_cast<Eigen::Index>(lm.size()) || targets.cols() != 3)
    throw std::invalid_argument("linear_landmark_fit: one 3D target per landmark vertex");
  if (!(noise > 0.0))
    throw std::invalid_argument("linear_landmark_fit: noise variance must be > 0");
  if (!targets.allFinite()) throw std::invalid_argument("linear_landmark_fit: targets not finite");
  const int k = pca.num_components();
  const Eigen::Index nl = static_cast<Eigen::Index>(lm.size());
  Eigen::MatrixXd phi(3 * nl, k);
  Eigen::VectorXd r(3 * nl);
  for (Eigen::Index i = 0; i < nl; ++i) {
    if (lm[i] < 0 || lm[i] >= nv)
      throw std::invalid_argument("linear_landmark_fit: bad landmark vertex");
    for (int a = 0; a < 3; ++a) {
      phi.row(3 * i + a) = pca.components.col(3 * lm[i] + a).transpose();
      r(3 * i + a) = targets(i, a) - pca.mean(3 * lm[i] + a);
    }
  }
  Eigen::MatrixXd m = phi.transpose() * phi;
  m.diagonal() += noise * pca.variances.cwiseInverse();
  const Eigen::VectorXd b = m.ldlt().solve(phi.transpose() * r);
  const Eigen::VectorXd x = pca.reconstruct(b);
  return Eigen::Map<const MatrixXdR>(x.data(), nv, 3);
}

}  // namespace facesketch
