// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>

#include "facesketch/io/image.h"

namespace facesketch {

/// Largest width or height read_image accepts (larger files are refused, not downsampled).
constexpr int kMaxImageSide = 16384;

/// Read an image file with OpenImageIO (PNG, JPEG, TIFF, EXR, ...) as floats. Throws
/// facesketch::Error naming the path when the file is missing, not an image, empty, or larger than
/// kMaxImageSide on a side.
Image read_image(const std::string& path, const std::string& format = "");

/// Width, height and channel count of an image file, from its header only (nothing decoded).
/// Throws facesketch::Error like read_image for a missing or unreadable file.
struct ImageSize {
  int width = 0;
  int height = 0;
  int channels = 0;
};
ImageSize read_image_size(const std::string& path, const std::string& format = "");

}  // namespace facesketch
