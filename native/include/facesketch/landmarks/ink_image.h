// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <vector>

#include "facesketch/io/image.h"

namespace facesketch {

/// A line drawing as ink density: 0 = paper, 1 = black ink. Single channel, row-major from the
/// top-left corner. Continuous coordinates put pixel (i, j)'s centre at (i + ½, j + ½), so a
/// point (x, y) in pixels of the landmark-file convention (INTERFACE.md) samples the same place.
struct InkImage {
  int width = 0;
  int height = 0;
  std::vector<float> ink;  ///< height·width values in 0..1

  InkImage() = default;
  InkImage(int w, int h, float fill = 0.0f);
  float& at(int x, int y) { return ink[static_cast<size_t>(y) * width + x]; }
  float at(int x, int y) const { return ink[static_cast<size_t>(y) * width + x]; }
  /// Bilinear sample at continuous coordinates (x, y); 0 (paper) outside the image.
  double sample(double x, double y) const;
};

/// Luminance of one pixel: Rec. 709 weights on the stored values, an alpha channel composited
/// over white paper; NaN counts as paper (1).
inline float luminance_at(const Image& image, int x, int y) {
  const float* p = &image.pixels[(static_cast<size_t>(y) * image.width + x) * image.channels];
  const int c = image.channels;
  float lum = c >= 3 ? 0.2126f * p[0] + 0.7152f * p[1] + 0.0722f * p[2] : p[0];
  if (c == 2 || c == 4) {
    const float a = p[c - 1] < 0.0f ? 0.0f : (p[c - 1] > 1.0f ? 1.0f : p[c - 1]);
    lum = a * lum + (1.0f - a);
  }
  return lum == lum ? lum : 1.0f;
}

/// How luminance maps to ink: ink = clamp((paper − luminance) / contrast, 0, 1). The default
/// is white paper and black ink (ink = 1 − luminance).
struct InkLevels {
  float paper = 1.0f;     ///< luminance of the paper
  float contrast = 1.0f;  ///< paper − luminance of full ink
};

/// The picture's own levels, so grey paper, pencil or faint scans read like black on white:
/// paper = the median luminance (most of a line drawing is paper), full ink = the luminance of
/// the darkest 0.05 % of the pixels (at least 5; thin lines cover only ~0.2 % of a sketch), from
/// a 1024-bin histogram (above 512² pixels, of every second pixel of every second row).
InkLevels ink_levels(const Image& image);

/// Ink density of one pixel of a picture under `levels`.
inline float ink_at(const Image& image, int x, int y, const InkLevels& levels = InkLevels()) {
  const float ink = (levels.paper - luminance_at(image, x, y)) / levels.contrast;
  return ink > 0.0f ? (ink < 1.0f ? ink : 1.0f) : 0.0f;
}

/// Ink density of a picture: 1 − luminance (Rec. 709 weights on the stored values), with an
/// alpha channel composited over white paper, clamped to 0..1. Accepts 1–4 channels; throws
/// std::invalid_argument for an empty image or another channel count.
/// With `levels`, ink is measured against them instead (see ink_levels).
InkImage ink_image(const Image& image, const InkLevels& levels = InkLevels());

/// Where the ink is (the detector's initialisation, paper-free: no manual click needed).
struct InkStatistics {
  long ink_pixels = 0;            ///< pixels with ink ≥ threshold
  double ink_fraction = 0.0;      ///< ink_pixels / all pixels
  Eigen::Vector2d box_min{0, 0};  ///< trimmed extent of the ink pixels (pixels)
  Eigen::Vector2d box_max{0, 0};
  Eigen::Vector2d centroid{0, 0};  ///< mean position of the ink pixels
};

/// Extent of the ink: the `trim` and 1 − `trim` quantiles of the ink pixels' x and y (so a stray
/// speck does not move the box), and their centroid. A pixel is ink when its density is at least
/// `threshold`.
InkStatistics ink_statistics(const InkImage& ink, double threshold = 0.35, double trim = 0.002);
/// The same, straight from a picture under `levels` (no ink image is made: one pass over the
/// pixels). Throws std::invalid_argument like ink_image.
InkStatistics ink_statistics(const Image& image, const InkLevels& levels, double threshold = 0.35,
                             double trim = 0.002);

}  // namespace facesketch
