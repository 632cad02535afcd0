// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <string>
#include <utility>
#include <vector>

#include "facesketch/model/statistical_model.h"

namespace facesketch {

/// The registered training set: every subject on the template topology.
struct TrainingSet {
  MatrixXdR vertices;   ///< #N by 3·#V: subject i's vertex k at columns 3k..3k+2 (mm)
  MatrixXiR triangles;  ///< #F by 3
  MatrixXdR uv;         ///< #V by 2
  std::vector<int> landmark_vertices;  ///< 83 template vertices
  std::vector<std::string> landmark_names;
  std::vector<std::pair<std::string, std::vector<int>>> regions;  ///< texture regions → landmarks
  std::vector<int> gender;                                        ///< #N: 0 female, 1 male
  std::vector<int> ethnicity;  ///< #N: 0 european, 1 african, 2 asian
  Eigen::VectorXd age;         ///< #N years
  MatrixXdR tones;             ///< #N by 3 forehead colours (sRGB 0..1)
};

struct BuildOptions {
  double landmark_variance = 0.95;  ///< α_LM keeps ≥ this fraction (paper: > 95%)
  double region_variance = 0.95;
  double vertex_variance = 0.98;
  double deformation_variance = 0.95;
  int min_group_size = 8;            ///< smaller gender × ethnicity groups get no own α_DG
  GaussianMixtureOptions skin_tone;  ///< 10 components by default
};

/// Build every statistic of paper section 4 from the training set. The mean face is the
/// per-vertex mean; deformation gradients are taken relative to it. Throws
/// std::invalid_argument on inconsistent input (sizes, labels, indices) naming the field.
StatisticalModel build_statistical_model(const TrainingSet& data, const BuildOptions& options = {});

/// Group name for labels, e.g. ("female", "asian") → "female_asian".
std::string group_name(int gender, int ethnicity);
extern const char* const kGenderNames[2];
extern const char* const kEthnicityNames[3];

}  // namespace facesketch
