// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/model/statistical_model.h"

#include <algorithm>
#include <cstring>
#include <functional>
#include <sstream>
#include <stdexcept>

#include "facesketch/error.h"
#include "facesketch/io/array_archive.h"
#include "facesketch/model/model_validation.h"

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
  validate_pca_entries(a, p);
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
  try {
    validate_statistical_model(m);  // never write a file that would not load
  } catch (const Error& e) {
    throw std::invalid_argument(path + ": not saved, the model is invalid: " + e.what());
  }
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
  return load_statistical_model(path, ModelSections());
}

namespace {

/// The archive entries `sections` leaves out: deformation groups' components by index (the
/// group names come from a header scan), the vertex PCA's components, the detector.
std::function<bool(const std::string&)> skipped_entries(const std::string& path,
                                                        const ModelSections& sections) {
  std::vector<std::string> skip_prefixes;
  if (!sections.all_groups) {
    const auto names = split(ArrayArchive::peek_string(path, "deformation.groups"));
    for (const auto& g : sections.groups)
      if (std::find(names.begin(), names.end(), g) == names.end())
        throw std::invalid_argument(path + ": the model has no deformation group '" + g + "'");
    for (size_t i = 0; i < names.size(); ++i)
      if (std::find(sections.groups.begin(), sections.groups.end(), names[i]) ==
          sections.groups.end())
        skip_prefixes.push_back("deformation." + std::to_string(i) + ".");
  }
  const bool vertex_pca = sections.vertex_pca, detector = sections.detector;
  return [skip_prefixes, vertex_pca, detector](const std::string& name) {
    if (!detector && name.rfind("detector.", 0) == 0) return true;
    if (!vertex_pca && name == "vertex_pca.components") return true;
    const auto ends_with = [&](const char* suffix) {
      const size_t n = std::strlen(suffix);
      return name.size() >= n && name.compare(name.size() - n, n, suffix) == 0;
    };
    if (!ends_with(".components")) return false;
    for (const auto& p : skip_prefixes)
      if (name.rfind(p, 0) == 0) return true;
    return false;
  };
}

/// A PCA whose components were skipped: mean, variances and total variance only.
Pca get_pca_without_components(ArrayArchive& a, const std::string& p) {
  validate_pca_entries(a, p, /*components=*/false);
  Pca pca;
  pca.mean = vec(a.matrix(p + ".mean"));
  pca.variances = vec(a.matrix(p + ".variances"));
  pca.total_variance = a.matrix(p + ".total_variance")(0, 0);
  Eigen::Index rows = 0, cols = 0;
  if (!a.skipped(p + ".components", &rows, &cols))
    throw Error("model file: section " + p + ": no components");
  if (rows != pca.variances.size() || cols != pca.mean.size())
    throw Error("model file: section " + p + ": components are " + std::to_string(rows) + "x" +
                std::to_string(cols) + " (expected " + std::to_string(pca.variances.size()) + "x" +
                std::to_string(pca.mean.size()) + ")");
  pca.components.resize(0, pca.mean.size());
  return pca;
}

}  // namespace

StatisticalModel load_statistical_model(const std::string& path, const ModelSections& sections) {
  ArrayArchive a =
      ArrayArchive::load(path, StatisticalModel::kKind, StatisticalModel::kFormatVersion,
                         skipped_entries(path, sections));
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
    m.vertex_pca = a.has("vertex_pca.components") ? get_pca(a, "vertex_pca")
                                                  : get_pca_without_components(a, "vertex_pca");
    const auto groups = split(a.string("deformation.groups"));
    for (size_t g = 0; g < groups.size(); ++g) {
      const std::string p = "deformation." + std::to_string(g);
      DeformationPca d;
      d.group = groups[g];
      d.subjects = ints(a.int_matrix(p + ".subjects"));
      d.loaded = a.has(p + ".stretch.components");
      d.log_rotation = d.loaded ? get_pca(a, p + ".log_rotation")
                                : get_pca_without_components(a, p + ".log_rotation");
      d.stretch =
          d.loaded ? get_pca(a, p + ".stretch") : get_pca_without_components(a, p + ".stretch");
      m.deformation.push_back(std::move(d));
    }
    m.skin_tones.weights = vec(a.matrix("skin_tones.weights"));
    m.skin_tones.means = a.matrix("skin_tones.means");
    m.skin_tones.covariances = a.matrix("skin_tones.covariances");
    m.skin_tone_likelihood = a.matrix("skin_tones.likelihood");
    m.metadata_json = a.string("metadata");
    if (a.has("detector.header")) m.detector = get_active_shape_model(a, "detector.");
    validate_statistical_model(m, /*partial=*/!sections.all_groups || !sections.vertex_pca);
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  return m;
}

}  // namespace facesketch
