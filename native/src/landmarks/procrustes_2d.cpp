// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/landmarks/procrustes_2d.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace facesketch {

double Similarity2d::scale() const { return std::hypot(a, b); }
double Similarity2d::rotation() const { return std::atan2(b, a); }

MatrixXdR Similarity2d::apply(const Eigen::Ref<const MatrixXdR>& p) const {
  if (p.cols() != 2) throw std::invalid_argument("Similarity2d::apply: expected #L by 2 points");
  MatrixXdR out(p.rows(), 2);
  for (Eigen::Index i = 0; i < p.rows(); ++i) {
    out(i, 0) = a * p(i, 0) - b * p(i, 1) + t.x();
    out(i, 1) = b * p(i, 0) + a * p(i, 1) + t.y();
  }
  return out;
}

Similarity2d Similarity2d::inverse() const {
  const double d = a * a + b * b;
  if (!(d > 0)) throw std::invalid_argument("Similarity2d::inverse: zero scale");
  Similarity2d inv;
  inv.a = a / d;
  inv.b = -b / d;
  inv.t = {-(inv.a * t.x() - inv.b * t.y()), -(inv.b * t.x() + inv.a * t.y())};
  return inv;
}

Similarity2d fit_similarity_2d(const Eigen::Ref<const MatrixXdR>& from,
                               const Eigen::Ref<const MatrixXdR>& to,
                               const Eigen::VectorXd& weights) {
  const Eigen::Index n = from.rows();
  if (from.cols() != 2 || to.cols() != 2 || to.rows() != n)
    throw std::invalid_argument("fit_similarity_2d: expected two #L by 2 point sets, got " +
                                std::to_string(from.rows()) + "x" + std::to_string(from.cols()) +
                                " and " + std::to_string(to.rows()) + "x" +
                                std::to_string(to.cols()));
  if (weights.size() != 0 && weights.size() != n)
    throw std::invalid_argument("fit_similarity_2d: " + std::to_string(weights.size()) +
                                " weights for " + std::to_string(n) + " points");
  Eigen::VectorXd w = weights.size() ? weights : Eigen::VectorXd::Ones(n);
  if ((w.array() < 0).any() || !w.allFinite())
    throw std::invalid_argument("fit_similarity_2d: weights must be finite and non-negative");
  if ((w.array() > 0).count() < 2)
    throw std::invalid_argument("fit_similarity_2d: need at least 2 weighted points");
  const double sw = w.sum();
  Eigen::Vector2d cf = Eigen::Vector2d::Zero(), ct = Eigen::Vector2d::Zero();
  for (Eigen::Index i = 0; i < n; ++i) {
    cf += w[i] * from.row(i).transpose();
    ct += w[i] * to.row(i).transpose();
  }
  cf /= sw;
  ct /= sw;
  double sxx = 0, sa = 0, sb = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector2d x = from.row(i).transpose() - cf;
    const Eigen::Vector2d y = to.row(i).transpose() - ct;
    sxx += w[i] * x.squaredNorm();
    sa += w[i] * x.dot(y);
    sb += w[i] * (x.x() * y.y() - x.y() * y.x());
  }
  if (!(sxx > 0)) throw std::invalid_argument("fit_similarity_2d: the source points coincide");
  Similarity2d s;
  s.a = sa / sxx;
  s.b = sb / sxx;
  s.t = ct - Eigen::Vector2d(s.a * cf.x() - s.b * cf.y(), s.b * cf.x() + s.a * cf.y());
  return s;
}

namespace {

MatrixXdR as_points(const Eigen::Ref<const MatrixXdR>& row) {
  return Eigen::Map<const MatrixXdR>(row.data(), row.cols() / 2, 2);
}

void normalise(MatrixXdR& shape) {
  shape.rowwise() -= shape.colwise().mean();
  const double n = shape.norm();
  if (!(n > 0)) throw std::invalid_argument("generalized_procrustes: a degenerate shape");
  shape /= n;
}

}  // namespace

ProcrustesResult generalized_procrustes(const Eigen::Ref<const MatrixXdR>& shapes,
                                        int max_iterations, double tolerance, bool tangent_space) {
  const Eigen::Index n = shapes.rows(), d = shapes.cols();
  if (n < 2 || d < 4 || d % 2 != 0)
    throw std::invalid_argument(
        "generalized_procrustes: expected #N >= 2 shapes of 2·#L columns, "
        "got " +
        std::to_string(n) + "x" + std::to_string(d));
  if (!shapes.allFinite())
    throw std::invalid_argument("generalized_procrustes: non-finite coordinates");
  const Eigen::Index l = d / 2;
  ProcrustesResult r;
  MatrixXdR reference = as_points(shapes.row(0));
  normalise(reference);
  r.mean = reference;
  r.aligned.resize(n, d);
  for (int it = 0; it < std::max(1, max_iterations); ++it) {
    for (Eigen::Index k = 0; k < n; ++k) {
      const MatrixXdR s = as_points(shapes.row(k));
      const MatrixXdR a = fit_similarity_2d(s, r.mean).apply(s);
      r.aligned.row(k) = Eigen::Map<const Eigen::RowVectorXd>(a.data(), d);
    }
    MatrixXdR mean =
        Eigen::Map<const MatrixXdR>(Eigen::RowVectorXd(r.aligned.colwise().mean()).data(), l, 2);
    normalise(mean);
    // keep the orientation of the first shape: rotate the new mean onto the reference
    const Similarity2d rot = fit_similarity_2d(mean, reference);
    Similarity2d pure;
    pure.a = std::cos(rot.rotation());
    pure.b = std::sin(rot.rotation());
    mean = pure.apply(mean);
    normalise(mean);
    const double change = (mean - r.mean).norm();
    r.mean = mean;
    r.iterations = it + 1;
    if (change < tolerance) break;
  }
  for (Eigen::Index k = 0; k < n; ++k) {
    const MatrixXdR s = as_points(shapes.row(k));
    MatrixXdR a = fit_similarity_2d(s, r.mean).apply(s);
    if (tangent_space) {
      const double dot = (a.array() * r.mean.array()).sum();
      if (dot > 0) a /= dot;
    }
    r.aligned.row(k) = Eigen::Map<const Eigen::RowVectorXd>(a.data(), d);
  }
  return r;
}

}  // namespace facesketch
