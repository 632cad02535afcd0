// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "facesketch/error.h"
#include "facesketch/io/array_archive.h"
#include "facesketch/model/build_statistical_model.h"
#include "facesketch/prior/deformation_gradients.h"
#include "facesketch/prior/eigen_surfaces.h"
#include "facesketch/surface/deformation_gradient_solver.h"
#include "test_models.h"

using namespace facesketch;

namespace {

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("facesketch_test_" + name)).string();
}

}  // namespace

TEST(StatisticalModel, LandmarkPcaKeepsEnoughVarianceAndReconstructsSubjects) {
  const TrainingSet t = test::synthetic_training_set();
  BuildOptions o;
  o.min_group_size = 4;
  const StatisticalModel m = build_statistical_model(t, o);
  EXPECT_GE(m.landmark_pca.explained_variance(), 0.95);
  // For training data the mean squared PCA residual is exactly the discarded variance (≤ 5%).
  double residual = 0.0;
  for (int i = 0; i < m.num_subjects(); ++i) {
    const Eigen::VectorXd x = m.subject_landmarks.row(i).transpose();
    residual += (m.landmark_pca.reconstruct(m.landmark_pca.project(x)) - x).squaredNorm();
  }
  residual /= m.num_subjects() - 1;
  const double discarded = m.landmark_pca.total_variance - m.landmark_pca.variances.sum();
  EXPECT_NEAR(residual, discarded, 1e-9 * m.landmark_pca.total_variance);
  EXPECT_LE(residual, 0.05 * m.landmark_pca.total_variance + 1e-12);
  ASSERT_EQ(m.regions.size(), 3u);
  EXPECT_EQ(m.regions[0].pca.dimension(), 9);
  // Groups: "all" plus the 6 gender × ethnicity groups of 4 subjects.
  ASSERT_EQ(m.deformation.size(), 7u);
  EXPECT_EQ(m.deformation[0].group, "all");
  EXPECT_EQ(m.deformation_group("male_asian").subjects.size(), 4u);
  EXPECT_EQ(m.skin_tones.num_components(), 10);
  for (int i = 0; i < m.skin_tone_likelihood.rows(); ++i)
    EXPECT_NEAR(m.skin_tone_likelihood.row(i).sum(), 1.0, 1e-9);
}

TEST(StatisticalModel, DeformationPcaOfTheMeanFaceSubjectsRecoversThem) {
  const TrainingSet t = test::synthetic_training_set();
  BuildOptions o;
  o.deformation_variance = 1.0;
  const StatisticalModel m = build_statistical_model(t, o);
  const DeformationPca& all = m.deformation[0];
  const Eigen::Index nf = m.num_triangles();
  const DeformationGradientSolver solver(m.mean_vertices, m.triangles, {});
  for (int i : {0, 5, 17}) {
    const Eigen::RowVectorXd row = t.vertices.row(i);
    const MatrixXdR subject = Eigen::Map<const MatrixXdR>(row.data(), m.num_vertices(), 3);
    const DeformationFeatures f =
        deformation_features(deformation_gradients(m.mean_vertices, subject, m.triangles));
    // Through the PCA (all components) and back to vertex positions.
    const Eigen::VectorXd lr = Eigen::Map<const Eigen::VectorXd>(f.log_rotation.data(), 3 * nf);
    const Eigen::VectorXd st = Eigen::Map<const Eigen::VectorXd>(f.stretch.data(), 6 * nf);
    const Eigen::VectorXd lr2 = all.log_rotation.reconstruct(all.log_rotation.project(lr));
    const Eigen::VectorXd st2 = all.stretch.reconstruct(all.stretch.project(st));
    const MatrixXdR grads =
        compose_deformation_gradients(Eigen::Map<const MatrixXdR>(lr2.data(), nf, 3),
                                      Eigen::Map<const MatrixXdR>(st2.data(), nf, 6));
    MatrixXdR x = solver.solve(grads, MatrixXdR(0, 3));
    x.rowwise() += subject.colwise().mean() - x.colwise().mean();
    EXPECT_LT((x - subject).cwiseAbs().maxCoeff(), 1e-6) << "subject " << i;
  }
  const EigenSurfaces e = eigen_surfaces(all, 5, 1.0);
  EXPECT_EQ(e.count(), 6);
  EXPECT_LT((e.log_rotation.row(0).transpose() - all.log_rotation.mean).norm(), 1e-15);
  EXPECT_NEAR((e.stretch.row(1).transpose() - all.stretch.mean).norm(),
              std::sqrt(all.stretch.variances(0)), 1e-9);
}

TEST(StatisticalModel, FileRoundTripsExactly) {
  const TrainingSet t = test::synthetic_training_set();
  StatisticalModel m = build_statistical_model(t);
  m.metadata_json = "{\"seed\": 1}";
  const std::string path = temp_path("roundtrip.fsm");
  save_statistical_model(m, path);
  const StatisticalModel r = load_statistical_model(path);
  EXPECT_EQ(r.mean_vertices, m.mean_vertices);
  EXPECT_EQ(r.triangles, m.triangles);
  EXPECT_EQ(r.landmark_vertices, m.landmark_vertices);
  EXPECT_EQ(r.landmark_names, m.landmark_names);
  EXPECT_EQ(r.landmark_pca.components, m.landmark_pca.components);
  EXPECT_EQ(r.deformation.size(), m.deformation.size());
  EXPECT_EQ(r.deformation.back().stretch.components, m.deformation.back().stretch.components);
  EXPECT_EQ(r.regions[1].name, "middle");
  EXPECT_EQ(r.skin_tones.covariances, m.skin_tones.covariances);
  EXPECT_EQ(r.skin_tone_likelihood, m.skin_tone_likelihood);
  EXPECT_EQ(r.metadata_json, m.metadata_json);
  EXPECT_EQ(ArrayArchive::peek_version(path), StatisticalModel::kFormatVersion);
  std::remove(path.c_str());
}

