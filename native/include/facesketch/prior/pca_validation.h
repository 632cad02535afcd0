// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <string>

#include "facesketch/io/array_archive.h"
#include "facesketch/prior/pca.h"

namespace facesketch {

/// Checks of a PCA read from a file that may come from elsewhere (the model's sections and the
/// detector's shape model). Each throws facesketch::Error "section <section>: ...".

/// The PCA entries under `prefix` (also its section): mean 1 by D, variances 1 by K,
/// total_variance 1x1 and, when `components`, components K by D.
void validate_pca_entries(const ArrayArchive& archive, const std::string& prefix,
                          bool components = true);

/// A PCA: mean of `dim` values, components K by `dim` (0 by any when not `components_loaded`),
/// K variances, K <= dim and K <= `max_components` (when >= 0), every value finite, every
/// component of unit norm, variances and total variance >= 0 with the variances summing to at
/// most the total.
void validate_pca(const Pca& pca, Eigen::Index dim, const std::string& section,
                  Eigen::Index max_components = -1, bool components_loaded = true);

}  // namespace facesketch
