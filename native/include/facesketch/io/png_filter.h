// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace facesketch {

/// The five PNG scanline filter types (PNG specification, section 9.2).
enum class PngFilter : std::uint8_t { none = 0, sub = 1, up = 2, average = 3, paeth = 4 };

/// Largest width·height png_unfilter accepts (16384², as addon/facesketch/core/png.py).
constexpr std::int64_t kPngMaxPixels = std::int64_t{1} << 28;

/// Bytes in one PNG scanline without its filter-type byte: ceil(width·bits_per_pixel / 8).
///
/// Inputs:
///   width  pixels per row, > 0 and <= kPngMaxPixels
///   bits_per_pixel  channels·bit_depth: 1, 2, 4, or a multiple of 8 from 8 to 64
/// Throws std::invalid_argument naming the bad value.
std::size_t png_row_bytes(int width, int bits_per_pixel);

/// Reverse the scanline filters of a non-interlaced PNG image (or of one Adam7 pass, given the
/// pass's width and height).
///
/// Inputs:
///   data  size bytes: the zlib-decompressed IDAT stream, height rows, each one filter-type byte
///     (0 None, 1 Sub, 2 Up, 3 Average, 4 Paeth) followed by row_bytes =
///     png_row_bytes(width, bits_per_pixel) bytes; may be null only if size is 0
///   width, height  image size in pixels, both > 0, width·height <= kPngMaxPixels
///   bits_per_pixel  channels·bit_depth: 1, 2, 4, or a multiple of 8 from 8 to 64; the filters'
///     left neighbour is max(1, bits_per_pixel / 8) bytes back
/// Returns height by row_bytes bytes, row-major: the raw scanlines, filter bytes removed
///   (samples still packed and big-endian as in the file).
/// Throws std::invalid_argument if a size is out of range, if size != height·(1 + row_bytes)
/// (naming both), or if a row's filter type is > 4 (naming the row). Never reads outside data.
std::vector<std::uint8_t> png_unfilter(const std::uint8_t* data, std::size_t size, int width,
                                       int height, int bits_per_pixel);

/// Filter raw scanlines for a PNG IDAT stream (before zlib compression): the first row with
/// `first_row`, every other row with `filter`. The default, Sub then Up, is what png.py writes:
/// on the MakeHuman skin textures at zlib level 1 it is 22 % smaller than no filtering and about
/// 3 % larger than the best single filter (Average), unlike Average or Paeth it does not inflate
/// line art, and both its types unfilter fast (Up has no left-neighbour dependency at all).
///
/// Inputs:
///   rows  height by row_bytes bytes, row-major: the raw scanlines
///   height  rows, > 0
///   row_bytes  bytes per row, > 0, height·row_bytes <= 2^31
///   bytes_per_pixel  the filters' left-neighbour distance max(1, bits_per_pixel / 8), 1..8
///   filter  the filter type of rows 1..height-1
///   first_row  the filter type of row 0 (whose prior row is zero: Up there equals None)
/// Returns height·(1 + row_bytes) bytes: per row the filter-type byte then the filtered bytes;
///   png_unfilter of it (with the matching width and bits_per_pixel) returns `rows`.
/// Throws std::invalid_argument naming a value that is out of range.
std::vector<std::uint8_t> png_filter(const std::uint8_t* rows, int height, std::size_t row_bytes,
                                     int bytes_per_pixel, PngFilter filter = PngFilter::up,
                                     PngFilter first_row = PngFilter::sub);

}  // namespace facesketch
