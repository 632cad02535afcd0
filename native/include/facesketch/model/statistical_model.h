// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "facesketch/landmarks/active_shape_model.h"
#include "facesketch/prior/deformation_pca.h"
#include "facesketch/prior/gaussian_mixture.h"
#include "facesketch/prior/pca.h"
#include "facesketch/types.h"

namespace facesketch {

/// A named subset of the 83 landmarks (the texture regions of paper section 7.1).
struct LandmarkRegion {
  std::string name;            ///< eyes, brows, nose, mouth or outline
  std::vector<int> landmarks;  ///< indices into the 83
  Pca pca;                     ///< α_LM_Regional: PCA of those landmarks' 3D coordinates
};

/// The statistical face prior of paper section 4, built from the registered training set.
struct StatisticalModel {
  /// 2: adds the optional sketch landmark detector (section "detector.").
  static constexpr std::uint32_t kFormatVersion = 2;
  static constexpr const char* kKind = "facesketch.model";

  // Template (every mesh shares its topology and vertex order).
  MatrixXdR mean_vertices;                  ///< #V by 3, mm: the mean face
  MatrixXiR triangles;                      ///< #F by 3
  MatrixXdR uv;                             ///< #V by 2, texture coordinates (v up)
  std::vector<int> landmark_vertices;       ///< 83 template vertex indices
  std::vector<std::string> landmark_names;  ///< 83 names (landmarks83.json)

  // Training subjects.
  MatrixXdR subject_landmarks;         ///< #N by 249: x0 y0 z0 x1 ... (mm)
  std::vector<int> subject_gender;     ///< #N: 0 female, 1 male
  std::vector<int> subject_ethnicity;  ///< #N: 0 european, 1 african, 2 asian
  Eigen::VectorXd subject_age;         ///< #N, years
  MatrixXdR subject_tones;             ///< #N by 3: forehead colour (sRGB 0..1)

  // Statistics.
  Pca landmark_pca;                     ///< α_LM over the 249 coordinates
  std::vector<LandmarkRegion> regions;  ///< α_LM_Regional
  Pca vertex_pca;                       ///< PCA of the 3·#V vertex coordinates (linear baseline)
  std::vector<DeformationPca> deformation;  ///< [0] = "all", then one per gender × ethnicity
  GaussianMixture skin_tones;      ///< 10 components; means = the user-facing skin-tone bases
  MatrixXdR skin_tone_likelihood;  ///< ψ_Texture: #N by #K, rows sum to 1

  /// The sketch landmark detector (Active Shape Model); empty() when the model was built
  /// without training sketches.
  ActiveShapeModel detector;

  std::string metadata_json;  ///< provenance and build settings (free-form JSON object)

  int num_vertices() const { return static_cast<int>(mean_vertices.rows()); }
  int num_triangles() const { return static_cast<int>(triangles.rows()); }
  int num_subjects() const { return static_cast<int>(subject_gender.size()); }
  /// The deformation PCA for a group name; throws std::invalid_argument if unknown.
  const DeformationPca& deformation_group(const std::string& group) const;
};

/// Write the model (ArrayArchive format, version StatisticalModel::kFormatVersion).
/// Throws facesketch::Error on I/O failure.
void save_statistical_model(const StatisticalModel& model, const std::string& path);

/// What load_statistical_model decodes. The file is always read through once (the checksum
/// covers every byte), but the large parts left out here are never allocated: a request that
/// solves one group pays for that group's eigenvectors only (about 1/9 of the file).
struct ModelSections {
  bool all_groups = true;           ///< every deformation group's components, else `groups`
  std::vector<std::string> groups;  ///< the groups whose components to decode ("all", ...)
  bool vertex_pca = true;           ///< the linear baseline's PCA components
  bool detector = true;             ///< the landmark detector
};

/// Read a model. Throws facesketch::Error for a missing, truncated, corrupted file or one with an
/// unknown format version (the message names the path and the version).
StatisticalModel load_statistical_model(const std::string& path);
/// Read the parts of a model that `sections` asks for (see ModelSections). Throws like the
/// above, and std::invalid_argument for a group name the file does not have.
StatisticalModel load_statistical_model(const std::string& path, const ModelSections& sections);

}  // namespace facesketch
