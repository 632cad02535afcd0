// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/prior/pca_validation.h"

#include <cmath>
#include <string>

#include "../validation_checks.h"
#include "facesketch/io/archive_validation.h"

namespace facesketch {

using namespace detail;

void validate_pca_entries(const ArrayArchive& a, const std::string& prefix, bool components) {
  const std::string& s = prefix;
  validate_vector_entry(a, prefix + ".mean", s);
  validate_vector_entry(a, prefix + ".variances", s);
  validate_scalar_entry(a, prefix + ".total_variance", s);
  if (!components) return;
  const MatrixXdR& c = *float_entry(a, prefix + ".components", s, "a float64 K by D array");
  expect_shape(c, a.matrix(prefix + ".variances").cols(), a.matrix(prefix + ".mean").cols(), s,
               "components", "#variances by the mean's dimension");
}

void validate_pca(const Pca& pca, Eigen::Index dim, const std::string& s,
                  Eigen::Index max_components, bool components_loaded) {
  expect_count(pca.mean.size(), dim, s, "mean");
  const Eigen::Index k = pca.variances.size();
  if (components_loaded)
    expect_shape(pca.components, k, dim, s, "components", "#variances by " + std::to_string(dim));
  else if (pca.components.rows() != 0)
    fail(s, "components is " + shape(pca.components.rows(), pca.components.cols()) +
                " (expected none: they were not loaded)");
  if (k > dim)
    fail(s, std::to_string(k) + " components exceed the dimension " + std::to_string(dim));
  if (max_components >= 0 && k > max_components)
    fail(s, std::to_string(k) + " components (expected at most " + std::to_string(max_components) +
                ": the samples - 1)");
  expect_finite(pca.mean.transpose(), s, "mean");
  expect_finite(pca.variances.transpose(), s, "variances");
  expect_finite(pca.components, s, "components");
  for (Eigen::Index i = 0; i < pca.components.rows(); ++i) {  // orthonormal rows: |entries| <= 1
    const double norm = pca.components.row(i).norm();
    if (!(std::abs(norm - 1.0) <= 1e-6))
      fail(s, "component " + std::to_string(i) + " has norm " + std::to_string(norm) +
                  " (expected 1)");
  }
  if (!std::isfinite(pca.total_variance) || pca.total_variance < 0)
    fail(s, "total_variance is " + std::to_string(pca.total_variance) + " (expected >= 0)");
  for (Eigen::Index i = 0; i < k; ++i)
    if (pca.variances[i] < 0)
      fail(s, "variance " + std::to_string(i) + " is " + std::to_string(pca.variances[i]) +
                  " (expected >= 0)");
  const double sum = pca.variances.sum();
  if (sum > pca.total_variance * (1 + 1e-9) + 1e-300)
    fail(s, "the variances sum to " + std::to_string(sum) + ", more than total_variance " +
                std::to_string(pca.total_variance));
}

}  // namespace facesketch
