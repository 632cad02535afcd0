// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/model/model_validation.h"

#include <Eigen/Cholesky>
#include <cmath>
#include <set>
#include <string>
#include <vector>

#include "../validation_checks.h"
#include "facesketch/error.h"
#include "facesketch/model/build_statistical_model.h"

namespace facesketch {

using namespace detail;

// ---------------------------------------------------------------------------- the model

void validate_template(const StatisticalModel& m) {
  const std::string s = "template";
  const Eigen::Index nv = m.mean_vertices.rows();
  if (nv < 3) fail(s, "mean_vertices has " + std::to_string(nv) + " rows (expected >= 3)");
  expect_shape(m.mean_vertices, nv, 3, s, "mean_vertices");
  expect_finite(m.mean_vertices, s, "mean_vertices");
  if (m.triangles.rows() < 1) fail(s, "triangles is empty (expected #F >= 1 by 3)");
  expect_shape(m.triangles, m.triangles.rows(), 3, s, "triangles");
  for (Eigen::Index t = 0; t < m.triangles.rows(); ++t)
    for (int c = 0; c < 3; ++c)
      expect_index(m.triangles(t, c), nv, s,
                   "triangle " + std::to_string(t) + " vertex " + std::to_string(c));
  expect_shape(m.uv, nv, 2, s, "uv", "#V by 2");
  expect_finite(m.uv, s, "uv");
  for (Eigen::Index v = 0; v < nv; ++v)
    if (!((m.uv.row(v).array() >= -1.0).all() && (m.uv.row(v).array() <= 2.0).all()))
      fail(s, "uv of vertex " + std::to_string(v) + " is (" + std::to_string(m.uv(v, 0)) + ", " +
                  std::to_string(m.uv(v, 1)) + ") (expected texture coordinates in -1..2)");
}

void validate_landmarks(const StatisticalModel& m) {
  const std::string s = "landmarks";
  const Eigen::Index nl = vector_size(m.landmark_vertices);
  if (nl < 1) fail(s, "vertices is empty (expected #L >= 1)");
  for (Eigen::Index i = 0; i < nl; ++i)
    expect_index(m.landmark_vertices[i], m.mean_vertices.rows(), s,
                 "vertex of landmark " + std::to_string(i));
  expect_count(vector_size(m.landmark_names), nl, s, "names", "one per landmark vertex");
}

void validate_subjects(const StatisticalModel& m) {
  const std::string s = "subjects";
  const Eigen::Index n = vector_size(m.subject_gender);
  if (n < 2) fail(s, "gender has " + std::to_string(n) + " values (expected #N >= 2 subjects)");
  const Eigen::Index nl = vector_size(m.landmark_vertices);
  expect_shape(m.subject_landmarks, n, 3 * nl, s, "landmarks", "#N by 3·#L");
  expect_finite(m.subject_landmarks, s, "landmarks");
  expect_count(vector_size(m.subject_ethnicity), n, s, "ethnicity", "#N");
  expect_count(m.subject_age.size(), n, s, "age", "#N");
  expect_finite(m.subject_age.transpose(), s, "age");
  expect_shape(m.subject_tones, n, 3, s, "tones", "#N by 3");
  expect_finite(m.subject_tones, s, "tones");
  for (Eigen::Index i = 0; i < n; ++i) {
    expect_index(m.subject_gender[i], 2, s, "gender of subject " + std::to_string(i));
    expect_index(m.subject_ethnicity[i], 3, s, "ethnicity of subject " + std::to_string(i));
  }
}

void validate_regions(const StatisticalModel& m) {
  const Eigen::Index nl = vector_size(m.landmark_vertices);
  const Eigen::Index n = vector_size(m.subject_gender);
  std::set<std::string> names;
  for (size_t r = 0; r < m.regions.size(); ++r) {
    const LandmarkRegion& reg = m.regions[r];
    const std::string s = "region." + std::to_string(r);
    if (reg.name.empty()) fail("regions", "region " + std::to_string(r) + " has no name");
    if (!names.insert(reg.name).second)
      fail("regions", "region '" + reg.name + "' is listed twice");
    if (reg.landmarks.empty()) fail(s, "landmarks is empty (region '" + reg.name + "')");
    for (size_t i = 0; i < reg.landmarks.size(); ++i)
      expect_index(reg.landmarks[i], nl, s,
                   "landmark " + std::to_string(i) + " of '" + reg.name + "'");
    validate_pca(reg.pca, 3 * vector_size(reg.landmarks), s + ".pca", n - 1);
  }
}

void validate_deformation(const StatisticalModel& m, bool partial) {
  const Eigen::Index n = vector_size(m.subject_gender);
  const Eigen::Index nf = m.triangles.rows();
  if (m.deformation.empty()) fail("deformation", "groups is empty (expected \"all\" first)");
  std::set<std::string> known{"all"};
  for (int g = 0; g < 2; ++g)
    for (int e = 0; e < 3; ++e) known.insert(group_name(g, e));
  std::set<std::string> seen;
  for (size_t g = 0; g < m.deformation.size(); ++g) {
    const DeformationPca& d = m.deformation[g];
    const std::string s = "deformation." + std::to_string(g);
    if (g == 0 && d.group != "all")
      fail("deformation", "group 0 is '" + d.group + "' (expected \"all\")");
    if (!known.count(d.group))
      fail("deformation", "group " + std::to_string(g) + " is '" + d.group +
                              "' (expected \"all\" or <gender>_<ethnicity>)");
    if (!seen.insert(d.group).second)
      fail("deformation", "group '" + d.group + "' is listed twice");
    const Eigen::Index size = vector_size(d.subjects);
    if (size < 2)
      fail(s, "subjects has " + std::to_string(size) + " values (expected >= 2, group '" + d.group +
                  "')");
    std::vector<bool> member(static_cast<size_t>(n), false);
    for (Eigen::Index i = 0; i < size; ++i) {
      const int subject = d.subjects[i];
      expect_index(subject, n, s, "subject " + std::to_string(i) + " of '" + d.group + "'");
      if (member[subject])
        fail(s, "subject " + std::to_string(subject) + " is listed twice in '" + d.group + "'");
      member[subject] = true;
      if (d.group != "all") {
        const std::string labels =
            group_name(m.subject_gender[subject], m.subject_ethnicity[subject]);
        if (labels != d.group)
          fail(s, "subject " + std::to_string(subject) + " is " + labels + ", not in group '" +
                      d.group + "'");
      }
    }
    if (!d.loaded && !partial) fail(s, "the components of group '" + d.group + "' are missing");
    validate_pca(d.log_rotation, 3 * nf, s + ".log_rotation", size - 1, d.loaded);
    validate_pca(d.stretch, 6 * nf, s + ".stretch", size - 1, d.loaded);
  }
}

void validate_skin_tones(const StatisticalModel& m) {
  const std::string s = "skin_tones";
  const GaussianMixture& g = m.skin_tones;
  const Eigen::Index k = g.weights.size(), d = m.subject_tones.cols();
  if (k < 1) fail(s, "weights is empty (expected #K >= 1 tones)");
  expect_finite(g.weights.transpose(), s, "weights");
  for (Eigen::Index c = 0; c < k; ++c)
    if (g.weights[c] < 0)
      fail(s, "weight " + std::to_string(c) + " is " + std::to_string(g.weights[c]) +
                  " (expected >= 0)");
  if (!(std::abs(g.weights.sum() - 1.0) <= 1e-6))
    fail(s, "the weights sum to " + std::to_string(g.weights.sum()) + " (expected 1)");
  expect_shape(g.means, k, d, s, "means", "#K tones by the tone dimension");
  expect_finite(g.means, s, "means");
  expect_shape(g.covariances, k, d * d, s, "covariances", "#K by D·D");
  expect_finite(g.covariances, s, "covariances");
  for (Eigen::Index c = 0; c < k; ++c) {
    const Eigen::MatrixXd sigma = Eigen::Map<const MatrixXdR>(g.covariances.row(c).data(), d, d);
    const double scale = std::max(1e-300, sigma.cwiseAbs().maxCoeff());
    const Eigen::LLT<Eigen::MatrixXd> llt(sigma);
    if ((sigma - sigma.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale ||
        llt.info() != Eigen::Success || !(llt.matrixLLT().diagonal().minCoeff() > 0))
      fail(s, "covariance " + std::to_string(c) + " is not symmetric positive definite");
  }
  const Eigen::Index n = vector_size(m.subject_gender);
  const MatrixXdR& psi = m.skin_tone_likelihood;
  expect_shape(psi, n, k, s, "likelihood", "#N subjects by #K tones");
  expect_finite(psi, s, "likelihood");
  for (Eigen::Index i = 0; i < n; ++i) {
    if (psi.row(i).minCoeff() < 0 || psi.row(i).maxCoeff() > 1 + 1e-9)
      fail(s, "likelihood row " + std::to_string(i) + " has a value outside [0, 1]");
    if (!(std::abs(psi.row(i).sum() - 1.0) <= 1e-6))
      fail(s, "likelihood row " + std::to_string(i) + " sums to " +
                  std::to_string(psi.row(i).sum()) + " (expected 1)");
  }
}

void validate_statistical_model(const StatisticalModel& m, bool partial) {
  validate_template(m);
  validate_landmarks(m);
  validate_subjects(m);
  const Eigen::Index n = vector_size(m.subject_gender);
  const Eigen::Index nl = vector_size(m.landmark_vertices);
  validate_pca(m.landmark_pca, 3 * nl, "landmark_pca", n - 1);
  validate_regions(m);
  const bool vertex_components =
      !partial || m.vertex_pca.components.rows() != 0 || m.vertex_pca.variances.size() == 0;
  validate_pca(m.vertex_pca, 3 * m.mean_vertices.rows(), "vertex_pca", n - 1, vertex_components);
  validate_deformation(m, partial);
  validate_skin_tones(m);
  if (!m.detector.empty()) {
    validate_active_shape_model(m.detector, "detector");
    if (m.detector.num_landmarks() != nl)
      fail("detector", "neighbours has " + std::to_string(m.detector.num_landmarks()) +
                           " rows (expected " + std::to_string(nl) + ": one per landmark)");
  }
}

}  // namespace facesketch
