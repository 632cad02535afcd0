// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/texture/affine_color.h"

#include <algorithm>
#include <cstddef>
#include <stdexcept>
#include <string>

namespace facesketch {

void apply_affine_color(float* image, int width, int height, int channels,
                        const unsigned char* mask, const AffineColorMap& map) {
  if (width < 0 || height < 0)
    throw std::invalid_argument("apply_affine_color: negative image size " + std::to_string(width) +
                                " by " + std::to_string(height));
  if (channels < 3)
    throw std::invalid_argument("apply_affine_color: the image needs at least 3 channels, got " +
                                std::to_string(channels));
  if (!map.allFinite())
    throw std::invalid_argument("apply_affine_color: the colour map is not finite");
  const Eigen::Matrix<float, 4, 3, Eigen::RowMajor> m = map.cast<float>();
  const std::size_t n = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
  for (std::size_t i = 0; i < n; ++i) {
    if (mask && !mask[i]) continue;
    float* p = image + i * static_cast<std::size_t>(channels);
    const float r = p[0], g = p[1], b = p[2];
    for (int k = 0; k < 3; ++k) {
      const float v = r * m(0, k) + g * m(1, k) + b * m(2, k) + m(3, k);
      p[k] = std::clamp(v, 0.0f, 1.0f);
    }
  }
}

}  // namespace facesketch
