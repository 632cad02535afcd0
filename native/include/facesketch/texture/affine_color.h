// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>

namespace facesketch {

/// An affine colour map of the first three channels, as fitted by the skin-tone transfer
/// (issue 14: the CIELAB forehead match fitted in sRGB): for a texel colour c = (r, g, b),
///
///     c' = clamp(M.topRows<3>()ᵀ c + M.row(3)ᵀ, 0, 1),
///
/// `M` being 4 by 3 (rows: the r, g, b coefficients, then the offset).
using AffineColorMap = Eigen::Matrix<double, 4, 3, Eigen::RowMajor>;

/// Apply `map` to the texels of `image` where `mask` is non-zero, in place. `image` holds
/// width·height·channels floats (row-major from the top-left, channel-interleaved, channels ≥ 3;
/// channels beyond the third are kept), `mask` width·height bytes (nullptr: every texel).
/// Throws std::invalid_argument for fewer than 3 channels, negative sizes or a non-finite map.
void apply_affine_color(float* image, int width, int height, int channels,
                        const unsigned char* mask, const AffineColorMap& map);

}  // namespace facesketch
