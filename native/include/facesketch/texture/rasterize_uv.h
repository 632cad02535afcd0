// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstddef>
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
///
/// Where triangles overlap, the later one wins. Gutter ring k (k = 1..gutter) is the uncovered
/// texels with a covered 8-neighbour after ring k − 1; each takes the triangle of its first
/// covered neighbour in the order (dx, dy) = (−1, −1), (0, −1), (1, −1), (−1, 0), (1, 0),
/// (−1, 1), (0, 1), (1, 1). The rings are grown from the previous ring's texels only, so the
/// cost is that of the covered area plus the gutter, not gutter × width × height.
/// UVs must be finite and within ±1e4 (std::invalid_argument otherwise).
UvRaster rasterize_uv(const Eigen::Ref<const MatrixXdR>& uv,
                      const Eigen::Ref<const MatrixXiR>& triangles, int width, int height,
                      int gutter = 2);

/// Ask the kernel for transparent huge pages (2 MiB) on the 2 MiB-aligned interior of
/// [p, p + bytes), before it is first touched. Multi-megabyte texel buffers otherwise fault in
/// 4 KiB pages one by one on first touch, which costs more than filling them on virtual machines.
/// Purely a hint (Linux madvise; nothing elsewhere, below 4 MiB or on failure).
void advise_huge_pages(const void* p, std::size_t bytes);

/// `v.assign(n, value)`, the storage of a fresh allocation advised for huge pages first.
template <typename T>
void assign_texels(std::vector<T>& v, std::size_t n, const T& value) {
  if (v.capacity() < n) {
    std::vector<T>().swap(v);
    v.reserve(n);
    advise_huge_pages(v.data(), n * sizeof(T));
  }
  v.assign(n, value);
}

}  // namespace facesketch
