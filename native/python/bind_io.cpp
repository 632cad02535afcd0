// SPDX-License-Identifier: GPL-3.0-or-later
#include "bindings.h"
#include "facesketch/io/array_archive.h"
#include "facesketch/io/read_image.h"
#include "facesketch/io/write_image.h"

namespace facesketch::python {

namespace {

py::array_t<float> to_numpy(Image&& img) {
  auto* holder = new std::vector<float>(std::move(img.pixels));
  py::capsule owner(holder, [](void* p) { delete static_cast<std::vector<float>*>(p); });
  return py::array_t<float>({img.height, img.width, img.channels}, holder->data(), owner);
}

}  // namespace

Image from_numpy(const py::array_t<float, py::array::c_style | py::array::forcecast>& a) {
  if (a.ndim() != 3 && a.ndim() != 2)
    throw std::invalid_argument("image arrays must be H by W or H by W by C");
  Image img(static_cast<int>(a.shape(1)), static_cast<int>(a.shape(0)),
            a.ndim() == 3 ? static_cast<int>(a.shape(2)) : 1);
  std::copy(a.data(), a.data() + a.size(), img.pixels.begin());
  return img;
}

py::array_t<float> image_to_numpy(Image&& img) { return to_numpy(std::move(img)); }

void bind_io(py::module_& m) {
  m.def(
      "read_image",
      [](const std::string& path) {
        Image img;
        {
          py::gil_scoped_release release;
          img = read_image(path);
        }
        return to_numpy(std::move(img));
      },
      py::arg("path"),
      "Read an image file (OpenImageIO) as a float32 array H by W by C (values as stored, 8-bit "
      "files scaled to 0..1, top row first). Raises Error for a missing, unreadable, empty or "
      "oversized (> 16384 px) image.");
  m.def(
      "read_image_size",
      [](const std::string& path) {
        ImageSize s;
        {
          py::gil_scoped_release release;
          s = read_image_size(path);
        }
        return py::make_tuple(s.width, s.height, s.channels);
      },
      py::arg("path"),
      "(width, height, channels) of an image file from its header, nothing decoded. Raises "
      "Error for a missing or unreadable file.");
  m.def(
      "write_image",
      [](const py::array_t<float, py::array::c_style | py::array::forcecast>& a,
         const std::string& path) {
        Image img = from_numpy(a);
        py::gil_scoped_release release;
        write_image(img, path);
      },
      py::arg("image"), py::arg("path"),
      "Write a float array H by W by C (0..1, clamped) as an 8-bit image; the format follows the "
      "extension. Written atomically: a failed write leaves no file.");
  m.def("model_file_version", &ArrayArchive::peek_version, py::arg("path"),
        "The format version stored in a FaceSketch model file (raises Error if it is not one).");
}

}  // namespace facesketch::python
