// SPDX-License-Identifier: GPL-3.0-or-later
#include "../bindings.h"
#include "facesketch/texture/rasterize_uv.h"
#include "facesketch/texture/resample_texture.h"

namespace facesketch::python {


void bind_texture(py::module_& m) {
  using RefD = Eigen::Ref<const MatrixXdR>;
  using RefI = Eigen::Ref<const MatrixXiR>;
  m.def(
      "rasterize_uv",
      [](const RefD& uv, const RefI& triangles, int width, int height, int gutter) {
        UvRaster r;
        {
          py::gil_scoped_release release;
          r = rasterize_uv(uv, triangles, width, height, gutter);
        }
        py::array_t<int> tri({r.height, r.width});
        std::copy(r.triangle.begin(), r.triangle.end(), tri.mutable_data());
        py::array_t<float> bary({r.height, r.width, 3});
        std::copy(r.barycentric.begin(), r.barycentric.end(), bary.mutable_data());
        py::array_t<bool> inside({r.height, r.width});
        std::copy(r.inside.begin(), r.inside.end(), inside.mutable_data());
        return py::make_tuple(tri, bary, inside);
      },
      py::arg("uv"), py::arg("triangles"), py::arg("width"), py::arg("height"),
      py::arg("gutter") = 2,
      "Rasterise triangles in UV space: (triangle id H by W, −1 outside; barycentrics H by W by 3; "
      "inside H by W, false for gutter texels).");
  m.def(
      "resample_texture",
      [](const py::array_t<float, py::array::c_style | py::array::forcecast>& source,
         const RefD& source_uv, const RefD& target_uv, const RefI& triangles, int width, int height,
         int gutter, float background) {
        Image src = from_numpy(source);
        Image out;
        {
          py::gil_scoped_release release;
          const UvRaster r = rasterize_uv(target_uv, triangles, width, height, gutter);
          out = resample_texture(src, source_uv, triangles, r, background);
        }
        return image_to_numpy(std::move(out));
      },
      py::arg("source"), py::arg("source_uv"), py::arg("target_uv"), py::arg("triangles"),
      py::arg("width"), py::arg("height"), py::arg("gutter") = 2, py::arg("background") = 0.0f,
      "Move a texture (H by W by C float array) from layout source_uv to layout target_uv "
      "(both #V by 2) on the same triangles; returns height by width by C.");
}

}  // namespace facesketch::python
