// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>
#include <vector>

namespace facesketch {

/// A float image: `pixels` holds height·width·channels values, row-major from the top-left
/// corner, channel-interleaved, values as stored (sRGB-encoded colours in 0..1 for 8-bit files).
struct Image {
  int width = 0;
  int height = 0;
  int channels = 0;
  std::vector<float> pixels;

  Image() = default;
  Image(int w, int h, int c, float fill = 0.0f);
  float& at(int x, int y, int c) {
    return pixels[(static_cast<size_t>(y) * width + x) * channels + c];
  }
  float at(int x, int y, int c) const {
    return pixels[(static_cast<size_t>(y) * width + x) * channels + c];
  }
  bool empty() const { return width == 0 || height == 0; }
};

}  // namespace facesketch
