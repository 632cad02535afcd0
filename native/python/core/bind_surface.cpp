// SPDX-License-Identifier: GPL-3.0-or-later
#include "../bindings.h"
#include "facesketch/surface/deformation_gradient_solver.h"
#include "facesketch/surface/linear_landmark_fit.h"
#include "facesketch/surface/rbf_deformation.h"
#include "facesketch/surface/similarity_transform.h"
#include "facesketch/surface/surface_solver.h"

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

  py::class_<SurfaceSolverOptions>(m, "SurfaceSolverOptions", "MeshIK weights and stopping rule.")
      .def(py::init<>())
      .def_readwrite("constraint_weight", &SurfaceSolverOptions::constraint_weight)
      .def_readwrite("prior_weight", &SurfaceSolverOptions::prior_weight)
      .def_readwrite("max_iterations", &SurfaceSolverOptions::max_iterations)
      .def_readwrite("tolerance", &SurfaceSolverOptions::tolerance);
  py::class_<SurfaceResult>(m, "SurfaceResult", "A MeshIK solution.")
      .def_readonly("vertices", &SurfaceResult::vertices)
      .def_readonly("coefficients", &SurfaceResult::coefficients)
      .def_readonly("iterations", &SurfaceResult::iterations)
      .def_readonly("converged", &SurfaceResult::converged)
      .def_readonly("energy", &SurfaceResult::energy)
      .def_readonly("landmark_rms_mm", &SurfaceResult::landmark_rms_mm);
  py::class_<MeshIkExamples>(m, "MeshIkExamples", "An example set laid out for MeshIK.")
      .def_property_readonly("count", &MeshIkExamples::count);
  py::class_<SurfaceSolver>(m, "SurfaceSolver",
                            "Prefactored MeshIK (paper Eq. 4 and 5): factor once, re-solve live.")
      .def(py::init([](const RefD& rest, const Eigen::Ref<const MatrixXiR>& triangles,
                       const std::vector<int>& constrained, const SurfaceSolverOptions& o) {
             py::gil_scoped_release release;
             return new SurfaceSolver(rest, triangles, constrained, o);
           }),
           py::arg("rest"), py::arg("triangles"), py::arg("constrained"),
           py::arg("options") = SurfaceSolverOptions{},
           "Factor MeshIK's normal equations for the mean face and the landmark vertices.")
      .def(
          "prepare",
          [](const SurfaceSolver& s, const EigenSurfaces& e) {
            py::gil_scoped_release release;
            return s.prepare(e);
          },
          py::arg("eigen_surfaces"),
          "Lay out eigen-surfaces for repeated solves with this solver (once per group).")
      .def(
          "solve",
          [](const SurfaceSolver& s, const MeshIkExamples& e, const RefD& targets) {
            py::gil_scoped_release release;
            return s.solve(e, targets);
          },
          py::arg("examples"), py::arg("targets"),
          "MeshIK over prepared examples to #C by 3 landmark targets (Gauss–Newton).")
      .def(
          "solve",
          [](const SurfaceSolver& s, const EigenSurfaces& e, const RefD& targets) {
            py::gil_scoped_release release;
            return s.solve(e, targets);
          },
          py::arg("examples"), py::arg("targets"),
          "MeshIK over eigen-surfaces to #C by 3 landmark targets (Gauss–Newton).")
      .def(
          "solve_blend",
          [](const SurfaceSolver& s, const MeshIkExamples& e, const RefD& cartoon, double beta,
             const RefD& targets) {
            py::gil_scoped_release release;
            return s.solve_blend(e, cartoon, beta, targets);
          },
          py::arg("examples"), py::arg("cartoon"), py::arg("beta"), py::arg("targets"),
          "Eq. 5: targets (1 − β)·A_human(c) + β·cartoon gradients (#F by 9).")
      .def(
          "solve_gradients",
          [](const SurfaceSolver& s, const RefD& g, const RefD& targets) {
            py::gil_scoped_release release;
            return s.solve_gradients(g, targets);
          },
          py::arg("gradients"), py::arg("targets"), "Vertices for fixed #F by 9 gradients.");

  py::class_<SimilarityTransform>(m, "SimilarityTransform", "x ↦ scale·R·x + t.")
      .def_readonly("scale", &SimilarityTransform::scale)
      .def_readonly("rotation", &SimilarityTransform::rotation)
      .def_readonly("translation", &SimilarityTransform::translation)
      .def("apply", &SimilarityTransform::apply, py::arg("points"), "Apply to #N by 3 points.");
  m.def("similarity_transform", &similarity_transform, py::arg("source"), py::arg("target"),
        py::arg("with_scale") = true,
        "Least-squares similarity (Umeyama) of source onto target; with_scale=False: rigid.");
  m.def(
      "rbf_deformation",
      [](const RefD& v, const RefD& c, const RefD& t, double reg) {
        py::gil_scoped_release release;
        return rbf_deformation(v, c, t, reg);
      },
      py::arg("vertices"), py::arg("controls"), py::arg("targets"),
      py::arg("regularization") = 1e-6,
      "RBF baseline [17]: deform vertices so controls move to targets (biharmonic kernel).");
  m.def(
      "linear_landmark_fit",
      [](const Pca& p, const std::vector<int>& lm, const RefD& t, double noise) {
        py::gil_scoped_release release;
        return linear_landmark_fit(p, lm, t, noise);
      },
      py::arg("vertex_pca"), py::arg("landmark_vertices"), py::arg("targets"),
      py::arg("noise_variance") = 1.0, "Linear baseline: MAP vertex-PCA fit to 3D landmarks.");
}

}  // namespace facesketch::python
