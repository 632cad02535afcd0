// SPDX-License-Identifier: GPL-3.0-or-later
// Internal helpers shared by the ASM trainer and the detector (not installed).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "facesketch/landmarks/active_shape_model.h"
#include "facesketch/landmarks/ink_image.h"
#include "facesketch/types.h"

namespace facesketch::detail {

/// Input pixels p ↔ level-0 canonical pixels q = scale·(p − centre) + half.
struct CanonicalFrame {
  double scale = 1.0;
  Eigen::Vector2d centre{0.0, 0.0};
  double half = 0.0;

  MatrixXdR to_canonical(const Eigen::Ref<const MatrixXdR>& p) const;
  MatrixXdR to_image(const Eigen::Ref<const MatrixXdR>& q) const;
};

/// The frame that maps the ink box onto the canonical face size (centre onto the image centre).
CanonicalFrame frame_from_ink_box(const InkStatistics& stats, const ActiveShapeModelOptions& o,
                                  int canonical_size);

/// The canonical Gaussian pyramid: level 0 is the ink resampled into the frame (each canonical
/// pixel the mean of a supersampled grid over its footprint), level l + 1 the 2×2 mean of level
/// l; every level is then blurred by options.blur_sigma.
/// (The picture is first box-averaged by the integer factor ⌊footprint⌋ over the part the frame
/// sees, which reads every input pixel once and allocates nothing of the input's size.)
std::vector<InkImage> canonical_pyramid(const Image& picture, const InkLevels& levels,
                                        const CanonicalFrame& frame,
                                        const ActiveShapeModelOptions& o, int canonical_size);

/// Unit contour normals of a #L by 2 shape: the tangent p[next] − p[prev] turned by +90°.
MatrixXdR contour_normals(const MatrixXdR& shape, const MatrixXiR& neighbours);

/// Gradients of the ink along the normal at q (level pixels): out[t + half], t = −half..half,
/// central differences of samples one level pixel apart.
void sample_gradients(const InkImage& level, const Eigen::Vector2d& q, const Eigen::Vector2d& n,
                      int half, double* out);

/// Levels checked for a sketch: throws std::invalid_argument for a dark picture (median
/// luminance < 0.4: a photo or a negative) or one without contrast (blank paper).
InkLevels sketch_levels(const Image& picture);

/// 1 when the level has ink of at least 30 % of its peak (never when the peak is below 0.05:
/// no ink in view) within ±reach pixels of q along n.
bool ink_near(const InkImage& level, float peak, const Eigen::Vector2d& q, const Eigen::Vector2d& n,
              double reach);
/// The largest ink value of a level.
float peak_ink(const InkImage& level);

/// Divide a profile by Σ|g| (+ a small floor so an empty profile stays ~0).
void normalise_profile(double* g, int length);

}  // namespace facesketch::detail
