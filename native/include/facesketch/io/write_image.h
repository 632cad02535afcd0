// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>

#include "facesketch/io/image.h"

namespace facesketch {

/// Write an image with OpenImageIO; the format follows the extension (8-bit for PNG/JPEG, values
/// clamped to 0..1). Written to a temporary file and renamed, so a failed write leaves nothing.
/// Throws std::invalid_argument for an empty image, facesketch::Error on I/O failure.
void write_image(const Image& image, const std::string& path);

}  // namespace facesketch
