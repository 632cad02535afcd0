// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>
#include <vector>

#include "facesketch/prior/pca.h"

namespace facesketch {

/// Deformation-gradient PCA of one group of subjects (paper section 4, α_DG): log R and S of
/// every triangle relative to the mean face, each analysed separately.
struct DeformationPca {
  std::string group;          ///< "all", or "<gender>_<ethnicity>" e.g. "female_asian"
  std::vector<int> subjects;  ///< training subjects in the group
  Pca log_rotation;           ///< dimension 3·#F (triangle-major: ω_x, ω_y, ω_z per triangle)
  Pca stretch;                ///< dimension 6·#F (s00, s01, s02, s11, s12, s22 per triangle)
  /// False when load_statistical_model skipped the components (ModelSections): the means and
  /// variances are there, the eigenvectors are not, and the group cannot be solved with.
  bool loaded = true;
};

}  // namespace facesketch
