// SPDX-License-Identifier: GPL-3.0-or-later
// Small valid models made in code (tests, fuzz seed corpora, fuzz harnesses): a statistical
// model of a 7x7 grid "face" with 24 subjects, and a detector whose arrays have the right
// shapes and plausible values (it runs, it is not trained).
#pragma once

#include <Eigen/QR>
#include <cmath>
#include <string>

#include "facesketch/landmarks/active_shape_model.h"
#include "facesketch/model/build_statistical_model.h"
#include "facesketch/model/statistical_model.h"
#include "test_support.h"

namespace facesketch::test {

/// 24 synthetic subjects on a grid mesh: smooth random bumps of a few modes, 9 landmarks in
/// 3 regions, 4 subjects per gender x ethnicity group.
inline TrainingSet synthetic_training_set(int n = 24) {
  MatrixXdR v;
  MatrixXiR f;
  grid_mesh(7, v, f);
  TrainingSet t;
  t.triangles = f;
  t.uv = v.leftCols(2);
  t.uv.rowwise() -= t.uv.colwise().minCoeff();
  t.uv /= t.uv.maxCoeff();
  const MatrixXdR c = random_matrix(n, 4, 42, 0.3);
  t.vertices.resize(n, 3 * v.rows());
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < v.rows(); ++k) {
      const double x = v(k, 0), y = v(k, 1);
      t.vertices(i, 3 * k + 0) = x * (1 + 0.1 * c(i, 0));
      t.vertices(i, 3 * k + 1) = y * (1 + 0.1 * c(i, 1));
      t.vertices(i, 3 * k + 2) =
          v(k, 2) + c(i, 2) * std::cos(0.4 * x) + c(i, 3) * std::sin(0.3 * y);
    }
  t.landmark_vertices = {0, 3, 6, 21, 24, 27, 42, 45, 48};
  for (size_t l = 0; l < t.landmark_vertices.size(); ++l)
    t.landmark_names.push_back("lm" + std::to_string(l));
  t.regions = {{"left", {0, 3, 6}}, {"middle", {1, 4, 7}}, {"right", {2, 5, 8}}};
  for (int i = 0; i < n; ++i) {
    t.gender.push_back(i % 2);
    t.ethnicity.push_back((i / 2) % 3);
  }
  t.age = Eigen::VectorXd::LinSpaced(n, 20, 70);
  t.tones = random_matrix(n, 3, 43, 0.05);
  t.tones.array() += 0.5;
  return t;
}

/// A detector for `landmarks` points on a closed loop with valid, plausible arrays: 2 levels,
/// profiles of 7 samples, a 48-pixel canonical image, 3 shape modes.
inline ActiveShapeModel synthetic_detector(int landmarks, std::uint64_t seed = 7) {
  ActiveShapeModel m;
  m.options.levels = 2;
  m.options.profile_half_length = 3;
  m.options.search_half_length = 2;
  m.options.canonical_face_size = 32;
  m.options.blur_sigma = 1.0;
  m.options.max_shape_components = 8;
  m.num_training_images = 12;
  const int l = landmarks, p = m.profile_length();
  m.neighbours.resize(l, 2);
  for (int i = 0; i < l; ++i) m.neighbours.row(i) << (i + l - 1) % l, (i + 1) % l;
  m.shape.mean.resize(2 * l);
  for (int i = 0; i < l; ++i) {  // an ellipse, centred, unit norm
    const double a = 2 * M_PI * i / l;
    m.shape.mean[2 * i] = std::cos(a);
    m.shape.mean[2 * i + 1] = 1.2 * std::sin(a);
  }
  m.shape.mean.normalize();
  // orthonormal centred components (as a Procrustes PCA's): QR of centred random columns
  Eigen::MatrixXd r = random_matrix(2 * l, 3, seed);
  for (int c = 0; c < 2; ++c)
    for (int j = 0; j < 3; ++j) {
      double mean = 0;
      for (int i = 0; i < l; ++i) mean += r(2 * i + c, j) / l;
      for (int i = 0; i < l; ++i) r(2 * i + c, j) -= mean;
    }
  const Eigen::MatrixXd q = Eigen::HouseholderQR<Eigen::MatrixXd>(r).householderQ();
  m.shape.components = q.leftCols(3).transpose();
  m.shape.variances = Eigen::Vector3d(0.01, 0.005, 0.002);
  m.shape.total_variance = 0.02;
  m.pose_scale = 16.0 * std::sqrt(static_cast<double>(l));
  m.pose_translation = {24.0, 24.0};
  m.box_aspect = 1.2;
  m.ink_hit_rate = Eigen::VectorXd::Constant(l, 0.95);
  for (int lv = 0; lv < m.options.levels; ++lv) {
    m.profile_mean.push_back(random_matrix(l, p, seed + 1 + lv, 0.05));
    MatrixXdR inv = MatrixXdR::Zero(l * p, p);
    for (int i = 0; i < l; ++i) inv.block(i * p, 0, p, p).setIdentity();
    m.profile_inverse.push_back(std::move(inv));
    m.profile_cost_p90.push_back(Eigen::VectorXd::Constant(l, 5.0));
  }
  return m;
}

/// The synthetic statistical model (7 deformation groups), optionally with a detector.
inline StatisticalModel synthetic_model(bool with_detector = true) {
  BuildOptions o;
  o.min_group_size = 4;
  StatisticalModel m = build_statistical_model(synthetic_training_set(), o);
  m.metadata_json = "{\"synthetic\": true}";
  if (with_detector) m.detector = synthetic_detector(static_cast<int>(m.landmark_vertices.size()));
  return m;
}

}  // namespace facesketch::test
