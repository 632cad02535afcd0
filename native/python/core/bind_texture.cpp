// SPDX-License-Identifier: GPL-3.0-or-later
#include <algorithm>
#include <cstddef>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "../bindings.h"
#include "facesketch/texture/affine_color.h"
#include "facesketch/texture/rasterize_uv.h"
#include "facesketch/texture/resample_texture.h"

namespace facesketch::python {

namespace {

using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;

// A vector's storage as a numpy array of `shape` without a copy (the array owns the vector).
template <typename Array, typename T>
py::array owned_array(std::vector<T>&& v, std::vector<py::ssize_t> shape) {
  auto* holder = new std::vector<T>(std::move(v));
  py::capsule owner(holder, [](void* p) { delete static_cast<std::vector<T>*>(p); });
  using E = typename Array::value_type;
  return Array(shape, reinterpret_cast<const E*>(holder->data()), owner);
}

// A read-only numpy view of raster storage, kept alive by the raster's Python object.
template <typename Array, typename T>
py::array raster_view(const py::object& self, const std::vector<T>& v,
                      std::vector<py::ssize_t> shape) {
  using E = typename Array::value_type;
  Array a(shape, reinterpret_cast<const E*>(v.data()), self);
  a.attr("setflags")(py::arg("write") = false);
  return std::move(a);
}

// The source texture's dimensions; a 2D array is one channel.
void source_shape(const FloatArray& a, int* w, int* h, int* c) {
  if (a.ndim() != 3 && a.ndim() != 2)
    throw std::invalid_argument("image arrays must be H by W or H by W by C");
  *h = static_cast<int>(a.shape(0));
  *w = static_cast<int>(a.shape(1));
  *c = a.ndim() == 3 ? static_cast<int>(a.shape(2)) : 1;
}

py::array_t<float> resample(const FloatArray& source, const Eigen::Ref<const MatrixXdR>& source_uv,
                            const Eigen::Ref<const MatrixXiR>& triangles, const UvRaster& raster,
                            float background) {
  int sw, sh, nc;
  source_shape(source, &sw, &sh, &nc);
  // numpy allocates (uninitialised, huge pages for large arrays); every value is written.
  py::array_t<float> out({raster.height, raster.width, nc});
  float* o = out.mutable_data();
  {
    py::gil_scoped_release release;
    resample_texture_into(source.data(), sw, sh, nc, source_uv, triangles, raster, background, o);
  }
  return out;
}

}  // namespace

void bind_texture(py::module_& m) {
  using RefD = Eigen::Ref<const MatrixXdR>;
  using RefI = Eigen::Ref<const MatrixXiR>;
  m.def(
      "apply_affine_color",
      [](const FloatArray& image,
         const py::array_t<bool, py::array::c_style | py::array::forcecast>& mask,
         const Eigen::Ref<const MatrixXdR>& map) {
        if (image.ndim() != 3 || image.shape(2) < 3)
          throw std::invalid_argument("apply_affine_color: image must be H by W by C, C >= 3");
        const int h = static_cast<int>(image.shape(0)), w = static_cast<int>(image.shape(1));
        const int c = static_cast<int>(image.shape(2));
        if (mask.ndim() != 2 || mask.shape(0) != h || mask.shape(1) != w)
          throw std::invalid_argument("apply_affine_color: mask must be H by W like the image");
        if (map.rows() != 4 || map.cols() != 3)
          throw std::invalid_argument("apply_affine_color: map must be 4 by 3, got " +
                                      std::to_string(map.rows()) + " by " +
                                      std::to_string(map.cols()));
        const AffineColorMap mm = map;
        py::array_t<float> out({h, w, c});
        float* o = out.mutable_data();
        const auto* mk = reinterpret_cast<const unsigned char*>(mask.data());
        {
          py::gil_scoped_release release;
          std::copy(image.data(), image.data() + static_cast<std::size_t>(h) * w * c, o);
          apply_affine_color(o, w, h, c, mk, mm);
        }
        return out;
      },
      py::arg("image"), py::arg("mask"), py::arg("map"),
      "A copy of image (float32 H by W by C, C >= 3) whose first three channels, where mask "
      "(H by W) is true, become clamp([r g b 1] @ map, 0, 1), map being 4 by 3 (the skin-tone "
      "transfer's fitted affine sRGB map). Raises ValueError on bad shapes or a non-finite map.");
  m.def(
      "rasterize_uv",
      [](const RefD& uv, const RefI& triangles, int width, int height, int gutter) {
        UvRaster r;
        {
          py::gil_scoped_release release;
          r = rasterize_uv(uv, triangles, width, height, gutter);
        }
        const py::ssize_t h = r.height, w = r.width;
        return py::make_tuple(owned_array<py::array_t<int>>(std::move(r.triangle), {h, w}),
                              owned_array<py::array_t<float>>(std::move(r.barycentric), {h, w, 3}),
                              owned_array<py::array_t<bool>>(std::move(r.inside), {h, w}));
      },
      py::arg("uv"), py::arg("triangles"), py::arg("width"), py::arg("height"),
      py::arg("gutter") = 2,
      "Rasterise triangles in UV space: (triangle id H by W, −1 outside; barycentrics H by W by 3; "
      "inside H by W, false for gutter texels).");

  py::class_<UvRaster>(m, "UvRaster",
                       "A UV layout rasterised at one texture size, kept native so it can be "
                       "reused: UvRaster(uv, triangles, width, height, gutter=2) rasterises "
                       "like rasterize_uv; triangle, barycentric and inside are read-only numpy "
                       "views of it (no copies); resample_texture(source, source_uv, triangles, "
                       "raster) resamples onto it.")
      .def(py::init([](const RefD& uv, const RefI& triangles, int width, int height, int gutter) {
             py::gil_scoped_release release;
             return rasterize_uv(uv, triangles, width, height, gutter);
           }),
           py::arg("uv"), py::arg("triangles"), py::arg("width"), py::arg("height"),
           py::arg("gutter") = 2)
      .def_readonly("width", &UvRaster::width)
      .def_readonly("height", &UvRaster::height)
      .def_property_readonly(
          "triangle",
          [](const py::object& self) {
            const auto& r = self.cast<const UvRaster&>();
            return raster_view<py::array_t<int>>(self, r.triangle, {r.height, r.width});
          },
          "H by W covering triangle ids, −1 outside (read-only view).")
      .def_property_readonly(
          "barycentric",
          [](const py::object& self) {
            const auto& r = self.cast<const UvRaster&>();
            return raster_view<py::array_t<float>>(self, r.barycentric, {r.height, r.width, 3});
          },
          "H by W by 3 barycentric coordinates (read-only view).")
      .def_property_readonly(
          "inside",
          [](const py::object& self) {
            const auto& r = self.cast<const UvRaster&>();
            return raster_view<py::array_t<bool>>(self, r.inside, {r.height, r.width});
          },
          "H by W, true where the texel centre is inside its triangle, false for gutter texels "
          "(read-only view).")
      .def("covered", &UvRaster::covered, "Number of texels with a triangle (gutter included).");

  m.def(
      "resample_texture",
      [](const FloatArray& source, const RefD& source_uv, const RefI& triangles,
         const UvRaster& raster,
         float background) { return resample(source, source_uv, triangles, raster, background); },
      py::arg("source"), py::arg("source_uv"), py::arg("triangles"), py::arg("raster"),
      py::arg("background") = 0.0f,
      "Move a texture (H by W by C float array) from layout source_uv onto a UvRaster of the "
      "target layout (same triangles); returns raster.height by raster.width by C. Identical to "
      "the target_uv form with that raster's layout, size and gutter, without rasterising.");
  m.def(
      "resample_texture",
      [](const FloatArray& source, const RefD& source_uv, const RefD& target_uv,
         const RefI& triangles, int width, int height, int gutter, float background) {
        UvRaster r;
        {
          py::gil_scoped_release release;
          r = rasterize_uv(target_uv, triangles, width, height, gutter);
        }
        return resample(source, source_uv, triangles, r, background);
      },
      py::arg("source"), py::arg("source_uv"), py::arg("target_uv"), py::arg("triangles"),
      py::arg("width"), py::arg("height"), py::arg("gutter") = 2, py::arg("background") = 0.0f,
      "Move a texture (H by W by C float array) from layout source_uv to layout target_uv "
      "(both #V by 2) on the same triangles; returns height by width by C.");
}

}  // namespace facesketch::python
