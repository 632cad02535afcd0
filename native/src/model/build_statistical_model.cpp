// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/model/build_statistical_model.h"

#include <stdexcept>
#include <string>

#include "facesketch/prior/deformation_gradients.h"
#include "facesketch/prior/skin_tone_likelihood.h"

namespace facesketch {

const char* const kGenderNames[2] = {"female", "male"};
const char* const kEthnicityNames[3] = {"european", "african", "asian"};

std::string group_name(int gender, int ethnicity) {
  if (gender < 0 || gender > 1 || ethnicity < 0 || ethnicity > 2)
    throw std::invalid_argument("group_name: bad labels (" + std::to_string(gender) + ", " +
                                std::to_string(ethnicity) + ")");
  return std::string(kGenderNames[gender]) + "_" + kEthnicityNames[ethnicity];
}

namespace {

void check(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument("build_statistical_model: " + what);
}

DeformationPca deformation_pca(const std::string& name, const std::vector<int>& members,
                               const MatrixXdR& log_r, const MatrixXdR& stretch, double variance) {
  DeformationPca d;
  d.group = name;
  d.subjects = members;
  MatrixXdR lr(members.size(), log_r.cols()), st(members.size(), stretch.cols());
  for (size_t i = 0; i < members.size(); ++i) {
    lr.row(static_cast<Eigen::Index>(i)) = log_r.row(members[i]);
    st.row(static_cast<Eigen::Index>(i)) = stretch.row(members[i]);
  }
  PcaOptions o;
  o.min_explained_variance = variance;
  d.log_rotation = pca(lr, o);
  d.stretch = pca(st, o);
  return d;
}

}  // namespace

const DeformationPca& StatisticalModel::deformation_group(const std::string& group) const {
  for (const auto& d : deformation)
    if (d.group == group) return d;
  throw std::invalid_argument("no deformation model for group '" + group + "'");
}

StatisticalModel build_statistical_model(const TrainingSet& data, const BuildOptions& options) {
  const Eigen::Index n = data.vertices.rows();
  const Eigen::Index nv = data.vertices.cols() / 3;
  check(n >= 2, "need at least 2 subjects");
  check(data.vertices.cols() == 3 * nv && nv >= 3, "vertices must be #N by 3·#V");
  check(data.vertices.allFinite(), "vertices contain NaN or inf");
  check(data.triangles.cols() == 3 && data.triangles.rows() > 0, "triangles must be #F by 3");
  check(data.triangles.minCoeff() >= 0 && data.triangles.maxCoeff() < nv,
        "triangle index out of range");
  check(data.uv.rows() == nv && data.uv.cols() == 2, "uv must be #V by 2");
  check(static_cast<Eigen::Index>(data.gender.size()) == n &&
            static_cast<Eigen::Index>(data.ethnicity.size()) == n && data.age.size() == n,
        "gender, ethnicity and age need one entry per subject");
  check(data.tones.rows() == n && data.tones.cols() == 3, "tones must be #N by 3");
  check(data.landmark_names.size() == data.landmark_vertices.size(),
        "one landmark name per landmark vertex");
  for (int v : data.landmark_vertices) check(v >= 0 && v < nv, "landmark vertex out of range");
  for (int g : data.gender) check(g == 0 || g == 1, "gender must be 0 or 1");
  for (int e : data.ethnicity) check(e >= 0 && e <= 2, "ethnicity must be 0, 1 or 2");

  StatisticalModel m;
  m.triangles = data.triangles;
  m.uv = data.uv;
  m.landmark_vertices = data.landmark_vertices;
  m.landmark_names = data.landmark_names;
  m.subject_gender = data.gender;
  m.subject_ethnicity = data.ethnicity;
  m.subject_age = data.age;
  m.subject_tones = data.tones;

  const Eigen::RowVectorXd mean_flat = data.vertices.colwise().mean();
  m.mean_vertices = Eigen::Map<const MatrixXdR>(mean_flat.data(), nv, 3);

  // Landmarks: gather the 83 vertices of every subject.
  const Eigen::Index nl = static_cast<Eigen::Index>(data.landmark_vertices.size());
  m.subject_landmarks.resize(n, 3 * nl);
  for (Eigen::Index l = 0; l < nl; ++l)
    m.subject_landmarks.middleCols(3 * l, 3) =
        data.vertices.middleCols(3 * data.landmark_vertices[l], 3);

  PcaOptions lo;
  lo.min_explained_variance = options.landmark_variance;
  m.landmark_pca = pca(m.subject_landmarks, lo);

  PcaOptions ro;
  ro.min_explained_variance = options.region_variance;
  for (const auto& [name, ids] : data.regions) {
    check(!ids.empty(), "region '" + name + "' has no landmarks");
    LandmarkRegion r;
    r.name = name;
    r.landmarks = ids;
    MatrixXdR sub(n, 3 * static_cast<Eigen::Index>(ids.size()));
    for (size_t i = 0; i < ids.size(); ++i) {
      check(ids[i] >= 0 && ids[i] < nl, "region '" + name + "' has a bad landmark index");
      sub.middleCols(3 * static_cast<Eigen::Index>(i), 3) =
          m.subject_landmarks.middleCols(3 * ids[i], 3);
    }
    r.pca = pca(sub, ro);
    m.regions.push_back(std::move(r));
  }

  PcaOptions vo;
  vo.min_explained_variance = options.vertex_variance;
  m.vertex_pca = pca(data.vertices, vo);

  // Deformation gradients relative to the mean face, split into log R and S.
  const Eigen::Index nf = data.triangles.rows();
  MatrixXdR log_r(n, 3 * nf), stretch(n, 6 * nf);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::RowVectorXd row = data.vertices.row(i);
    const MatrixXdR subject = Eigen::Map<const MatrixXdR>(row.data(), nv, 3);
    const MatrixXdR grads = deformation_gradients(m.mean_vertices, subject, data.triangles);
    const DeformationFeatures f = deformation_features(grads);
    log_r.row(i) = Eigen::Map<const Eigen::RowVectorXd>(f.log_rotation.data(), 3 * nf);
    stretch.row(i) = Eigen::Map<const Eigen::RowVectorXd>(f.stretch.data(), 6 * nf);
  }
  std::vector<int> all(n);
  for (Eigen::Index i = 0; i < n; ++i) all[i] = static_cast<int>(i);
  m.deformation.push_back(
      deformation_pca("all", all, log_r, stretch, options.deformation_variance));
  for (int g = 0; g < 2; ++g)
    for (int e = 0; e < 3; ++e) {
      std::vector<int> members;
      for (Eigen::Index i = 0; i < n; ++i)
        if (data.gender[i] == g && data.ethnicity[i] == e) members.push_back(static_cast<int>(i));
      if (static_cast<int>(members.size()) < std::max(2, options.min_group_size)) continue;
      m.deformation.push_back(
          deformation_pca(group_name(g, e), members, log_r, stretch, options.deformation_variance));
    }

  // Skin tones: GMM over the forehead colours, ψ against its components.
  GaussianMixtureOptions tone_options = options.skin_tone;
  if (tone_options.sort_key.size() == 0)
    tone_options.sort_key = Eigen::Vector3d(0.2126, 0.7152, 0.0722);  // light to dark (Rec. 709)
  const GaussianMixtureFit fit = fit_gaussian_mixture(data.tones, tone_options);
  m.skin_tones = fit.mixture;
  m.skin_tone_likelihood = skin_tone_likelihood(m.skin_tones, data.tones);
  return m;
}

}  // namespace facesketch
