// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/io/png_filter.h"

#include <algorithm>
#include <cstdlib>
#include <stdexcept>
#include <string>

namespace facesketch {

namespace {

using Byte = std::uint8_t;

static_assert(sizeof(std::size_t) >= 8, "the size arithmetic below assumes a 64-bit size_t");

/// The Paeth predictor (PNG specification, section 9.4) of left a, above b, upper-left c:
/// the specification's "a if pa <= pb and pa <= pc, else b if pb <= pc, else c", written as two
/// strict-minimum updates, which compile to conditional moves (no unpredictable branches).
inline int paeth(int a, int b, int c) {
  int pa = std::abs(b - c);                // |p - a| with p = a + b - c
  const int pb = std::abs(a - c);          // |p - b|
  const int pc = std::abs(a + b - 2 * c);  // |p - c|
  int pred = a;
  if (pb < pa) {
    pa = pb;
    pred = b;
  }
  return pc < pa ? c : pred;
}

void check_bits_per_pixel(int bits_per_pixel, const char* who) {
  const bool ok = bits_per_pixel == 1 || bits_per_pixel == 2 || bits_per_pixel == 4 ||
                  (bits_per_pixel >= 8 && bits_per_pixel <= 64 && bits_per_pixel % 8 == 0);
  if (!ok)
    throw std::invalid_argument(std::string(who) +
                                ": bits_per_pixel must be 1, 2, 4 or a multiple of 8 up to 64, "
                                "got " +
                                std::to_string(bits_per_pixel));
}

/// Reverse one row's filter in place: `cur` holds the filtered bytes on entry and the raw bytes
/// on return; `prev` is the previous raw row (zeros for the first row).
void unfilter_row(int type, Byte* cur, const Byte* prev, std::size_t n, std::size_t bpp) {
  const std::size_t head = bpp < n ? bpp : n;  // bytes without a left neighbour
  switch (type) {
    case 0:
      break;
    case 1:
      for (std::size_t i = bpp; i < n; ++i) cur[i] = static_cast<Byte>(cur[i] + cur[i - bpp]);
      break;
    case 2:
      for (std::size_t i = 0; i < n; ++i) cur[i] = static_cast<Byte>(cur[i] + prev[i]);
      break;
    case 3:
      for (std::size_t i = 0; i < head; ++i) cur[i] = static_cast<Byte>(cur[i] + (prev[i] >> 1));
      for (std::size_t i = bpp; i < n; ++i)
        cur[i] = static_cast<Byte>(cur[i] + ((cur[i - bpp] + prev[i]) >> 1));
      break;
    default:  // 4, Paeth; with a = c = 0 the predictor is b
      for (std::size_t i = 0; i < head; ++i) cur[i] = static_cast<Byte>(cur[i] + prev[i]);
      for (std::size_t i = bpp; i < n; ++i)
        cur[i] = static_cast<Byte>(cur[i] + paeth(cur[i - bpp], prev[i], prev[i - bpp]));
      break;
  }
}

}  // namespace

std::size_t png_row_bytes(int width, int bits_per_pixel) {
  if (width <= 0 || width > kPngMaxPixels)
    throw std::invalid_argument("png_row_bytes: width must be in 1.." +
                                std::to_string(kPngMaxPixels) + ", got " + std::to_string(width));
  check_bits_per_pixel(bits_per_pixel, "png_row_bytes");
  return (static_cast<std::size_t>(width) * static_cast<std::size_t>(bits_per_pixel) + 7) / 8;
}

std::vector<std::uint8_t> png_unfilter(const std::uint8_t* data, std::size_t size, int width,
                                       int height, int bits_per_pixel) {
  if (width <= 0)
    throw std::invalid_argument("png_unfilter: width must be positive, got " +
                                std::to_string(width));
  if (height <= 0)
    throw std::invalid_argument("png_unfilter: height must be positive, got " +
                                std::to_string(height));
  const std::int64_t pixels = static_cast<std::int64_t>(width) * height;
  if (pixels > kPngMaxPixels)
    throw std::invalid_argument("png_unfilter: width x height = " + std::to_string(pixels) +
                                " pixels exceeds the limit of " + std::to_string(kPngMaxPixels));
  check_bits_per_pixel(bits_per_pixel, "png_unfilter");
  const std::size_t n = png_row_bytes(width, bits_per_pixel);
  const std::size_t h = static_cast<std::size_t>(height);
  const std::size_t expected = h * (n + 1);  // <= 2^28 * 65, no overflow
  if (size != expected)
    throw std::invalid_argument("png_unfilter: expected " + std::to_string(expected) +
                                " bytes (height x (1 + row_bytes) = " + std::to_string(h) +
                                " x (1 + " + std::to_string(n) + ")), got " + std::to_string(size));
  if (data == nullptr) throw std::invalid_argument("png_unfilter: data is null");
  const std::size_t bpp = bits_per_pixel < 8 ? 1 : static_cast<std::size_t>(bits_per_pixel / 8);

  // Check every filter type first, so nothing is allocated for a stream that will be refused.
  for (std::size_t y = 0; y < h; ++y)
    if (data[y * (n + 1)] > 4)
      throw std::invalid_argument("png_unfilter: row " + std::to_string(y) + " has filter type " +
                                  std::to_string(data[y * (n + 1)]) + " (must be 0..4)");

  std::vector<Byte> out(h * n);
  const std::vector<Byte> zero(n, 0);
  for (std::size_t y = 0; y < h; ++y) {
    const Byte* src = data + y * (n + 1);
    Byte* cur = out.data() + y * n;
    std::copy(src + 1, src + 1 + n, cur);
    unfilter_row(src[0], cur, y == 0 ? zero.data() : cur - n, n, bpp);
  }
  return out;
}

std::vector<std::uint8_t> png_filter(const std::uint8_t* rows, int height, std::size_t row_bytes,
                                     int bytes_per_pixel, PngFilter filter, PngFilter first_row) {
  if (height <= 0)
    throw std::invalid_argument("png_filter: height must be positive, got " +
                                std::to_string(height));
  if (row_bytes == 0 || row_bytes > (std::size_t{1} << 31) / static_cast<std::size_t>(height))
    throw std::invalid_argument("png_filter: row_bytes must be in 1..2^31 / height, got " +
                                std::to_string(row_bytes) + " for height " +
                                std::to_string(height));
  if (bytes_per_pixel < 1 || bytes_per_pixel > 8)
    throw std::invalid_argument("png_filter: bytes_per_pixel must be in 1..8, got " +
                                std::to_string(bytes_per_pixel));
  for (const PngFilter f : {filter, first_row})
    if (static_cast<int>(f) > 4)
      throw std::invalid_argument("png_filter: filter type must be 0..4, got " +
                                  std::to_string(static_cast<int>(f)));
  if (rows == nullptr) throw std::invalid_argument("png_filter: rows is null");

  const std::size_t n = row_bytes, h = static_cast<std::size_t>(height);
  const std::size_t bpp = static_cast<std::size_t>(bytes_per_pixel);
  const std::size_t head = bpp < n ? bpp : n;  // bytes without a left neighbour
  std::vector<Byte> out(h * (n + 1));
  const std::vector<Byte> zero(n, 0);
  for (std::size_t y = 0; y < h; ++y) {
    const Byte* x = rows + y * n;
    const Byte* b = y == 0 ? zero.data() : x - n;
    const PngFilter type = y == 0 ? first_row : filter;
    Byte* dst = out.data() + y * (n + 1);
    *dst++ = static_cast<Byte>(type);
    switch (type) {
      case PngFilter::none:
        std::copy(x, x + n, dst);
        break;
      case PngFilter::sub:
        std::copy(x, x + head, dst);
        for (std::size_t i = bpp; i < n; ++i) dst[i] = static_cast<Byte>(x[i] - x[i - bpp]);
        break;
      case PngFilter::up:
        for (std::size_t i = 0; i < n; ++i) dst[i] = static_cast<Byte>(x[i] - b[i]);
        break;
      case PngFilter::average:
        for (std::size_t i = 0; i < head; ++i) dst[i] = static_cast<Byte>(x[i] - (b[i] >> 1));
        for (std::size_t i = bpp; i < n; ++i)
          dst[i] = static_cast<Byte>(x[i] - ((x[i - bpp] + b[i]) >> 1));
        break;
      case PngFilter::paeth:
        for (std::size_t i = 0; i < head; ++i) dst[i] = static_cast<Byte>(x[i] - b[i]);
        for (std::size_t i = bpp; i < n; ++i)
          dst[i] = static_cast<Byte>(x[i] - paeth(x[i - bpp], b[i], b[i - bpp]));
        break;
    }
  }
  return out;
}

}  // namespace facesketch
