// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "facesketch/io/png_filter.h"

using namespace facesketch;

namespace {

using Bytes = std::vector<std::uint8_t>;

Bytes random_bytes(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<int> byte(0, 255);
  Bytes b(n);
  for (auto& v : b) v = static_cast<std::uint8_t>(byte(rng));
  return b;
}

/// The message of the std::invalid_argument `f` throws ("" if it throws nothing).
template <class F>
std::string invalid_argument_message(F&& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

const PngFilter kAllFilters[] = {PngFilter::none, PngFilter::sub, PngFilter::up, PngFilter::average,
                                 PngFilter::paeth};

// Two 4-byte rows, one byte per pixel, and each filter type applied to both (computed by hand
// from the PNG specification; the second row exercises Paeth choosing a, b and c and every
// filter's modulo-256 wrap-around).
const Bytes kRow0 = {60, 10, 200, 190};
const Bytes kRow1 = {100, 7, 30, 255};
const Bytes kFiltered0[5] = {{60, 10, 200, 190},
                             {60, 206, 190, 246},
                             {60, 10, 200, 190},
                             {60, 236, 195, 90},
                             {60, 206, 190, 246}};
const Bytes kFiltered1[5] = {{100, 7, 30, 255},
                             {100, 163, 23, 225},
                             {40, 253, 86, 65},
                             {70, 208, 183, 145},
                             {40, 203, 86, 225}};

Bytes stream_of(int type0, const Bytes& row0, int type1, const Bytes& row1) {
  Bytes s;
  s.push_back(static_cast<std::uint8_t>(type0));
  s.insert(s.end(), row0.begin(), row0.end());
  s.push_back(static_cast<std::uint8_t>(type1));
  s.insert(s.end(), row1.begin(), row1.end());
  return s;
}

}  // namespace

TEST(PngFilter, RowBytes) {
  EXPECT_EQ(png_row_bytes(1, 1), 1u);
  EXPECT_EQ(png_row_bytes(8, 1), 1u);
  EXPECT_EQ(png_row_bytes(9, 1), 2u);
  EXPECT_EQ(png_row_bytes(3, 2), 1u);
  EXPECT_EQ(png_row_bytes(5, 4), 3u);
  EXPECT_EQ(png_row_bytes(7, 24), 21u);
  EXPECT_EQ(png_row_bytes(7, 64), 56u);
  EXPECT_THROW(png_row_bytes(0, 8), std::invalid_argument);
  EXPECT_THROW(png_row_bytes(4, 3), std::invalid_argument);
}

TEST(PngFilter, EachFilterTypeMatchesTheHandComputedExample) {
  const Bytes raw = [] {
    Bytes r = kRow0;
    r.insert(r.end(), kRow1.begin(), kRow1.end());
    return r;
  }();
  for (int t = 0; t < 5; ++t) {
    SCOPED_TRACE("filter type " + std::to_string(t));
    const Bytes stream = stream_of(t, kFiltered0[t], t, kFiltered1[t]);
    EXPECT_EQ(png_unfilter(stream.data(), stream.size(), 4, 2, 8), raw);
    EXPECT_EQ(png_filter(raw.data(), 2, 4, 1, kAllFilters[t], kAllFilters[t]), stream);
    // The second row alone after an unfiltered first row: the filter sees the same prior row.
    const Bytes mixed = stream_of(0, kRow0, t, kFiltered1[t]);
    EXPECT_EQ(png_unfilter(mixed.data(), mixed.size(), 4, 2, 8), raw);
    EXPECT_EQ(png_filter(raw.data(), 2, 4, 1, kAllFilters[t], PngFilter::none), mixed);
  }
}

TEST(PngFilter, UnfilterUndoesFilterForEveryPixelSize) {
  for (int bytes_per_pixel = 1; bytes_per_pixel <= 8; ++bytes_per_pixel) {
    const int width = 37, height = 23, bits = 8 * bytes_per_pixel;
    const std::size_t row_bytes = png_row_bytes(width, bits);
    ASSERT_EQ(row_bytes, static_cast<std::size_t>(width * bytes_per_pixel));
    Bytes raw = random_bytes(row_bytes * height, 1000 + static_cast<std::uint64_t>(bits));
    std::copy(raw.begin(), raw.begin() + row_bytes, raw.begin() + 3 * row_bytes);  // repeats
    for (const PngFilter f : kAllFilters)
      for (const PngFilter first : kAllFilters) {
        SCOPED_TRACE("bpp " + std::to_string(bytes_per_pixel) + ", filter " +
                     std::to_string(static_cast<int>(f)) + ", first row " +
                     std::to_string(static_cast<int>(first)));
        const Bytes s = png_filter(raw.data(), height, row_bytes, bytes_per_pixel, f, first);
        ASSERT_EQ(s.size(), height * (row_bytes + 1));
        EXPECT_EQ(s[0], static_cast<std::uint8_t>(first));
        for (int y = 1; y < height; ++y)
          EXPECT_EQ(s[y * (row_bytes + 1)], static_cast<std::uint8_t>(f));
        EXPECT_EQ(png_unfilter(s.data(), s.size(), width, height, bits), raw);
      }
  }
}

TEST(PngFilter, UnfilterUndoesFilterBelowOneBytePerPixel) {
  for (const int bits : {1, 2, 4})
    for (const int width : {1, 3, 8, 13}) {
      const int height = 9;
      const std::size_t row_bytes = png_row_bytes(width, bits);
      const Bytes raw = random_bytes(row_bytes * height, static_cast<std::uint64_t>(bits * width));
      for (const PngFilter f : kAllFilters) {
        const Bytes s = png_filter(raw.data(), height, row_bytes, 1, f, PngFilter::sub);
        EXPECT_EQ(png_unfilter(s.data(), s.size(), width, height, bits), raw)
            << bits << " bits, width " << width << ", filter " << static_cast<int>(f);
      }
    }
}

TEST(PngFilter, RandomPerRowFilterTypesRoundTrip) {
  // Rows filtered one by one with random types, then unfiltered in one call.
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<int> type(0, 4);
  for (const int bytes_per_pixel : {1, 2, 3, 4, 6, 8}) {
    const int width = 19, height = 31, bits = 8 * bytes_per_pixel;
    const std::size_t n = png_row_bytes(width, bits);
    const Bytes raw = random_bytes(n * height, 50 + static_cast<std::uint64_t>(bits));
    Bytes stream;
    for (int y = 0; y < height; ++y) {
      // Filter rows y-1..y with the row's type; the second output row is row y's filtering.
      const PngFilter f = kAllFilters[type(rng)];
      Bytes row;
      if (y == 0) {
        row = png_filter(raw.data(), 1, n, bytes_per_pixel, f, f);
      } else {
        const Bytes two = png_filter(raw.data() + (y - 1) * n, 2, n, bytes_per_pixel, f, f);
        row.assign(two.begin() + static_cast<std::ptrdiff_t>(n + 1), two.end());
      }
      stream.insert(stream.end(), row.begin(), row.end());
    }
    EXPECT_EQ(png_unfilter(stream.data(), stream.size(), width, height, bits), raw);
  }
}

TEST(PngFilter, BadSizesAndFilterTypesThrow) {
  const Bytes s = stream_of(0, kRow0, 1, kRow1);  // 10 bytes: 2 rows of 1 + 4
  EXPECT_NO_THROW(png_unfilter(s.data(), s.size(), 4, 2, 8));

  std::string msg = invalid_argument_message([&] { png_unfilter(s.data(), 9, 4, 2, 8); });
  EXPECT_NE(msg.find("expected 10"), std::string::npos) << msg;
  EXPECT_NE(msg.find("got 9"), std::string::npos) << msg;
  msg = invalid_argument_message([&] { png_unfilter(s.data(), s.size(), 4, 3, 8); });
  EXPECT_NE(msg.find("expected 15"), std::string::npos) << msg;
  EXPECT_NE(msg.find("got 10"), std::string::npos) << msg;
  EXPECT_NO_THROW(png_unfilter(s.data(), s.size(), 2, 2, 16));  // also 2 x (1 + 4) bytes
  EXPECT_NO_THROW(png_unfilter(s.data(), s.size(), 1, 2, 32));

  Bytes bad = s;
  bad[5] = 5;
  msg = invalid_argument_message([&] { png_unfilter(bad.data(), bad.size(), 4, 2, 8); });
  EXPECT_NE(msg.find("row 1"), std::string::npos) << msg;
  EXPECT_NE(msg.find("filter type 5"), std::string::npos) << msg;
  bad[5] = 255;
  EXPECT_THROW(png_unfilter(bad.data(), bad.size(), 4, 2, 8), std::invalid_argument);

  EXPECT_THROW(png_unfilter(s.data(), s.size(), 0, 2, 8), std::invalid_argument);
  EXPECT_THROW(png_unfilter(s.data(), s.size(), 4, 0, 8), std::invalid_argument);
  EXPECT_THROW(png_unfilter(s.data(), s.size(), -4, 2, 8), std::invalid_argument);
  EXPECT_THROW(png_unfilter(s.data(), s.size(), 4, -2, 8), std::invalid_argument);
  for (const int bits : {0, 3, 5, 12, 72, -8})
    EXPECT_THROW(png_unfilter(s.data(), s.size(), 4, 2, bits), std::invalid_argument) << bits;
  msg = invalid_argument_message([&] { png_unfilter(s.data(), s.size(), 1 << 15, 1 << 14, 8); });
  EXPECT_NE(msg.find("exceeds"), std::string::npos) << msg;
  EXPECT_THROW(png_unfilter(s.data(), s.size(), 1 << 30, 1 << 30, 8), std::invalid_argument);
  EXPECT_THROW(png_unfilter(nullptr, 0, 4, 2, 8), std::invalid_argument);
  EXPECT_THROW(png_unfilter(nullptr, 10, 4, 2, 8), std::invalid_argument);

  const Bytes raw(8, 1);
  EXPECT_NO_THROW(png_filter(raw.data(), 2, 4, 1));
  EXPECT_THROW(png_filter(raw.data(), 0, 4, 1), std::invalid_argument);
  EXPECT_THROW(png_filter(raw.data(), -1, 4, 1), std::invalid_argument);
  EXPECT_THROW(png_filter(raw.data(), 2, 0, 1), std::invalid_argument);
  EXPECT_THROW(png_filter(raw.data(), 2, 4, 0), std::invalid_argument);
  EXPECT_THROW(png_filter(raw.data(), 2, 4, 9), std::invalid_argument);
  EXPECT_THROW(png_filter(raw.data(), 1 << 20, std::size_t{1} << 12, 1), std::invalid_argument);
  EXPECT_THROW(png_filter(raw.data(), 2, 4, 1, static_cast<PngFilter>(5)), std::invalid_argument);
  EXPECT_THROW(png_filter(raw.data(), 2, 4, 1, PngFilter::up, static_cast<PngFilter>(9)),
               std::invalid_argument);
  EXPECT_THROW(png_filter(nullptr, 2, 4, 1), std::invalid_argument);
}

TEST(PngFilter, DefaultIsSubThenUp) {
  const Bytes raw = random_bytes(6 * 5, 3);
  const Bytes s = png_filter(raw.data(), 5, 6, 3);
  EXPECT_EQ(s, png_filter(raw.data(), 5, 6, 3, PngFilter::up, PngFilter::sub));
  EXPECT_EQ(s[0], 1);
  EXPECT_EQ(s[7], 2);
}
