// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/texture/rasterize_uv.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace facesketch {

int UvRaster::covered() const {
  return static_cast<int>(
      std::count_if(triangle.begin(), triangle.end(), [](int t) { return t >= 0; }));
}

namespace {

// Barycentric coordinates of p in triangle (a, b, c), 2D.
bool barycentric(const double* a, const double* b, const double* c, double px, double py,
                 double* w) {
  const double d = (b[1] - c[1]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[1] - c[1]);
  if (std::abs(d) < 1e-300) return false;
  w[0] = ((b[1] - c[1]) * (px - c[0]) + (c[0] - b[0]) * (py - c[1])) / d;
  w[1] = ((c[1] - a[1]) * (px - c[0]) + (a[0] - c[0]) * (py - c[1])) / d;
  w[2] = 1.0 - w[0] - w[1];
  return true;
}

}  // namespace

UvRaster rasterize_uv(const Eigen::Ref<const MatrixXdR>& uv,
                      const Eigen::Ref<const MatrixXiR>& tris, int width, int height, int gutter) {
  if (width <= 0 || height <= 0 || width > 16384 || height > 16384)
    throw std::invalid_argument("rasterize_uv: texture size must be 1..16384, got " +
                                std::to_string(width) + "x" + std::to_string(height));
  if (uv.cols() != 2 || tris.cols() != 3)
    throw std::invalid_argument("rasterize_uv: uv must be #V by 2 and triangles #F by 3");
  if (tris.size() && (tris.minCoeff() < 0 || tris.maxCoeff() >= uv.rows()))
    throw std::invalid_argument("rasterize_uv: triangle index out of range");
  if (gutter < 0 || gutter > std::max(width, height))
    throw std::invalid_argument("rasterize_uv: gutter must be 0.." + std::to_string(std::max(width, height)) +
                                ", got " + std::to_string(gutter));
  if (!uv.allFinite()) throw std::invalid_argument("rasterize_uv: uv coordinates are not finite");
  UvRaster r;
  r.width = width;
  r.height = height;
  const size_t n = static_cast<size_t>(width) * height;
  r.triangle.assign(n, -1);
  r.barycentric.assign(3 * n, 0.0f);
  r.inside.assign(n, 0);
  // Texel-space corners: x = u·W − ½, y = (1 − v)·H − ½ (texel centres at integers).
  for (Eigen::Index t = 0; t < tris.rows(); ++t) {
    double p[3][2];
    for (int k = 0; k < 3; ++k) {
      p[k][0] = uv(tris(t, k), 0) * width - 0.5;
      p[k][1] = (1.0 - uv(tris(t, k), 1)) * height - 0.5;
    }
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({p[0][0], p[1][0], p[2][0]}))));
    const int x1 =
        std::min(width - 1, static_cast<int>(std::ceil(std::max({p[0][0], p[1][0], p[2][0]}))));
    const int y0 = std::max(0, static_cast<int>(std::floor(std::min({p[0][1], p[1][1], p[2][1]}))));
    const int y1 =
        std::min(height - 1, static_cast<int>(std::ceil(std::max({p[0][1], p[1][1], p[2][1]}))));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        double w[3];
        if (!barycentric(p[0], p[1], p[2], x, y, w)) continue;
        const double eps = -1e-9;
        if (w[0] < eps || w[1] < eps || w[2] < eps) continue;
        const size_t i = static_cast<size_t>(y) * width + x;
        r.triangle[i] = static_cast<int>(t);
        r.inside[i] = 1;
        for (int k = 0; k < 3; ++k) r.barycentric[3 * i + k] = static_cast<float>(w[k]);
      }
  }
  // Gutter: grow the covered area ring by ring, each new texel taking a covered neighbour's
  // triangle with its own (clamped, renormalised) barycentric coordinates.
  for (int ring = 0; ring < gutter; ++ring) {
    std::vector<int> next = r.triangle;
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x) {
        const size_t i = static_cast<size_t>(y) * width + x;
        if (r.triangle[i] >= 0) continue;
        int best = -1;
        for (int dy = -1; dy <= 1 && best < 0; ++dy)
          for (int dx = -1; dx <= 1 && best < 0; ++dx) {
            const int xx = x + dx, yy = y + dy;
            if (xx < 0 || yy < 0 || xx >= width || yy >= height) continue;
            const int t = r.triangle[static_cast<size_t>(yy) * width + xx];
            if (t >= 0) best = t;
          }
        if (best < 0) continue;
        double p[3][2];
        for (int k = 0; k < 3; ++k) {
          p[k][0] = uv(tris(best, k), 0) * width - 0.5;
          p[k][1] = (1.0 - uv(tris(best, k), 1)) * height - 0.5;
        }
        double w[3];
        if (!barycentric(p[0], p[1], p[2], x, y, w)) continue;
        double s = 0.0;
        for (double& v : w) s += (v = std::max(0.0, v));
        if (s <= 0.0) continue;
        next[i] = best;
        for (int k = 0; k < 3; ++k) r.barycentric[3 * i + k] = static_cast<float>(w[k] / s);
      }
    const bool grew = next != r.triangle;
    r.triangle.swap(next);
    if (!grew) break;
  }
  return r;
}

}  // namespace facesketch
