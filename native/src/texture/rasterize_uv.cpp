// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/texture/rasterize_uv.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>

#ifdef __linux__
#include <sys/mman.h>
#endif

namespace facesketch {

int UvRaster::covered() const {
  return static_cast<int>(
      std::count_if(triangle.begin(), triangle.end(), [](int t) { return t >= 0; }));
}

void advise_huge_pages(const void* p, std::size_t bytes) {
#ifdef __linux__
  constexpr std::uintptr_t kHuge = std::uintptr_t{2} << 20;
  if (p == nullptr || bytes < 2 * kHuge) return;
  const auto begin = (reinterpret_cast<std::uintptr_t>(p) + kHuge - 1) & ~(kHuge - 1);
  const auto end = (reinterpret_cast<std::uintptr_t>(p) + bytes) & ~(kHuge - 1);
  if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#else
  (void)p;
  (void)bytes;
#endif
}

namespace {

// A triangle's corners in texel space: x = u·W − ½, y = (1 − v)·H − ½ (texel centres at
// integers), and the denominator of its barycentric coordinates.
struct Corners {
  double p[3][2];
  double d;
};

Corners corners(const Eigen::Ref<const MatrixXdR>& uv, const Eigen::Ref<const MatrixXiR>& tris,
                Eigen::Index t, int width, int height) {
  Corners c;
  for (int k = 0; k < 3; ++k) {
    c.p[k][0] = uv(tris(t, k), 0) * width - 0.5;
    c.p[k][1] = (1.0 - uv(tris(t, k), 1)) * height - 0.5;
  }
  const double(&p)[3][2] = c.p;
  c.d = (p[1][1] - p[2][1]) * (p[0][0] - p[2][0]) + (p[2][0] - p[1][0]) * (p[0][1] - p[2][1]);
  return c;
}

// Barycentric coordinates of (px, py); false for a degenerate triangle.
bool barycentric(const Corners& c, double px, double py, double* w) {
  const double(&p)[3][2] = c.p;
  if (std::abs(c.d) < 1e-300) return false;
  w[0] = ((p[1][1] - p[2][1]) * (px - p[2][0]) + (p[2][0] - p[1][0]) * (py - p[2][1])) / c.d;
  w[1] = ((p[2][1] - p[0][1]) * (px - p[2][0]) + (p[0][0] - p[2][0]) * (py - p[2][1])) / c.d;
  w[2] = 1.0 - w[0] - w[1];
  return true;
}

// The texels of row y whose centres can be inside the triangle (all barycentrics >= eps),
// narrowed from [x0, x1] by the linear barycentric functions of x along the row, one texel of
// margin on each side so the exact per-texel test below alone decides (rounding in the
// narrowing is below 1e-9 texels). Returns false if the row has no candidate.
bool row_span(const Corners& c, int y, double eps, int* x0, int* x1) {
  const double(&p)[3][2] = c.p;
  // w_k(x) = a_k·x + b_k on this row.
  const double a[3] = {(p[1][1] - p[2][1]) / c.d, (p[2][1] - p[0][1]) / c.d, 0.0};
  const double b[3] = {((p[1][1] - p[2][1]) * -p[2][0] + (p[2][0] - p[1][0]) * (y - p[2][1])) / c.d,
                       ((p[2][1] - p[0][1]) * -p[2][0] + (p[0][0] - p[2][0]) * (y - p[2][1])) / c.d,
                       0.0};
  double lo = *x0, hi = *x1;
  for (int k = 0; k < 3; ++k) {
    const double ak = k < 2 ? a[k] : -a[0] - a[1];
    const double bk = k < 2 ? b[k] : 1.0 - b[0] - b[1];
    if (std::abs(ak) < 1e-6) continue;  // nearly constant along the row: no narrowing
    const double x = (eps - bk) / ak;   // w_k >= eps on one side of x
    if (ak > 0)
      lo = std::max(lo, x);
    else
      hi = std::min(hi, x);
  }
  // lo >= x0 and hi <= x1 here; beyond a texel past the other end the row is empty (and the
  // bounds below stay within int).
  if (lo > *x1 + 1.0 || hi < *x0 - 1.0) return false;
  *x0 = std::max(*x0, static_cast<int>(std::floor(lo)) - 1);
  *x1 = std::min(*x1, static_cast<int>(std::ceil(hi)) + 1);
  return *x0 <= *x1;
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
    throw std::invalid_argument("rasterize_uv: gutter must be 0.." +
                                std::to_string(std::max(width, height)) + ", got " +
                                std::to_string(gutter));
  // finite and within ±1e4 texture units, so every texel position below converts to int
  if (!uv.allFinite() || (uv.array().abs() > 1e4).any())
    throw std::invalid_argument("rasterize_uv: uv coordinates must be finite and within ±1e4");
  UvRaster r;
  r.width = width;
  r.height = height;
  const size_t n = static_cast<size_t>(width) * height;
  assign_texels(r.triangle, n, -1);
  assign_texels(r.barycentric, 3 * n, 0.0f);
  assign_texels(r.inside, n, static_cast<unsigned char>(0));
  constexpr double eps = -1e-9;
  for (Eigen::Index t = 0; t < tris.rows(); ++t) {
    const Corners c = corners(uv, tris, t, width, height);
    if (std::abs(c.d) < 1e-300) continue;  // degenerate: covers nothing
    const double(&p)[3][2] = c.p;
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({p[0][0], p[1][0], p[2][0]}))));
    const int x1 =
        std::min(width - 1, static_cast<int>(std::ceil(std::max({p[0][0], p[1][0], p[2][0]}))));
    const int y0 = std::max(0, static_cast<int>(std::floor(std::min({p[0][1], p[1][1], p[2][1]}))));
    const int y1 =
        std::min(height - 1, static_cast<int>(std::ceil(std::max({p[0][1], p[1][1], p[2][1]}))));
    for (int y = y0; y <= y1; ++y) {
      int xa = x0, xb = x1;
      if (!row_span(c, y, eps, &xa, &xb)) continue;
      for (int x = xa; x <= xb; ++x) {
        double w[3];
        barycentric(c, x, y, w);
        if (w[0] < eps || w[1] < eps || w[2] < eps) continue;
        const size_t i = static_cast<size_t>(y) * width + x;
        r.triangle[i] = static_cast<int>(t);
        r.inside[i] = 1;
        for (int k = 0; k < 3; ++k) r.barycentric[3 * i + k] = static_cast<float>(w[k]);
      }
    }
  }
  if (gutter == 0) return r;

  // Gutter: grow the covered area ring by ring, each new texel taking a covered neighbour's
  // triangle with its own (clamped, renormalised) barycentric coordinates. A ring's candidates
  // are marked −2 (uncovered to every test, which is t >= 0) so each is listed once.
  int* tri = r.triangle.data();
  constexpr int kQueued = -2;
  std::vector<int> ring, grown;
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const size_t i = static_cast<size_t>(y) * width + x;
      if (tri[i] >= 0) continue;
      bool near = false;
      for (int dy = -1; dy <= 1 && !near; ++dy)
        for (int dx = -1; dx <= 1 && !near; ++dx) {
          const int xx = x + dx, yy = y + dy;
          near = xx >= 0 && yy >= 0 && xx < width && yy < height &&
                 tri[static_cast<size_t>(yy) * width + xx] >= 0;
        }
      if (near) {
        tri[i] = kQueued;
        ring.push_back(static_cast<int>(i));
      }
    }
  for (int k = 0; k < gutter && !ring.empty(); ++k) {
    // Every candidate has a covered neighbour, read before any of this ring is written.
    grown.clear();
    std::vector<int> best(ring.size(), -1);
    for (size_t j = 0; j < ring.size(); ++j) {
      const int i = ring[j], x = i % width, y = i / width;
      int b = -1;
      for (int dy = -1; dy <= 1 && b < 0; ++dy)
        for (int dx = -1; dx <= 1 && b < 0; ++dx) {
          const int xx = x + dx, yy = y + dy;
          if (xx < 0 || yy < 0 || xx >= width || yy >= height) continue;
          const int t = tri[static_cast<size_t>(yy) * width + xx];
          if (t >= 0) b = t;
        }
      if (b < 0) continue;
      const Corners c = corners(uv, tris, b, width, height);
      double w[3];
      if (!barycentric(c, x, y, w)) continue;
      double s = 0.0;
      for (double& v : w) s += (v = std::max(0.0, v));
      if (s <= 0.0) continue;
      best[j] = b;
      for (int m = 0; m < 3; ++m)
        r.barycentric[3 * static_cast<size_t>(i) + m] = static_cast<float>(w[m] / s);
    }
    for (size_t j = 0; j < ring.size(); ++j) {
      tri[ring[j]] = best[j];  // −1 again if it could not be filled
      if (best[j] >= 0) grown.push_back(ring[j]);
    }
    ring.clear();
    if (k + 1 == gutter) break;
    for (const int i : grown) {
      const int x = i % width, y = i / width;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int xx = x + dx, yy = y + dy;
          if (xx < 0 || yy < 0 || xx >= width || yy >= height) continue;
          const size_t q = static_cast<size_t>(yy) * width + xx;
          if (tri[q] == -1) {
            tri[q] = kQueued;
            ring.push_back(static_cast<int>(q));
          }
        }
    }
  }
  return r;
}

}  // namespace facesketch
