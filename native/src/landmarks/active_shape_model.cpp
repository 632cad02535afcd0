// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/landmarks/active_shape_model.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "asm_common.h"
#include "facesketch/error.h"
#include "facesketch/io/archive_validation.h"
#include "facesketch/landmarks/procrustes_2d.h"
#include "facesketch/prior/pca_validation.h"

namespace facesketch {

int canonical_image_size(const ActiveShapeModelOptions& options) {
  const int unit = 1 << std::max(0, options.levels - 1);
  const int s = static_cast<int>(std::ceil(1.5 * options.canonical_face_size / unit)) * unit;
  return std::max(unit, s);
}

int ActiveShapeModel::canonical_image_size() const {
  return facesketch::canonical_image_size(options);
}

MatrixXiR landmark_contour_neighbours_83() {
  MatrixXiR nb(83, 2);
  auto loop = [&](int first, int count) {
    for (int i = 0; i < count; ++i) {
      nb(first + i, 0) = first + (i + count - 1) % count;
      nb(first + i, 1) = first + (i + 1) % count;
    }
  };
  auto chain = [&](int first, int count) {
    for (int i = 0; i < count; ++i) {
      nb(first + i, 0) = first + std::max(0, i - 1);
      nb(first + i, 1) = first + std::min(count - 1, i + 1);
    }
  };
  loop(0, 8);          // eye_left
  loop(8, 8);          // eye_right
  loop(16, 10);        // brow_left
  loop(26, 10);        // brow_right
  chain(36, 11);       // nose side points, right upper bridge .. subnasale .. left upper bridge
  nb(47, 0) = 36 + 3;  // nose tip: between the alar wings
  nb(47, 1) = 36 + 7;
  loop(48, 12);   // outer lip contour
  loop(60, 8);    // inner lip contour
  chain(68, 15);  // outline, right temple .. chin .. left temple
  return nb;
}

namespace {

void check_options(const ActiveShapeModelOptions& o) {
  if (o.levels < 1 || o.levels > 6 || o.profile_half_length < 1 || o.profile_half_length > 20 ||
      o.search_half_length < 1 || o.search_half_length > 20 || !(o.canonical_face_size >= 32) ||
      !(o.canonical_face_size <= 2048) || !(o.blur_sigma >= 0) || !(o.blur_sigma <= 100) ||
      !(o.min_explained_variance > 0) || !(o.min_explained_variance <= 1) ||
      o.max_shape_components < 1 || !(o.covariance_regularization >= 0))
    throw std::invalid_argument("ActiveShapeModelOptions: a value is out of range (levels " +
                                std::to_string(o.levels) + ", k " +
                                std::to_string(o.profile_half_length) + ", n_s " +
                                std::to_string(o.search_half_length) + ")");
}

}  // namespace

ActiveShapeModelTrainer::ActiveShapeModelTrainer(const MatrixXiR& neighbours,
                                                 const ActiveShapeModelOptions& options)
    : neighbours_(neighbours), options_(options), profiles_(options.levels) {
  check_options(options);
  if (neighbours.cols() != 2 || neighbours.rows() < 3)
    throw std::invalid_argument("ActiveShapeModelTrainer: neighbours must be #L by 2, #L >= 3");
  if ((neighbours.array() < 0).any() || (neighbours.array() >= neighbours.rows()).any())
    throw std::invalid_argument("ActiveShapeModelTrainer: a neighbour index is out of range");
}

void ActiveShapeModelTrainer::add(const Image& sketch, const Eigen::Ref<const MatrixXdR>& points) {
  const int l = static_cast<int>(neighbours_.rows());
  if (points.rows() != l || points.cols() != 2)
    throw std::invalid_argument("ActiveShapeModelTrainer::add: expected " + std::to_string(l) +
                                " by 2 points, got " + std::to_string(points.rows()) + " by " +
                                std::to_string(points.cols()));
  if (!points.allFinite())
    throw std::invalid_argument("ActiveShapeModelTrainer::add: non-finite landmark coordinates");
  const InkLevels levels = detail::sketch_levels(sketch);
  const InkStatistics stats = ink_statistics(sketch, levels);
  if (stats.ink_pixels == 0)
    throw std::invalid_argument("ActiveShapeModelTrainer::add: the training sketch has no ink");
  const int size = canonical_image_size(options_);
  const detail::CanonicalFrame frame = detail::frame_from_ink_box(stats, options_, size);
  const std::vector<InkImage> pyramid =
      detail::canonical_pyramid(sketch, levels, frame, options_, size);
  const MatrixXdR q = frame.to_canonical(points);
  const MatrixXdR normals = detail::contour_normals(q, neighbours_);
  const int k = options_.profile_half_length, p = 2 * k + 1;
  for (int lv = 0; lv < options_.levels; ++lv) {
    MatrixXdR prof(l, p);
    const double f = 1.0 / (1 << lv);
    for (int i = 0; i < l; ++i) {
      const Eigen::Vector2d qi = q.row(i).transpose() * f;
      detail::sample_gradients(pyramid[lv], qi, normals.row(i).transpose(), k, prof.row(i).data());
      detail::normalise_profile(prof.row(i).data(), p);
    }
    profiles_[lv].push_back(std::move(prof));
  }
  const float peak = detail::peak_ink(pyramid[0]);
  Eigen::VectorXd hits(l);
  for (int i = 0; i < l; ++i)
    hits[i] = detail::ink_near(pyramid[0], peak, q.row(i).transpose(), normals.row(i).transpose(),
                               ActiveShapeModel::kInkReach)
                  ? 1.0
                  : 0.0;
  ink_hits_.push_back(std::move(hits));
  const Eigen::Vector2d box = stats.box_max - stats.box_min;
  box_aspects_.push_back(box.y() / std::max(1.0, box.x()));
  shapes_.push_back(q);
}

ActiveShapeModel ActiveShapeModelTrainer::finish() const {
  const int n = size();
  if (n < 10)
    throw std::invalid_argument("ActiveShapeModelTrainer::finish: need at least 10 examples, got " +
                                std::to_string(n));
  const int l = static_cast<int>(neighbours_.rows());
  ActiveShapeModel m;
  m.options = options_;
  m.neighbours = neighbours_;
  m.num_training_images = n;

  // shape model
  MatrixXdR stacked(n, 2 * l);
  for (int s = 0; s < n; ++s)
    stacked.row(s) = Eigen::Map<const Eigen::RowVectorXd>(shapes_[s].data(), 2 * l);
  const ProcrustesResult gpa = generalized_procrustes(stacked);
  PcaOptions po;
  po.min_explained_variance = options_.min_explained_variance;
  po.max_components = options_.max_shape_components;
  m.shape = pca(gpa.aligned, po);
  const MatrixXdR mean = Eigen::Map<const MatrixXdR>(m.shape.mean.data(), l, 2);

  // mean pose in the canonical frame
  double a = 0, b = 0;
  Eigen::Vector2d t = Eigen::Vector2d::Zero();
  for (int s = 0; s < n; ++s) {
    const Similarity2d sim = fit_similarity_2d(mean, shapes_[s]);
    a += sim.a;
    b += sim.b;
    t += sim.t;
  }
  m.pose_scale = std::hypot(a / n, b / n);
  m.pose_rotation = std::atan2(b, a);
  m.pose_translation = t / n;

  m.box_aspect = 0.0;
  for (double a : box_aspects_) m.box_aspect += a / n;
  m.ink_hit_rate = Eigen::VectorXd::Zero(l);
  for (const Eigen::VectorXd& h : ink_hits_) m.ink_hit_rate += h / n;

  // profile models
  const int p = m.profile_length();
  for (int lv = 0; lv < options_.levels; ++lv) {
    MatrixXdR mu(l, p), inv(l * p, p);
    Eigen::VectorXd p90(l);
    for (int i = 0; i < l; ++i) {
      MatrixXdR g(n, p);
      for (int s = 0; s < n; ++s) g.row(s) = profiles_[lv][s].row(i);
      const Eigen::RowVectorXd gm = g.colwise().mean();
      const MatrixXdR c = g.rowwise() - gm;
      Eigen::MatrixXd cov = (c.transpose() * c) / std::max(1, n - 1);
      const double ridge = options_.covariance_regularization * cov.trace() / p + 1e-6;
      cov.diagonal().array() += ridge;
      const Eigen::MatrixXd ci = cov.ldlt().solve(Eigen::MatrixXd::Identity(p, p));
      mu.row(i) = gm;
      inv.block(i * p, 0, p, p) = ci;
      std::vector<double> costs(n);
      for (int s = 0; s < n; ++s) {
        const Eigen::VectorXd d = c.row(s).transpose();
        costs[s] = d.dot(ci * d);
      }
      std::sort(costs.begin(), costs.end());
      p90[i] = std::max(1e-9, costs[std::min(n - 1, static_cast<int>(std::ceil(0.9 * n)) - 1)]);
    }
    m.profile_mean.push_back(std::move(mu));
    m.profile_inverse.push_back(std::move(inv));
    m.profile_cost_p90.push_back(std::move(p90));
  }
  return m;
}

// ------------------------------------------------------------------------------------------
// storage

namespace {

MatrixXdR row_of(const Eigen::VectorXd& v) { return MatrixXdR(v.transpose()); }

Eigen::VectorXd vector_of(const MatrixXdR& m) {
  return Eigen::Map<const Eigen::VectorXd>(m.data(), m.size());
}

}  // namespace

void validate_active_shape_model(const ActiveShapeModel& m, const std::string& section) {
  auto fail = [&](const std::string& what) { throw Error("section " + section + ": " + what); };
  auto shape = [](Eigen::Index r, Eigen::Index c) {
    return std::to_string(r) + "x" + std::to_string(c);
  };
  try {
    check_options(m.options);
  } catch (const std::invalid_argument& e) {
    fail(e.what());
  }
  if (m.num_training_images < 10)
    fail("trained on " + std::to_string(m.num_training_images) + " images (expected >= 10)");
  const Eigen::Index l = m.neighbours.rows();
  if (l < 3 || m.neighbours.cols() != 2)
    fail("neighbours is " + shape(l, m.neighbours.cols()) + " (expected #L by 2, #L >= 3)");
  for (Eigen::Index i = 0; i < l; ++i)
    for (int j = 0; j < 2; ++j)
      if (m.neighbours(i, j) < 0 || m.neighbours(i, j) >= l)
        fail("neighbour " + std::to_string(j) + " of landmark " + std::to_string(i) + " is " +
             std::to_string(m.neighbours(i, j)) + " (expected 0.." + std::to_string(l - 1) + ")");
  validate_pca(m.shape, 2 * l, section + ".shape", m.num_training_images - 1);
  if (m.shape.num_components() < 1) fail("the shape model has no components");
  // A Procrustes shape model (the fit iterates on it): a centred unit-norm mean, orthonormal
  // centred components, and at most the total variance of shapes of norm <= 1 about it.
  const auto centroid = [l](const double* x) {
    return Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>>(x, l, 2)
        .colwise()
        .mean()
        .norm();
  };
  if (!(std::abs(m.shape.mean.norm() - 1.0) <= 1e-6) || !(centroid(m.shape.mean.data()) <= 1e-6))
    fail("the shape mean is not centred with unit norm");
  const Eigen::Index k = m.shape.num_components();
  const Eigen::MatrixXd gram = m.shape.components * m.shape.components.transpose();
  if (!((gram - Eigen::MatrixXd::Identity(k, k)).cwiseAbs().maxCoeff() <= 1e-6))
    fail("the shape components are not orthonormal");
  for (Eigen::Index i = 0; i < k; ++i)
    if (!(centroid(m.shape.components.row(i).data()) <= 1e-6))
      fail("shape component " + std::to_string(i) + " is not centred");
  const double n = m.num_training_images;
  if (!(m.shape.total_variance <= 4.0 * n / (n - 1)))
    fail("the shape total_variance " + std::to_string(m.shape.total_variance) +
         " exceeds that of unit-norm shapes (" + std::to_string(4.0 * n / (n - 1)) + ")");
  const double size = m.canonical_image_size(), reach = 1000.0 * size;
  if (!(m.pose_scale >= size / 1000.0 && m.pose_scale <= reach) ||
      !std::isfinite(m.pose_rotation) || !(std::abs(m.pose_translation.x()) <= reach) ||
      !(std::abs(m.pose_translation.y()) <= reach))
    fail("pose (" + std::to_string(m.pose_scale) + ", " + std::to_string(m.pose_rotation) + ", " +
         std::to_string(m.pose_translation.x()) + ", " + std::to_string(m.pose_translation.y()) +
         ") is not a pose in the canonical frame");
  if (!(m.box_aspect > 0.1 && m.box_aspect < 10))
    fail("box_aspect is " + std::to_string(m.box_aspect) + " (expected 0.1..10)");
  if (m.ink_hit_rate.size() != l)
    fail("ink_hit_rate has " + std::to_string(m.ink_hit_rate.size()) + " values (expected " +
         std::to_string(l) + ")");
  if (!(m.ink_hit_rate.array() >= 0).all() || !(m.ink_hit_rate.array() <= 1 + 1e-9).all())
    fail("ink_hit_rate has a value outside [0, 1]");
  const int levels = m.options.levels, p = m.profile_length();
  if (static_cast<int>(m.profile_mean.size()) != levels ||
      static_cast<int>(m.profile_inverse.size()) != levels ||
      static_cast<int>(m.profile_cost_p90.size()) != levels)
    fail("profile models for " + std::to_string(m.profile_mean.size()) + " levels (expected " +
         std::to_string(levels) + ")");
  for (int lv = 0; lv < levels; ++lv) {
    const std::string s = std::to_string(lv);
    const MatrixXdR& mu = m.profile_mean[lv];
    const MatrixXdR& inv = m.profile_inverse[lv];
    const Eigen::VectorXd& p90 = m.profile_cost_p90[lv];
    if (mu.rows() != l || mu.cols() != p)
      fail("profile_mean." + s + " is " + shape(mu.rows(), mu.cols()) + " (expected " +
           shape(l, p) + ")");
    if (inv.rows() != l * p || inv.cols() != p)
      fail("profile_inverse." + s + " is " + shape(inv.rows(), inv.cols()) + " (expected " +
           shape(l * p, p) + ")");
    if (p90.size() != l)
      fail("profile_cost_p90." + s + " has " + std::to_string(p90.size()) + " values (expected " +
           std::to_string(l) + ")");
    if (!mu.allFinite() || !inv.allFinite())
      fail("the profile model of level " + s + " has a non-finite value");
    if (!(p90.array() > 0).all() || !p90.allFinite())
      fail("profile_cost_p90." + s + " has a value that is not finite and > 0");
  }
}

void put_active_shape_model(ArrayArchive& ar, const std::string& pre, const ActiveShapeModel& m) {
  MatrixXiR header(1, 6);
  header << static_cast<int>(ActiveShapeModel::kFormatVersion), m.options.levels,
      m.options.profile_half_length, m.options.search_half_length, m.options.max_shape_components,
      m.num_training_images;
  ar.put(pre + "header", header);
  MatrixXdR opts(1, 4);
  opts << m.options.canonical_face_size, m.options.blur_sigma, m.options.min_explained_variance,
      m.options.covariance_regularization;
  ar.put(pre + "options", opts);
  ar.put(pre + "shape.mean", row_of(m.shape.mean));
  ar.put(pre + "shape.components", m.shape.components);
  ar.put(pre + "shape.variances", row_of(m.shape.variances));
  MatrixXdR tv(1, 1);
  tv(0, 0) = m.shape.total_variance;
  ar.put(pre + "shape.total_variance", tv);
  ar.put(pre + "neighbours", m.neighbours);
  MatrixXdR pose(1, 4);
  pose << m.pose_scale, m.pose_rotation, m.pose_translation.x(), m.pose_translation.y();
  ar.put(pre + "pose", pose);
  ar.put(pre + "ink_hit_rate", row_of(m.ink_hit_rate));
  MatrixXdR aspect(1, 1);
  aspect(0, 0) = m.box_aspect;
  ar.put(pre + "box_aspect", aspect);
  for (size_t lv = 0; lv < m.profile_mean.size(); ++lv) {
    const std::string s = std::to_string(lv);
    ar.put(pre + "profile_mean." + s, m.profile_mean[lv]);
    ar.put(pre + "profile_inverse." + s, m.profile_inverse[lv]);
    ar.put(pre + "profile_cost_p90." + s, row_of(m.profile_cost_p90[lv]));
  }
}

ActiveShapeModel get_active_shape_model(const ArrayArchive& ar, const std::string& pre) {
  const std::string section =
      !pre.empty() && pre.back() == '.' ? pre.substr(0, pre.size() - 1) : pre;
  // entry shapes first, so every read below is in bounds
  validate_int_vector_entry(ar, pre + "header", section, 6);
  const MatrixXiR& h = ar.int_matrix(pre + "header");
  if (h(0, 0) != static_cast<int>(ActiveShapeModel::kFormatVersion))
    throw Error("section " + section + ": detector version " + std::to_string(h(0, 0)) +
                ", this FaceSketch reads version " +
                std::to_string(ActiveShapeModel::kFormatVersion) +
                ": rebuild the model with tools/facesketch build-model");
  ActiveShapeModel m;
  m.options.levels = h(0, 1);
  m.options.profile_half_length = h(0, 2);
  m.options.search_half_length = h(0, 3);
  m.options.max_shape_components = h(0, 4);
  m.num_training_images = h(0, 5);
  validate_vector_entry(ar, pre + "options", section, 4);
  const MatrixXdR& o = ar.matrix(pre + "options");
  m.options.canonical_face_size = o(0, 0);
  m.options.blur_sigma = o(0, 1);
  m.options.min_explained_variance = o(0, 2);
  m.options.covariance_regularization = o(0, 3);
  try {
    check_options(m.options);  // before levels is used to name the profile entries
  } catch (const std::invalid_argument& e) {
    throw Error("section " + section + ": " + e.what());
  }
  validate_pca_entries(ar, pre + "shape");
  validate_vector_entry(ar, pre + "pose", section, 4);
  validate_vector_entry(ar, pre + "ink_hit_rate", section);
  validate_scalar_entry(ar, pre + "box_aspect", section);
  if (!ar.has(pre + "neighbours"))
    throw Error("section " + section + ": neighbours is missing (expected an int32 #L by 2 array)");
  for (int lv = 0; lv < m.options.levels; ++lv) {
    const std::string s = std::to_string(lv);
    validate_matrix_entry(ar, pre + "profile_mean." + s, section);
    validate_matrix_entry(ar, pre + "profile_inverse." + s, section);
    validate_vector_entry(ar, pre + "profile_cost_p90." + s, section);
  }
  try {
    m.neighbours = ar.int_matrix(pre + "neighbours");
  } catch (const Error&) {
    throw Error("section " + section + ": neighbours is not an int32 array");
  }

  m.shape.mean = vector_of(ar.matrix(pre + "shape.mean"));
  m.shape.components = ar.matrix(pre + "shape.components");
  m.shape.variances = vector_of(ar.matrix(pre + "shape.variances"));
  m.shape.total_variance = ar.matrix(pre + "shape.total_variance")(0, 0);
  const MatrixXdR& pose = ar.matrix(pre + "pose");
  m.pose_scale = pose(0, 0);
  m.pose_rotation = pose(0, 1);
  m.pose_translation = {pose(0, 2), pose(0, 3)};
  m.ink_hit_rate = vector_of(ar.matrix(pre + "ink_hit_rate"));
  m.box_aspect = ar.matrix(pre + "box_aspect")(0, 0);
  for (int lv = 0; lv < m.options.levels; ++lv) {
    const std::string s = std::to_string(lv);
    m.profile_mean.push_back(ar.matrix(pre + "profile_mean." + s));
    m.profile_inverse.push_back(ar.matrix(pre + "profile_inverse." + s));
    m.profile_cost_p90.push_back(vector_of(ar.matrix(pre + "profile_cost_p90." + s)));
  }
  validate_active_shape_model(m, section);
  return m;
}

}  // namespace facesketch
