// SPDX-License-Identifier: GPL-3.0-or-later
// Images cross the Python boundary as float32 numpy arrays (shared by _core and _imageio).
#include "bindings.h"

namespace facesketch::python {

Image from_numpy(const py::array_t<float, py::array::c_style | py::array::forcecast>& a) {
  if (a.ndim() != 3 && a.ndim() != 2)
    throw std::invalid_argument("image arrays must be H by W or H by W by C");
  Image img(static_cast<int>(a.shape(1)), static_cast<int>(a.shape(0)),
            a.ndim() == 3 ? static_cast<int>(a.shape(2)) : 1);
  std::copy(a.data(), a.data() + a.size(), img.pixels.begin());
  return img;
}

py::array_t<float> image_to_numpy(Image&& img) {
  auto* holder = new std::vector<float>(std::move(img.pixels));
  py::capsule owner(holder, [](void* p) { delete static_cast<std::vector<float>*>(p); });
  return py::array_t<float>({img.height, img.width, img.channels}, holder->data(), owner);
}

void register_errors(py::module_& m) {
  static py::exception<facesketch::Error> error(m, "Error", PyExc_RuntimeError);
  py::register_local_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const facesketch::Error& e) {
      py::set_error(error, e.what());
    }
  });
}

}  // namespace facesketch::python
