// SPDX-License-Identifier: GPL-3.0-or-later
#include "bindings.h"
#include "facesketch/error.h"

PYBIND11_MODULE(_facesketch, m) {
  namespace py = pybind11;
  m.doc() =
      "FaceSketch native core: statistical face prior, 3D landmarks, MeshIK surfaces and textures "
      "(Sucontphunt & Neumann). Bad input raises ValueError; I/O and numerical failures raise "
      "facesketch Error (a RuntimeError).";
  static py::exception<facesketch::Error> error(m, "Error", PyExc_RuntimeError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const facesketch::Error& e) {
      error(e.what());
    }
  });
  facesketch::python::bind_io(m);
  facesketch::python::bind_prior(m);
  facesketch::python::bind_landmarks(m);
  facesketch::python::bind_surface(m);
  facesketch::python::bind_texture(m);
  facesketch::python::bind_poisson(m);
}
