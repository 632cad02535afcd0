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

// An H by W mask (any dtype, non-zero = true; converted to bool by numpy only if it is not a
// C-contiguous bool array already) checked against base.
void check_mask(const BoolArray& a, const FloatArray& base, const char* name) {
  if (a.ndim() != 2 || a.shape(0) != base.shape(0) || a.shape(1) != base.shape(1))
    throw std::invalid_argument(std::string("poisson_blend: ") + name +
                                " must be H by W like base");
}

}  // namespace

void bind_poisson(py::module_& m) {
  m.def(
      "poisson_blend",
      [](const FloatArray& base, const FloatArray& guidance, const BoolArray& mask,
         const std::optional<BoolArray>& valid) {
        if (base.ndim() != guidance.ndim())
          throw std::invalid_argument("poisson_blend: base and guidance shapes differ");
        if (base.ndim() != 3 && base.ndim() != 2)
          throw std::invalid_argument("image arrays must be H by W or H by W by C");
        const int h = static_cast<int>(base.shape(0)), w = static_cast<int>(base.shape(1));
        const int c = base.ndim() == 3 ? static_cast<int>(base.shape(2)) : 1;
        const int gc = guidance.ndim() == 3 ? static_cast<int>(guidance.shape(2)) : 1;
        if (h && w && c <= 0)
          throw std::invalid_argument("poisson_blend: base has invalid dimensions");
        if (guidance.shape(0) != h || guidance.shape(1) != w || (h && w && gc != c))
          throw std::invalid_argument(
              "poisson_blend: guidance is " + std::to_string(guidance.shape(1)) + "x" +
              std::to_string(guidance.shape(0)) + "x" + std::to_string(gc) + ", base is " +
              std::to_string(w) + "x" + std::to_string(h) + "x" + std::to_string(c));
        check_mask(mask, base, "mask");
        if (valid) check_mask(*valid, base, "valid");
        // The result is a fresh array (numpy's allocation: huge pages for large ones), base
        // and guidance are read in place.
        py::array_t<float> out(base.ndim() == 3 ? std::vector<py::ssize_t>{h, w, c}
                                                : std::vector<py::ssize_t>{h, w});
        const auto* mk = reinterpret_cast<const unsigned char*>(mask.data());
        const auto* vd = valid ? reinterpret_cast<const unsigned char*>(valid->data()) : nullptr;
        float* o = out.mutable_data();
        {
          py::gil_scoped_release release;
          poisson_blend_into(base.data(), guidance.data(), w, h, c, mk, vd, o);
        }
        return out;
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
