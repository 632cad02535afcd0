// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "facesketch/error.h"
#include "facesketch/io/image.h"

namespace facesketch::python {

namespace py = pybind11;

/// An H by W (by C) float array as an Image (copied), and back (moved, no copy).
Image from_numpy(const py::array_t<float, py::array::c_style | py::array::forcecast>& a);
py::array_t<float> image_to_numpy(Image&& img);

/// facesketch::Error as the module's Error (a RuntimeError); std::invalid_argument is ValueError.
void register_errors(py::module_& m);

void bind_io(py::module_& m);
void bind_prior(py::module_& m);
void bind_surface(py::module_& m);
void bind_texture(py::module_& m);
void bind_landmarks(py::module_& m);
void bind_poisson(py::module_& m);
void bind_png(py::module_& m);
void bind_registration(py::module_& m);

}  // namespace facesketch::python
