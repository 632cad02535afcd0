// SPDX-License-Identifier: GPL-3.0-or-later
// libFuzzer target: png_unfilter (native/src/io/png_filter.cpp) on arbitrary scanline data and
// sizes. Bad sizes and filter types must be std::invalid_argument; a stream it accepts must
// unfilter to height x row_bytes bytes that png_filter + png_unfilter give back unchanged.
#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <vector>

#include "facesketch/io/png_filter.h"
#include "fuzz_inputs.h"

using namespace facesketch;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < fuzz::kPngHeader) return 0;
  const int width = 1 + (data[0] | (data[1] << 8));  // 1..65536
  int height = 1 + data[2];
  const int bpp = fuzz::kBitsPerPixel[data[3] % 12];
  const bool as_given = data[4] & 1;
  const auto refilter = static_cast<PngFilter>(data[5] % 5);
  const std::uint8_t* stream = data + fuzz::kPngHeader;
  std::size_t n = size - fuzz::kPngHeader;
  std::size_t row_bytes = 0;
  try {
    row_bytes = png_row_bytes(width, bpp);
  } catch (const std::invalid_argument&) {
    try {  // the same refusal from png_unfilter
      png_unfilter(stream, n, width, height, bpp);
    } catch (const std::invalid_argument&) {
      return 0;
    }
    std::abort();  // accepted what png_row_bytes refused
  }
  if (!as_given) {
    height =
        static_cast<int>(std::max<std::size_t>(1, std::min<std::size_t>(256, n / (row_bytes + 1))));
    if (n >= static_cast<std::size_t>(height) * (row_bytes + 1)) n = height * (row_bytes + 1);
  }
  std::vector<std::uint8_t> rows;
  try {
    rows = png_unfilter(n ? stream : nullptr, n, width, height, bpp);
  } catch (const std::invalid_argument&) {
    return 0;
  }
  if (rows.size() != static_cast<std::size_t>(height) * row_bytes) std::abort();
  // round trip: filter the raw rows again (any filter) and unfilter: the same bytes
  const int bytes_per_pixel = bpp < 8 ? 1 : bpp / 8;
  const std::vector<std::uint8_t> filtered =
      png_filter(rows.data(), height, row_bytes, bytes_per_pixel, refilter, refilter);
  if (png_unfilter(filtered.data(), filtered.size(), width, height, bpp) != rows) std::abort();
  return 0;
}
