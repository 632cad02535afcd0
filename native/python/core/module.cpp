// SPDX-License-Identifier: GPL-3.0-or-later
// facesketch._core: the native core for Python and Blender. It links no image or file-format
// library (images cross as numpy arrays), only Eigen's headers, libstdc++ and libm.
#include "../bindings.h"

PYBIND11_MODULE(_core, m) {
  m.doc() =
      "FaceSketch native core: statistical face prior, 3D landmarks, MeshIK surfaces and textures "
      "(Sucontphunt & Neumann). Bad input raises ValueError; I/O and numerical failures raise "
      "facesketch Error (a RuntimeError).";
  namespace fp = facesketch::python;
  fp::register_errors(m);
  fp::bind_io(m);
  fp::bind_prior(m);
  fp::bind_landmarks(m);
  fp::bind_surface(m);
  fp::bind_texture(m);
  fp::bind_poisson(m);
  fp::bind_png(m);
  fp::bind_registration(m);
}
