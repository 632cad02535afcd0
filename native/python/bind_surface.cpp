// SPDX-License-Identifier: GPL-3.0-or-later
#include "bindings.h"
#include "facesketch/surface/deformation_gradient_solver.h"

namespace facesketch::python {

void bind_surface(py::module_& m) {
  using RefD = Eigen::Ref<const MatrixXdR>;
  py::class_<DeformationGradientSolver>(
      m, "DeformationGradientSolver",
      "Prefactored vertex solve of MeshIK (paper Eq. 4): argmin_x ‖T x − A‖² + w‖C x − S‖².")
      .def(py::init([](const RefD& rest, const Eigen::Ref<const MatrixXiR>& triangles,
                       const std::vector<int>& constrained, double weight) {
             py::gil_scoped_release release;
             return new DeformationGradientSolver(rest, triangles, constrained, weight);
           }),
           py::arg("rest"), py::arg("triangles"), py::arg("constrained") = std::vector<int>{},
           py::arg("constraint_weight") = 1.0,
           "Factor the normal equations for a rest mesh (#V by 3, #F by 3) and constrained "
           "vertices.")
      .def(
          "solve",
          [](const DeformationGradientSolver& s, const RefD& gradients, const RefD& targets) {
            py::gil_scoped_release release;
            return s.solve(gradients, targets);
          },
          py::arg("gradients"), py::arg("targets") = MatrixXdR(0, 3),
          "Vertex positions (#V by 3) from #F by 9 gradients and #C by 3 constraint targets.")
      .def("apply_gradient", &DeformationGradientSolver::apply_gradient, py::arg("vertices"),
           "T x: the per-triangle gradient of vertex positions (#F by 9).")
      .def_property_readonly("num_vertices", &DeformationGradientSolver::num_vertices)
      .def_property_readonly("num_triangles", &DeformationGradientSolver::num_triangles);
}

}  // namespace facesketch::python
