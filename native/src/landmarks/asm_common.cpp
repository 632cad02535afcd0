// SPDX-License-Identifier: GPL-3.0-or-later
#include "asm_common.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace facesketch::detail {

MatrixXdR CanonicalFrame::to_canonical(const Eigen::Ref<const MatrixXdR>& p) const {
  MatrixXdR q = (p.rowwise() - centre.transpose()) * scale;
  q.array() += half;
  return q;
}

MatrixXdR CanonicalFrame::to_image(const Eigen::Ref<const MatrixXdR>& q) const {
  MatrixXdR p = (q.array() - half) / scale;
  p.rowwise() += centre.transpose();
  return p;
}

CanonicalFrame frame_from_ink_box(const InkStatistics& s, const ActiveShapeModelOptions& o,
                                  int canonical_size) {
  CanonicalFrame f;
  const Eigen::Vector2d size = s.box_max - s.box_min;
  const double box = std::max(1.0, 0.5 * (size.x() + size.y()));
  f.scale = o.canonical_face_size / box;
  f.centre = 0.5 * (s.box_min + s.box_max);
  f.half = 0.5 * canonical_size;
  return f;
}

namespace {

void blur(InkImage& img, double sigma) {
  if (!(sigma > 0)) return;
  const int r = std::max(1, static_cast<int>(std::ceil(3.0 * sigma)));
  std::vector<float> k(2 * r + 1);
  double sum = 0;
  for (int i = -r; i <= r; ++i)
    sum += k[i + r] = static_cast<float>(std::exp(-0.5 * i * i / (sigma * sigma)));
  for (float& v : k) v = static_cast<float>(v / sum);
  const int w = img.width, h = img.height;
  std::vector<float> tmp(img.ink.size());
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float acc = 0;
      for (int i = -r; i <= r; ++i) {
        const int xi = x + i;
        if (xi >= 0 && xi < w) acc += k[i + r] * img.at(xi, y);
      }
      tmp[static_cast<size_t>(y) * w + x] = acc;
    }
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float acc = 0;
      for (int i = -r; i <= r; ++i) {
        const int yi = y + i;
        if (yi >= 0 && yi < h) acc += k[i + r] * tmp[static_cast<size_t>(yi) * w + x];
      }
      img.at(x, y) = acc;
    }
}

/// The blocks of `factor` pixels, aligned to floor(lo), that cover [lo, hi] cut to the picture
/// (0..extent plus the bilinear margin of 2·factor): the first block's pixel and the count
/// (>= 1). Outside the picture everything is paper, so however far a frame reaches, the reduced
/// image is never larger than the picture (and every int conversion is in range).
void visible_blocks(double lo, double hi, int extent, int factor, int& first, int& count) {
  const double margin = 2.0 * factor;
  double start = std::floor(lo);
  if (!(start >= -margin)) {  // left of the picture: on by whole blocks (or, if that is not
    const double k = std::floor((-margin - start) / factor);  // exact, to the margin itself)
    start = std::isfinite(k) ? start + k * factor : -margin;
    if (!(start >= -margin - factor && start <= -margin)) start = -margin;
  }
  start = std::min(start, extent + margin);  // a frame right of the picture sees only paper
  double end = std::min(hi, extent + margin);
  if (!(end >= start)) end = start;
  first = static_cast<int>(start);
  count = static_cast<int>(std::max(1.0, std::ceil((end - start) / factor)));
}

}  // namespace

