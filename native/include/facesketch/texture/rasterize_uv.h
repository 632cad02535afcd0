// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <vector>

#include "facesketch/types.h"

namespace facesketch {

/// Which triangle covers every texel of a texture, and where (the texel-space footprint of the
/// template's UV layout; every per-texel texture operation starts from it).
struct UvRaster {
  int width = 0;
  int height = 0;
  std::vector<int> triangle;  ///< width·height, row-major from the top: covering triangle or −1
  std::vector<float> barycentric;  ///< 3·width·height barycentric coordinates of the texel centre
  std::vector<unsigned char> inside;  ///< 1 where the texel centre lies inside its triangle, 0
                                      ///< where it was filled by the gutter dilation
  int covered() const;
};

/// Rasterise triangles (#F by 3) in UV space (uv: #V by 2, v up; texel (x, y) has its centre at
/// u = (x + ½)/width, v = 1 − (y + ½)/height). Texels within `gutter` texels outside the layout
/// get the nearest covering triangle with clamped barycentrics, so bilinear or mip-mapped lookups
/// at chart borders do not bleed background. Throws std::invalid_argument on bad sizes.
UvRaster rasterize_uv(const Eigen::Ref<const MatrixXdR>& uv,
                      const Eigen::Ref<const MatrixXiR>& triangles, int width, int height,
                      int gutter = 2);

}  // namespace facesketch
