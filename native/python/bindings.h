// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

namespace facesketch::python {

namespace py = pybind11;

void bind_io(py::module_& m);
void bind_prior(py::module_& m);
void bind_surface(py::module_& m);
void bind_texture(py::module_& m);
void bind_landmarks(py::module_& m);
void bind_poisson(py::module_& m);

}  // namespace facesketch::python
