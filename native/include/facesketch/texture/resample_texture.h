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
///
/// A texture moved within one layout (source_uv the target's own layout) passes that layout's
/// raster: the raster is the expensive part and is made once per texture size by its user.
Image resample_texture(const Image& source, const Eigen::Ref<const MatrixXdR>& source_uv,
                       const Eigen::Ref<const MatrixXiR>& triangles, const UvRaster& target,
                       float background = 0.0f);

/// The same into caller-owned storage, without copying the source: `source` holds
/// source_height·source_width·channels floats (row-major from the top-left, channel-interleaved,
/// like Image::pixels) and `out` target.height·target.width·channels floats, every one of which
/// is written. Bit-identical to resample_texture.
void resample_texture_into(const float* source, int source_width, int source_height, int channels,
                           const Eigen::Ref<const MatrixXdR>& source_uv,
                           const Eigen::Ref<const MatrixXiR>& triangles, const UvRaster& target,
                           float background, float* out);

}  // namespace facesketch
