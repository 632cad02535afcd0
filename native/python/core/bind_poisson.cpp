// SPDX-License-Identifier: GPL-3.0-or-later
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "../bindings.h"
#include "facesketch/texture/poisson_blend.h"

namespace facesketch::python {


namespace {

using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;
using BoolArray = py::array_t<bool, py::array::c_style | py::array::forcecast>;

// An H by W mask (any dtype, non-zero = true) as H·W bytes.
std::vector<unsigned char> mask_bytes(const BoolArray& a, const FloatArray& base,
                                      const char* name) {
  if (a.ndim() != 2 || a.shape(0) != base.shape(0) || a.shape(1) != base.shape(1))
    throw std::invalid_argument(std::string("poisson_blend: ") + name +
                                " must be H by W like base");
  const bool* p = a.data();
  return std::vector<unsigned char>(p, p + a.size());
}

}  // namespace

void bind_poisson(py::module_& m) {
  m.def(
      "poisson_blend",
      [](const FloatArray& base, const FloatArray& guidance, const BoolArray& mask,
         const std::optional<BoolArray>& valid) {
        if (base.ndim() != guidance.ndim())
          throw std::invalid_argument("poisson_blend: base and guidance shapes differ");
        Image b = from_numpy(base), g = from_numpy(guidance);
        std::vector<unsigned char> mk = mask_bytes(mask, base, "mask");
        std::vector<unsigned char> vd;
        if (valid) vd = mask_bytes(*valid, base, "valid");
        Image out;
        {
          py::gil_scoped_release release;
          out = poisson_blend(b, g, mk, vd);
        }
        const bool flat = base.ndim() == 2;
        py::array result = image_to_numpy(std::move(out));
        if (flat) result = result.reshape({base.shape(0), base.shape(1)});
        return result;
      },
      py::arg("base"), py::arg("guidance"), py::arg("mask"), py::arg("valid") = py::none(),
      "Poisson image editing (Pérez, Gangnet & Blake 2003) in UV space: inside mask ∧ valid the "
      "result takes the gradients of guidance, with the base as Dirichlet boundary, so a regional "
      "texture blends into base without a seam. base and guidance are float32 H by W by C (or "
      "H by W) arrays of the same shape; mask and valid are H by W arrays (bool or uint8, "
      "non-zero = true); valid=None means every texel is valid. Invalid texels (background, "
      "other UV islands) are left out of the system (Neumann) and never read. A masked region "
      "with no valid unmasked neighbour takes the guidance. Texels outside the region are "
      "copied from base. Returns a float32 array of base's shape. Raises ValueError on "
      "mismatched shapes or non-finite input, Error if the solve fails.");
}

}  // namespace facesketch::python
