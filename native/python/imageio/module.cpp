// SPDX-License-Identifier: GPL-3.0-or-later
// facesketch._imageio: image files through OpenImageIO (JPEG, TIFF, ... for the command line and
// model building). Kept out of facesketch._core so that the module Blender loads links no image
// library; PNG is read and written without it (facesketch.core.png).
#include "../bindings.h"
#include "facesketch/io/read_image.h"
#include "facesketch/io/write_image.h"

PYBIND11_MODULE(_imageio, m) {
  namespace fp = facesketch::python;
  namespace py = pybind11;
  using facesketch::Image;
  m.doc() = "FaceSketch image files through OpenImageIO (source builds only).";
  fp::register_errors(m);
  m.def(
      "read_image",
      [](const std::string& path, const std::string& format) {
        Image img;
        {
          py::gil_scoped_release release;
          img = facesketch::read_image(path, format);
        }
        return fp::image_to_numpy(std::move(img));
      },
      py::arg("path"), py::arg("format") = "",
      "Read an image file as a float32 array H by W by C (values as stored, 8-bit files scaled "
      "to 0..1, top row first). format: the OpenImageIO plugin to use (\"jpeg\", \"tiff\", ...; "
      "empty: by the file name). Raises Error for a missing, unreadable, empty or oversized "
      "(> 16384 px) image.");
  m.def(
      "read_image_size",
      [](const std::string& path, const std::string& format) {
        facesketch::ImageSize s;
        {
          py::gil_scoped_release release;
          s = facesketch::read_image_size(path, format);
        }
        return py::make_tuple(s.width, s.height, s.channels);
      },
      py::arg("path"), py::arg("format") = "",
      "(width, height, channels) of an image file from its header, nothing decoded. Raises "
      "Error for a missing or unreadable file.");
  m.def(
      "write_image",
      [](const py::array_t<float, py::array::c_style | py::array::forcecast>& a,
         const std::string& path) {
        Image img = fp::from_numpy(a);
        py::gil_scoped_release release;
        facesketch::write_image(img, path);
      },
      py::arg("image"), py::arg("path"),
      "Write a float array H by W by C (0..1, clamped) as an 8-bit image; the format follows the "
      "extension. Written atomically: a failed write leaves no file.");
}
