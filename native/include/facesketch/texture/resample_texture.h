// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include "facesketch/io/image.h"
#include "facesketch/texture/rasterize_uv.h"
#include "facesketch/types.h"

namespace facesketch {

/// Bilinear lookup at texture coordinates (u, v) (v up), clamped at the borders; writes
/// `image.channels` values to `out`.
void sample_bilinear(const Image& image, double u, double v, float* out);

/// Move a texture from one UV layout to another on the same mesh: every texel covered by
/// `target` (a raster of the target layout) takes the colour of the same surface point in
/// `source`, whose layout is `source_uv` (#V by 2). Uncovered texels get `background`.
/// Throws std::invalid_argument on an empty source or mismatched sizes.
Image resample_texture(const Image& source, const Eigen::Ref<const MatrixXdR>& source_uv,
                       const Eigen::Ref<const MatrixXiR>& triangles, const UvRaster& target,
                       float background = 0.0f);

}  // namespace facesketch
