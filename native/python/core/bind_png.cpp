// SPDX-License-Identifier: GPL-3.0-or-later
//
// PNG scanline (un)filtering for addon/facesketch/core/png.py, which does the zlib part with
// Python's zlib module. Registered by `void bind_png(py::module_& m);` in bindings.h and
// `fp::bind_png(m);` in core/module.cpp.
#include <string>
#include <vector>

#include "../bindings.h"
#include "facesketch/io/png_filter.h"

namespace facesketch::python {

namespace {

/// An H by row_bytes uint8 array that owns `rows` (moved, no copy).
py::array_t<std::uint8_t> rows_to_numpy(std::vector<std::uint8_t>&& rows, std::size_t height,
                                        std::size_t row_bytes) {
  auto* holder = new std::vector<std::uint8_t>(std::move(rows));
  py::capsule owner(holder, [](void* p) { delete static_cast<std::vector<std::uint8_t>*>(p); });
  return py::array_t<std::uint8_t>({height, row_bytes}, holder->data(), owner);
}

}  // namespace

void bind_png(py::module_& m) {
  m.def(
      "png_unfilter",
      [](const py::buffer& data, int width, int height, int channels, int bit_depth) {
        if (channels < 1 || channels > 4)
          throw std::invalid_argument("png_unfilter: channels must be 1..4, got " +
                                      std::to_string(channels));
        if (bit_depth != 1 && bit_depth != 2 && bit_depth != 4 && bit_depth != 8 && bit_depth != 16)
          throw std::invalid_argument("png_unfilter: bit_depth must be 1, 2, 4, 8 or 16, got " +
                                      std::to_string(bit_depth));
        const py::buffer_info info = data.request();
        if (info.ndim != 1 || info.itemsize != 1 || info.strides[0] != 1)
          throw std::invalid_argument(
              "png_unfilter: data must be a contiguous bytes-like object of single bytes");
        const int bits_per_pixel = channels * bit_depth;
        std::vector<std::uint8_t> rows;
        {
          py::gil_scoped_release release;
          rows = png_unfilter(static_cast<const std::uint8_t*>(info.ptr),
                              static_cast<std::size_t>(info.size), width, height, bits_per_pixel);
        }
        const auto h = static_cast<std::size_t>(height);  // > 0: png_unfilter checked it
        const std::size_t row_bytes = rows.size() / h;
        return rows_to_numpy(std::move(rows), h, row_bytes);
      },
      py::arg("data"), py::arg("width"), py::arg("height"), py::arg("channels"),
      py::arg("bit_depth"),
      "Reverse the PNG scanline filters (types 0..4) of a non-interlaced image or one Adam7 "
      "pass. data: the zlib-decompressed IDAT stream (bytes-like), height rows of one "
      "filter-type byte + row_bytes = ceil(width * channels * bit_depth / 8) bytes. channels "
      "1..4 (1 for palette images), bit_depth 1, 2, 4, 8 or 16. Returns a uint8 array "
      "(height, row_bytes) of the raw scanlines (samples still packed, 16-bit big-endian). "
      "Raises ValueError for a wrong data size, a filter type > 4 or sizes out of range "
      "(width * height <= 2**28). Releases the GIL.");
  m.def(
      "png_filter",
      [](const py::array_t<std::uint8_t, py::array::c_style>& raw, int bytes_per_pixel, int filter,
         int first_row_filter) {
        if (raw.ndim() != 2 || raw.shape(0) <= 0 || raw.shape(1) <= 0)
          throw std::invalid_argument(
              "png_filter: raw must be a non-empty uint8 array (height, row_bytes)");
        if (raw.shape(0) > (std::int64_t{1} << 30))
          throw std::invalid_argument("png_filter: too many rows: " + std::to_string(raw.shape(0)));
        for (const int f : {filter, first_row_filter})
          if (f < 0 || f > 4)
            throw std::invalid_argument("png_filter: filter types must be 0..4, got " +
                                        std::to_string(f));
        const int height = static_cast<int>(raw.shape(0));
        const auto row_bytes = static_cast<std::size_t>(raw.shape(1));
        std::vector<std::uint8_t> out;
        {
          py::gil_scoped_release release;
          out =
              png_filter(raw.data(), height, row_bytes, bytes_per_pixel,
                         static_cast<PngFilter>(filter), static_cast<PngFilter>(first_row_filter));
        }
        return py::bytes(reinterpret_cast<const char*>(out.data()), out.size());
      },
      py::arg("raw"), py::arg("bytes_per_pixel"), py::arg("filter") = 2,
      py::arg("first_row_filter") = 1,
      "Filter raw PNG scanlines for zlib compression: raw is a uint8 array (height, row_bytes); "
      "bytes_per_pixel (1..8) is the filters' left-neighbour distance, max(1, channels * "
      "bit_depth / 8). Row 0 gets filter type first_row_filter, the others `filter` (0 None, "
      "1 Sub, 2 Up, 3 Average, 4 Paeth; default Sub then Up). Returns bytes: height rows of the "
      "filter-type byte + row_bytes bytes, the IDAT stream before compression. Raises "
      "ValueError for sizes or filter types out of range. Releases the GIL.");
}

}  // namespace facesketch::python
