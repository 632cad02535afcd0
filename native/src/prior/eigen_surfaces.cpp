// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/prior/eigen_surfaces.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace facesketch {
namespace {

MatrixXdR examples(const Pca& p, int k, double scale) {
  MatrixXdR out(k + 1, p.dimension());
  out.rowwise() = p.mean.transpose();
  for (int i = 0; i < std::min(k, p.num_components()); ++i)
    out.row(i + 1) += scale * std::sqrt(p.variances(i)) * p.components.row(i);
  return out;
}

}  // namespace

EigenSurfaces eigen_surfaces(const DeformationPca& pca, int max_count, double scale) {
  if (!(scale > 0.0) || !std::isfinite(scale))
    throw std::invalid_argument("eigen_surfaces: scale must be > 0, got " + std::to_string(scale));
  int k = std::max(pca.log_rotation.num_components(), pca.stretch.num_components());
  if (max_count >= 0) k = std::min(k, max_count);
  EigenSurfaces e;
  e.log_rotation = examples(pca.log_rotation, k, scale);
  e.stretch = examples(pca.stretch, k, scale);
  return e;
}

}  // namespace facesketch