std::vector<InkImage> canonical_pyramid(const Image& picture, const InkLevels& ink_levels,
                                        const CanonicalFrame& f, const ActiveShapeModelOptions& o,
                                        int size) {
  if (!(f.scale > 0) || !std::isfinite(f.scale) || !std::isfinite(f.half) || !f.centre.allFinite())
    throw std::invalid_argument("canonical_pyramid: the canonical frame is degenerate");
  std::vector<InkImage> levels;
  levels.reserve(o.levels);
  const double footprint = 1.0 / f.scale;  // input pixels per canonical pixel
  const int factor = static_cast<int>(std::clamp(std::floor(footprint), 1.0, 64.0));
  // the input rectangle the canonical image sees (plus a margin for the bilinear taps)
  const double x_lo = (0 - f.half) / f.scale + f.centre.x() - 2 * factor;
  const double y_lo = (0 - f.half) / f.scale + f.centre.y() - 2 * factor;
  const double x_hi = (size - f.half) / f.scale + f.centre.x() + 2 * factor;
  const double y_hi = (size - f.half) / f.scale + f.centre.y() + 2 * factor;
  int x0, y0, rw, rh;
  visible_blocks(x_lo, x_hi, picture.width, factor, x0, rw);
  visible_blocks(y_lo, y_hi, picture.height, factor, y0, rh);
  InkImage reduced(rw, rh);  // block means; the blocks outside the picture are paper
  const float inv_area = 1.0f / (factor * factor);
  for (int ry = 0; ry < rh; ++ry) {
    const int ya = std::max(0, y0 + ry * factor),
              yb = std::min(picture.height, y0 + (ry + 1) * factor);
    if (ya >= yb) continue;
    for (int rx = 0; rx < rw; ++rx) {
      const int xa = std::max(0, x0 + rx * factor),
                xb = std::min(picture.width, x0 + (rx + 1) * factor);
      float acc = 0.0f;
      for (int y = ya; y < yb; ++y)
        for (int x = xa; x < xb; ++x) acc += ink_at(picture, x, y, ink_levels);
      reduced.at(rx, ry) = acc * inv_area;
    }
  }
  // canonical pixels: means of m x m bilinear samples of the reduced image over the footprint
  const double rscale = 1.0 / (f.scale * factor);  // reduced pixels per canonical pixel
  const int m = static_cast<int>(std::clamp(std::ceil(rscale - 1e-9), 1.0, 4.0));
  const double inv_m2 = 1.0 / (m * m);
  InkImage base(size, size);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      double acc = 0;
      for (int j = 0; j < m; ++j)
        for (int i = 0; i < m; ++i) {
          const double px = (x + (i + 0.5) / m - f.half) / f.scale + f.centre.x();
          const double py = (y + (j + 0.5) / m - f.half) / f.scale + f.centre.y();
          acc += reduced.sample((px - x0) / factor, (py - y0) / factor);
        }
      base.at(x, y) = static_cast<float>(acc * inv_m2);
    }
  levels.push_back(std::move(base));
  for (int l = 1; l < o.levels; ++l) {
    const InkImage& prev = levels.back();
    InkImage next((prev.width + 1) / 2, (prev.height + 1) / 2);
    for (int y = 0; y < next.height; ++y)
      for (int x = 0; x < next.width; ++x) {
        double acc = 0;
        for (int j = 0; j < 2; ++j)
          for (int i = 0; i < 2; ++i) {
            const int xi = std::min(2 * x + i, prev.width - 1),
                      yi = std::min(2 * y + j, prev.height - 1);
            acc += prev.at(xi, yi);
          }
        next.at(x, y) = static_cast<float>(0.25 * acc);
      }
    levels.push_back(std::move(next));
  }
  for (InkImage& level : levels) blur(level, o.blur_sigma);
  return levels;
}

MatrixXdR contour_normals(const MatrixXdR& shape, const MatrixXiR& nb) {
  MatrixXdR n(shape.rows(), 2);
  for (Eigen::Index i = 0; i < shape.rows(); ++i) {
    Eigen::Vector2d t = (shape.row(nb(i, 1)) - shape.row(nb(i, 0))).transpose();
    const double len = t.norm();
    t = len > 1e-12 ? Eigen::Vector2d(t / len) : Eigen::Vector2d(1.0, 0.0);
    n(i, 0) = -t.y();
    n(i, 1) = t.x();
  }
  return n;
}

void sample_gradients(const InkImage& level, const Eigen::Vector2d& q, const Eigen::Vector2d& n,
                      int half, double* out) {
  const int count = 2 * half + 3;
  double s[256];
  double* v = count <= 256 ? s : nullptr;
  std::vector<double> big;
  if (!v) {
    big.resize(count);
    v = big.data();
  }
  for (int i = 0; i < count; ++i) {
    const double t = i - half - 1;
    v[i] = level.sample(q.x() + t * n.x(), q.y() + t * n.y());
  }
  for (int i = 0; i < 2 * half + 1; ++i) out[i] = 0.5 * (v[i + 2] - v[i]);
}

InkLevels sketch_levels(const Image& picture) {
  const InkLevels lv = ink_levels(picture);
  if (lv.paper < 0.4f)
    throw std::invalid_argument("the picture is mostly dark (median luminance " +
                                std::to_string(static_cast<int>(std::round(100 * lv.paper))) +
                                "%): not a line drawing (dark lines on light paper are expected)");
  if (lv.contrast < 0.1f)
    throw std::invalid_argument(
        "the sketch is blank: no lines darker than the paper (dark lines "
        "on light paper are expected)");
  return lv;
}

bool ink_near(const InkImage& level, float peak, const Eigen::Vector2d& q, const Eigen::Vector2d& n,
              double reach) {
  if (peak < 0.05f) return false;
  const int steps = static_cast<int>(std::ceil(2.0 * reach));
  for (int i = -steps; i <= steps; ++i) {
    const double t = reach * i / steps;
    if (level.sample(q.x() + t * n.x(), q.y() + t * n.y()) >= 0.3 * peak) return true;
  }
  return false;
}

float peak_ink(const InkImage& level) {
  float p = 0.0f;
  for (float v : level.ink) p = std::max(p, v);
  return p;
}

void normalise_profile(double* g, int length) {
  double sum = 0;
  for (int i = 0; i < length; ++i) sum += std::abs(g[i]);
  const double d = sum + 0.01;
  for (int i = 0; i < length; ++i) g[i] /= d;
}

}  // namespace facesketch::detail
