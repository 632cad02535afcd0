// SPDX-License-Identifier: GPL-3.0-or-later
#include "../bindings.h"
#include "facesketch/io/array_archive.h"

namespace facesketch::python {

void bind_io(py::module_& m) {
  m.def("model_file_version", &ArrayArchive::peek_version, py::arg("path"),
        "The format version stored in a FaceSketch model file (raises Error if it is not one).");
}

}  // namespace facesketch::python
