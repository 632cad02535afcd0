// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/landmarks/ink_image.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace facesketch {

InkImage::InkImage(int w, int h, float fill)
    : width(w), height(h), ink(static_cast<size_t>(std::max(0, w)) * std::max(0, h), fill) {}

double InkImage::sample(double x, double y) const {
  // pixel centres at integer + ½
  const double fx = x - 0.5, fy = y - 0.5;
  const double x0f = std::floor(fx), y0f = std::floor(fy);
  if (!(x0f >= -1.0 && y0f >= -1.0 && x0f < width && y0f < height)) return 0.0;
  const int x0 = static_cast<int>(x0f), y0 = static_cast<int>(y0f);
  const double tx = fx - x0f, ty = fy - y0f;
  auto v = [&](int xi, int yi) -> double {
    return (xi < 0 || yi < 0 || xi >= width || yi >= height) ? 0.0 : at(xi, yi);
  };
  return (1 - ty) * ((1 - tx) * v(x0, y0) + tx * v(x0 + 1, y0)) +
         ty * ((1 - tx) * v(x0, y0 + 1) + tx * v(x0 + 1, y0 + 1));
}

namespace {

void check_image(const Image& image, const char* who) {
  if (image.empty() || image.channels < 1 || image.channels > 4 ||
      image.pixels.size() != static_cast<size_t>(image.width) * image.height * image.channels)
    throw std::invalid_argument(std::string(who) +
                                ": expected a non-empty image with 1-4 channels, got " +
                                std::to_string(image.width) + "x" + std::to_string(image.height) +
                                "x" + std::to_string(image.channels));
}

/// Trimmed box and centroid from per-column and per-row ink counts.
template <class InkFn>
InkStatistics statistics(int width, int height, InkFn ink, double threshold, double trim) {
  InkStatistics s;
  std::vector<long> cols(width, 0), rows(height, 0);
  double sx = 0, sy = 0;
  for (int y = 0; y < height; ++y) {
    long row = 0;
    for (int x = 0; x < width; ++x)
      if (ink(x, y) >= threshold) {
        ++cols[x];
        ++row;
        sx += x + 0.5;
      }
    rows[y] = row;
    sy += row * (y + 0.5);
    s.ink_pixels += row;
  }
  s.ink_fraction = static_cast<double>(s.ink_pixels) / (static_cast<double>(width) * height);
  if (s.ink_pixels == 0) return s;
  s.centroid = {sx / s.ink_pixels, sy / s.ink_pixels};
  auto quantiles = [&](const std::vector<long>& h, double& lo, double& hi) {
    const double cut = trim * s.ink_pixels;
    long acc = 0;
    int i = 0;
    while (i < static_cast<int>(h.size()) - 1 && acc + h[i] <= cut) acc += h[i++];
    lo = i;
    acc = 0;
    int j = static_cast<int>(h.size()) - 1;
    while (j > 0 && acc + h[j] <= cut) acc += h[j--];
    hi = j + 1.0;
    if (hi <= lo) hi = lo + 1.0;
  };
  quantiles(cols, s.box_min.x(), s.box_max.x());
  quantiles(rows, s.box_min.y(), s.box_max.y());
  return s;
}

}  // namespace

InkImage ink_image(const Image& image, const InkLevels& levels) {
  check_image(image, "ink_image");
  InkImage out(image.width, image.height);
  for (int y = 0; y < image.height; ++y)
    for (int x = 0; x < image.width; ++x) out.at(x, y) = ink_at(image, x, y, levels);
  return out;
}

InkLevels ink_levels(const Image& image) {
  check_image(image, "ink_levels");
  constexpr int kBins = 1024;
  std::vector<long> hist(kBins, 0);
  // every other pixel of every other row on images above 512², a quarter of the work
  const int step = static_cast<long>(image.width) * image.height > 512L * 512L ? 2 : 1;
  long n_sampled = 0;
  for (int y = 0; y < image.height; y += step)
    for (int x = (y / step) % step; x < image.width; x += step) {
      const float l = std::clamp(luminance_at(image, x, y), 0.0f, 1.0f);
      ++hist[std::min(kBins - 1, static_cast<int>(l * kBins))];
      ++n_sampled;
    }
  const double n = static_cast<double>(n_sampled);
  auto quantile = [&](double count) {  // luminance of the count-th darkest pixel
    long acc = 0;
    for (int i = 0; i < kBins; ++i) {
      acc += hist[i];
      if (acc >= count) return (i + 0.5f) / kBins;
    }
    return 1.0f;
  };
  InkLevels levels;
  levels.paper = quantile(0.5 * n);
  levels.contrast = levels.paper - quantile(std::max(5.0, 0.0005 * n));
  return levels;
}

InkStatistics ink_statistics(const InkImage& ink, double threshold, double trim) {
  if (ink.width <= 0 || ink.height <= 0) return InkStatistics();
  return statistics(
      ink.width, ink.height, [&](int x, int y) { return ink.at(x, y); }, threshold, trim);
}

InkStatistics ink_statistics(const Image& image, const InkLevels& levels, double threshold,
                             double trim) {
  check_image(image, "ink_statistics");
  if (!(levels.contrast > 0))
    throw std::invalid_argument("ink_statistics: the ink contrast must be positive");
  return statistics(
      image.width, image.height, [&](int x, int y) { return ink_at(image, x, y, levels); },
      threshold, trim);
}

}  // namespace facesketch
