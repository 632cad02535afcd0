// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/prior/statistical_model.h"

#include <sstream>

#include "facesketch/error.h"
#include "facesketch/io/array_archive.h"

namespace facesketch {
namespace {

MatrixXiR ints(const std::vector<int>& v) {
  MatrixXiR m(1, static_cast<Eigen::Index>(v.size()));
  for (size_t i = 0; i < v.size(); ++i) m(0, static_cast<Eigen::Index>(i)) = v[i];
  return m;
}

std::vector<int> ints(const MatrixXiR& m) {
  return std::vector<int>(m.data(), m.data() + m.size());
}

MatrixXdR row(const Eigen::VectorXd& v) { return MatrixXdR(v.transpose()); }

Eigen::VectorXd vec(const MatrixXdR& m) {
  return Eigen::Map<const Eigen::VectorXd>(m.data(), m.size());
}

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? "\n" : "") + v[i];
  return s;
}

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  if (s.empty()) return out;
  std::stringstream ss(s);
  std::string line;
  while (std::getline(ss, line)) out.push_back(line);
  return out;
}

void put_pca(ArrayArchive& a, const std::string& p, const Pca& pca) {
  a.put(p + ".mean", row(pca.mean));
  a.put(p + ".components", pca.components);
  a.put(p + ".variances", row(pca.variances));
  a.put(p + ".total_variance", MatrixXdR(MatrixXdR::Constant(1, 1, pca.total_variance)));
}

Pca get_pca(ArrayArchive& a, const std::string& p) {
  Pca pca;
  pca.mean = vec(a.matrix(p + ".mean"));
  pca.components = a.take_matrix(p + ".components");
  pca.variances = vec(a.matrix(p + ".variances"));
  pca.total_variance = a.matrix(p + ".total_variance")(0, 0);
  if (pca.components.cols() != pca.mean.size() || pca.variances.size() != pca.components.rows())
    throw Error("model file: inconsistent PCA '" + p + "'");
  return pca;
}

}  // namespace

void save_statistical_model(const StatisticalModel& m, const std::string& path) {
  ArrayArchive a;
  a.put("template.mean_vertices", m.mean_vertices);
  a.put("template.triangles", m.triangles);
  a.put("template.uv", m.uv);
  a.put("landmarks.vertices", ints(m.landmark_vertices));
  a.put_string("landmarks.names", join(m.landmark_names));
  a.put("subjects.landmarks", m.subject_landmarks);
  a.put("subjects.gender", ints(m.subject_gender));
  a.put("subjects.ethnicity", ints(m.subject_ethnicity));
  a.put("subjects.age", row(m.subject_age));
  a.put("subjects.tones", m.subject_tones);
  put_pca(a, "landmark_pca", m.landmark_pca);
  std::vector<std::string> region_names;
  for (size_t r = 0; r < m.regions.size(); ++r) {
    const std::string p = "region." + std::to_string(r);
    region_names.push_back(m.regions[r].name);
    a.put(p + ".landmarks", ints(m.regions[r].landmarks));
    put_pca(a, p + ".pca", m.regions[r].pca);
  }
  a.put_string("regions.names", join(region_names));
  put_pca(a, "vertex_pca", m.vertex_pca);
  std::vector<std::string> groups;
  for (size_t g = 0; g < m.deformation.size(); ++g) {
    const std::string p = "deformation." + std::to_string(g);
    groups.push_back(m.deformation[g].group);
    a.put(p + ".subjects", ints(m.deformation[g].subjects));
    put_pca(a, p + ".log_rotation", m.deformation[g].log_rotation);
    put_pca(a, p + ".stretch", m.deformation[g].stretch);
  }
  a.put_string("deformation.groups", join(groups));
  a.put("skin_tones.weights", row(m.skin_tones.weights));
  a.put("skin_tones.means", m.skin_tones.means);
  a.put("skin_tones.covariances", m.skin_tones.covariances);
  a.put("skin_tones.likelihood", m.skin_tone_likelihood);
  a.put_string("metadata", m.metadata_json);
  if (!m.detector.empty()) put_active_shape_model(a, "detector.", m.detector);
  a.save(path, StatisticalModel::kKind, StatisticalModel::kFormatVersion);
}

StatisticalModel load_statistical_model(const std::string& path) {
  ArrayArchive a =
      ArrayArchive::load(path, StatisticalModel::kKind, StatisticalModel::kFormatVersion);
  StatisticalModel m;
  try {
    m.mean_vertices = a.matrix("template.mean_vertices");
    m.triangles = a.int_matrix("template.triangles");
    m.uv = a.matrix("template.uv");
    m.landmark_vertices = ints(a.int_matrix("landmarks.vertices"));
    m.landmark_names = split(a.string("landmarks.names"));
    m.subject_landmarks = a.matrix("subjects.landmarks");
    m.subject_gender = ints(a.int_matrix("subjects.gender"));
    m.subject_ethnicity = ints(a.int_matrix("subjects.ethnicity"));
    m.subject_age = vec(a.matrix("subjects.age"));
    m.subject_tones = a.matrix("subjects.tones");
    m.landmark_pca = get_pca(a, "landmark_pca");
    const auto region_names = split(a.string("regions.names"));
    for (size_t r = 0; r < region_names.size(); ++r) {
      const std::string p = "region." + std::to_string(r);
      LandmarkRegion reg;
      reg.name = region_names[r];
      reg.landmarks = ints(a.int_matrix(p + ".landmarks"));
      reg.pca = get_pca(a, p + ".pca");
      m.regions.push_back(std::move(reg));
    }
    m.vertex_pca = get_pca(a, "vertex_pca");
    const auto groups = split(a.string("deformation.groups"));
    for (size_t g = 0; g < groups.size(); ++g) {
      const std::string p = "deformation." + std::to_string(g);
      DeformationPca d;
      d.group = groups[g];
      d.subjects = ints(a.int_matrix(p + ".subjects"));
      d.log_rotation = get_pca(a, p + ".log_rotation");
      d.stretch = get_pca(a, p + ".stretch");
      m.deformation.push_back(std::move(d));
    }
    m.skin_tones.weights = vec(a.matrix("skin_tones.weights"));
    m.skin_tones.means = a.matrix("skin_tones.means");
    m.skin_tones.covariances = a.matrix("skin_tones.covariances");
    m.skin_tone_likelihood = a.matrix("skin_tones.likelihood");
    m.metadata_json = a.string("metadata");
    if (a.has("detector.header")) m.detector = get_active_shape_model(a, "detector.");
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  const Eigen::Index nv = m.mean_vertices.rows();
  if (m.mean_vertices.cols() != 3 || m.uv.rows() != nv || m.triangles.cols() != 3 ||
      (m.triangles.size() && (m.triangles.minCoeff() < 0 || m.triangles.maxCoeff() >= nv)))
    throw Error(path + ": inconsistent template arrays");
  for (int v : m.landmark_vertices)
    if (v < 0 || v >= nv) throw Error(path + ": landmark vertex out of range");
  if (m.landmark_names.size() != m.landmark_vertices.size())
    throw Error(path + ": landmark names do not match the landmark vertices");
  return m;
}

}  // namespace facesketch
