// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/texture/resample_texture.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace facesketch {

void sample_bilinear(const Image& img, double u, double v, float* out) {
  const double x = std::clamp(u * img.width - 0.5, 0.0, img.width - 1.0);
  const double y = std::clamp((1.0 - v) * img.height - 0.5, 0.0, img.height - 1.0);
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  const int x1 = std::min(x0 + 1, img.width - 1), y1 = std::min(y0 + 1, img.height - 1);
  const double fx = x - x0, fy = y - y0;
  for (int c = 0; c < img.channels; ++c) {
    const double top = img.at(x0, y0, c) * (1 - fx) + img.at(x1, y0, c) * fx;
    const double bot = img.at(x0, y1, c) * (1 - fx) + img.at(x1, y1, c) * fx;
    out[c] = static_cast<float>(top * (1 - fy) + bot * fy);
  }
}

Image resample_texture(const Image& source, const Eigen::Ref<const MatrixXdR>& source_uv,
                       const Eigen::Ref<const MatrixXiR>& triangles, const UvRaster& target,
                       float background) {
  if (source.empty() || source.channels <= 0)
    throw std::invalid_argument("resample_texture: empty source image");
  if (source_uv.cols() != 2 || triangles.cols() != 3)
    throw std::invalid_argument("resample_texture: uv must be #V by 2, triangles #F by 3");
  if (triangles.size() && (triangles.minCoeff() < 0 || triangles.maxCoeff() >= source_uv.rows()))
    throw std::invalid_argument("resample_texture: triangle index out of range");
  if (target.triangle.size() != static_cast<size_t>(target.width) * target.height)
    throw std::invalid_argument("resample_texture: inconsistent raster");
  Image out(target.width, target.height, source.channels, background);
  for (int y = 0; y < target.height; ++y)
    for (int x = 0; x < target.width; ++x) {
      const size_t i = static_cast<size_t>(y) * target.width + x;
      const int t = target.triangle[i];
      if (t < 0) continue;
      if (t >= triangles.rows())
        throw std::invalid_argument("resample_texture: raster triangle out of range");
      double u = 0.0, v = 0.0;
      for (int k = 0; k < 3; ++k) {
        const double w = target.barycentric[3 * i + k];
        u += w * source_uv(triangles(t, k), 0);
        v += w * source_uv(triangles(t, k), 1);
      }
      sample_bilinear(source, u, v, &out.at(x, y, 0));
    }
  return out;
}

}  // namespace facesketch