TEST(StatisticalModel, RejectsTruncatedCorruptedAndOtherVersionFiles) {
  const StatisticalModel m = build_statistical_model(test::synthetic_training_set());
  const std::string path = temp_path("corrupt.fsm");
  save_statistical_model(m, path);
  std::vector<char> bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  auto write = [&](const std::vector<char>& b) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(b.data(), static_cast<std::streamsize>(b.size()));
  };
  auto expect_error = [&](const std::string& fragment) {
    try {
      load_statistical_model(path);
      ADD_FAILURE() << "no error for " << fragment;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
  };
  write(std::vector<char>(bytes.begin(), bytes.begin() + bytes.size() / 2));
  expect_error("truncated");
  std::vector<char> flipped = bytes;
  flipped[flipped.size() / 2] ^= 0x5a;
  write(flipped);
  expect_error("corrupted");
  std::vector<char> other = bytes;
  other[8] = 7;  // format version field
  write(other);
  expect_error("version 7");
  write({'n', 'o', 'p', 'e'});
  expect_error("not a FaceSketch model file");
  std::remove(path.c_str());
  expect_error("cannot open");
}

TEST(StatisticalModel, RejectsInconsistentTrainingSets) {
  TrainingSet t = test::synthetic_training_set();
  t.gender[3] = 2;
  EXPECT_THROW(build_statistical_model(t), std::invalid_argument);
  t = test::synthetic_training_set();
  t.landmark_vertices[0] = 1000;
  EXPECT_THROW(build_statistical_model(t), std::invalid_argument);
  t = test::synthetic_training_set();
  t.tones.conservativeResize(3, 3);
  EXPECT_THROW(build_statistical_model(t), std::invalid_argument);
}

// ModelSections: the parts left out are not decoded (components empty, loaded = false), the rest
// equals a full load exactly, a group left out can be decoded later, and an unknown group is
// refused. The checksum still covers the skipped bytes: a corrupted skipped entry is rejected.
TEST(StatisticalModel, SectionsDecodeOnlyWhatIsAsked) {
  BuildOptions o;
  o.min_group_size = 3;  // 24 subjects in 6 groups of 4: every group gets its own α_DG
  const StatisticalModel m = build_statistical_model(test::synthetic_training_set(), o);
  const std::string path = temp_path("sections.fsm");
  save_statistical_model(m, path);
  const StatisticalModel full = load_statistical_model(path);
  ASSERT_GE(full.deformation.size(), 2u);
  const std::string wanted = full.deformation[1].group;
  ModelSections s;
  s.all_groups = false;
  s.groups = {wanted};
  s.vertex_pca = false;
  s.detector = false;
  const StatisticalModel part = load_statistical_model(path, s);
  ASSERT_EQ(part.deformation.size(), full.deformation.size());
  for (size_t g = 0; g < full.deformation.size(); ++g) {
    const DeformationPca& a = full.deformation[g];
    const DeformationPca& b = part.deformation[g];
    EXPECT_EQ(a.group, b.group);
    EXPECT_EQ(a.subjects, b.subjects);
    EXPECT_EQ(a.stretch.mean, b.stretch.mean);
    EXPECT_EQ(a.stretch.variances, b.stretch.variances);
    if (a.group == wanted) {
      EXPECT_TRUE(b.loaded);
      EXPECT_EQ(a.stretch.components, b.stretch.components);
      EXPECT_EQ(a.log_rotation.components, b.log_rotation.components);
    } else {
      EXPECT_FALSE(b.loaded);
      EXPECT_EQ(b.stretch.components.rows(), 0);
      EXPECT_EQ(b.log_rotation.components.rows(), 0);
    }
  }
  EXPECT_TRUE(full.deformation[0].loaded);
  EXPECT_EQ(part.vertex_pca.components.rows(), 0);
  EXPECT_EQ(part.vertex_pca.mean, full.vertex_pca.mean);
  EXPECT_EQ(part.landmark_pca.components, full.landmark_pca.components);
  EXPECT_EQ(part.mean_vertices, full.mean_vertices);
  EXPECT_EQ(part.skin_tone_likelihood, full.skin_tone_likelihood);

  s.groups = {"no_such_group"};
  EXPECT_THROW(load_statistical_model(path, s), std::invalid_argument);

  // Flip a byte inside a skipped entry's payload (the last group's stretch components): the
  // partial load must still fail on the checksum.
  std::vector<char> bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  const std::string key =
      "deformation." + std::to_string(full.deformation.size() - 1) + ".stretch.components";
  auto it = std::search(bytes.begin(), bytes.end(), key.begin(), key.end());
  ASSERT_NE(it, bytes.end());
  const size_t payload = static_cast<size_t>(it - bytes.begin()) + key.size() + 1 + 16 + 8;
  ASSERT_LT(payload, bytes.size());
  bytes[payload] ^= 0x5a;
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  }
  s.groups = {wanted};
  EXPECT_THROW(load_statistical_model(path, s), Error);
  std::remove(path.c_str());
}
