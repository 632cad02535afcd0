// SPDX-License-Identifier: GPL-3.0-or-later
// The byte layouts of the fuzz targets' inputs, shared by the harnesses (decode) and
// make_fuzz_corpus (encode), so the seed corpora are exactly what the harnesses read.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

#include "facesketch/io/image.h"

namespace facesketch::fuzz {

using Bytes = std::vector<unsigned char>;

// ---- fuzz_detector_image: [width-1][height-1][channels][flags][observed: 8 bytes][floats...]
// width and height 1..256, channels 0..5 (0 and 5 are invalid), the pixels the float32 values
// that follow, cycled to fill the image (all 1 = paper when there are none).
constexpr std::size_t kImageHeader = 12;
enum ImageFlags : std::uint8_t {
  kInitialPoints = 1,   ///< detect from initial points: the first 2·#L floats, times the width
  kWrongPixelCount = 2  ///< one pixel value too few (an inconsistent Image)
};

struct ImageInput {
  Image image;
  std::uint8_t flags = 0;
  std::uint64_t observed = 0;  ///< bit i % 64: point i observed
  std::vector<float> floats;   ///< the raw values after the header
};

inline ImageInput decode_image(const std::uint8_t* data, std::size_t size) {
  ImageInput in;
  if (size < kImageHeader) return in;
  in.image.width = 1 + data[0];
  in.image.height = 1 + data[1];
  in.image.channels = data[2] % 6;
  in.flags = data[3];
  std::memcpy(&in.observed, data + 4, 8);
  in.floats.resize((size - kImageHeader) / 4);
  if (!in.floats.empty()) std::memcpy(in.floats.data(), data + kImageHeader, 4 * in.floats.size());
  std::size_t n = static_cast<std::size_t>(in.image.width) * in.image.height * in.image.channels;
  if ((in.flags & kWrongPixelCount) && n > 0) --n;
  in.image.pixels.resize(n, 1.0f);
  for (std::size_t i = 0; i < n && !in.floats.empty(); ++i)
    in.image.pixels[i] = in.floats[i % in.floats.size()];
  return in;
}

inline Bytes encode_image(const Image& img, std::uint8_t flags, std::uint64_t observed) {
  Bytes b(kImageHeader);
  b[0] = static_cast<std::uint8_t>(img.width - 1);
  b[1] = static_cast<std::uint8_t>(img.height - 1);
  b[2] = static_cast<std::uint8_t>(img.channels);
  b[3] = flags;
  std::memcpy(b.data() + 4, &observed, 8);
  const std::size_t off = b.size();
  b.resize(off + 4 * img.pixels.size());
  if (!img.pixels.empty()) std::memcpy(b.data() + off, img.pixels.data(), 4 * img.pixels.size());
  return b;
}

// ---- fuzz_png_unfilter: [width: uint16][height: uint8][bpp index][mode][refilter][data...]
// bits per pixel kBitsPerPixel[index % 12] (the last two invalid); mode 0: height is taken from
// the data size (the common, consistent case), 1: as given (sizes that disagree).
constexpr std::size_t kPngHeader = 6;
constexpr int kBitsPerPixel[12] = {1, 2, 4, 8, 16, 24, 32, 48, 64, 40, 3, 0};

}  // namespace facesketch::fuzz
