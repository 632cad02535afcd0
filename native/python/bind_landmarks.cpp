// SPDX-License-Identifier: GPL-3.0-or-later
#include "bindings.h"
#include "facesketch/landmarks/landmark_estimator.h"

namespace facesketch::python {

void bind_landmarks(py::module_& m) {
  py::enum_<Projection>(m, "Projection", "Sketch camera model (paper section 5, Fig. 2).")
      .value("PERSPECTIVE", Projection::Perspective)
      .value("PARALLEL", Projection::Parallel);
  py::class_<Camera>(m, "Camera", "Sketch camera in pixels; looks along the model's −Z axis.")
      .def(py::init([](Projection p, double f, std::pair<double, double> pp, int w, int h) {
             Camera c;
             c.projection = p;
             c.focal_length_px = f;
             c.principal_point = Eigen::Vector2d(pp.first, pp.second);
             c.width = w;
             c.height = h;
             return c;
           }),
           py::arg("projection"), py::arg("focal_length_px"), py::arg("principal_point"),
           py::arg("width"), py::arg("height"))
      .def_readwrite("projection", &Camera::projection)
      .def_readwrite("focal_length_px", &Camera::focal_length_px)
      .def_readwrite("principal_point", &Camera::principal_point)
      .def_readwrite("width", &Camera::width)
      .def_readwrite("height", &Camera::height);
  m.def("default_focal_length_px", &default_focal_length_px, py::arg("width"), py::arg("height"),
        "Default focal length: d = 22 mm over an 8 mm field = 2.75 × the larger image side.");
  py::class_<LandmarkEstimate>(m, "LandmarkEstimate", "3D landmarks estimated from a sketch.")
      .def_readonly("landmarks", &LandmarkEstimate::landmarks, "#L by 3, mm, model frame")
      .def_readonly("coefficients", &LandmarkEstimate::coefficients)
      .def_readonly("camera_centre", &LandmarkEstimate::camera_centre)
      .def_readonly("parallel_scale", &LandmarkEstimate::parallel_scale)
      .def_readonly("sigma2", &LandmarkEstimate::sigma2)
      .def_readonly("reprojection_rms_px", &LandmarkEstimate::reprojection_rms_px)
      .def_readonly("iterations", &LandmarkEstimate::iterations)
      .def_readonly("converged", &LandmarkEstimate::converged)
      .def_readonly("energy", &LandmarkEstimate::energy);
  py::class_<LandmarkEstimator>(m, "LandmarkEstimator",
                                "Perspective/parallel 3D landmark estimation with PPCA/EM (§5).")
      .def(py::init<const Pca&>(), py::arg("landmark_pca"))
      .def(
          "estimate",
          [](const LandmarkEstimator& e, const Eigen::Ref<const MatrixXdR>& points,
             const std::vector<bool>& observed, const Camera& camera, int max_iterations,
             double tolerance, const Eigen::VectorXd& prior_mean) {
            LandmarkEstimatorOptions o;
            o.max_iterations = max_iterations;
            o.tolerance = tolerance;
            o.prior_mean = prior_mean;
            py::gil_scoped_release release;
            return e.estimate(points, observed, camera, o);
          },
          py::arg("points"), py::arg("observed"), py::arg("camera"),
          py::arg("max_iterations") = 200, py::arg("tolerance") = 1e-4,
          py::arg("prior_mean") = Eigen::VectorXd(),
          "Estimate #L by 3 landmarks from #L by 2 pixel points (observed flags mark placed ones); "
          "prior_mean (3·#L) replaces the PCA mean, e.g. by a gender × ethnicity group mean.")
      .def_static("project", &LandmarkEstimator::project, py::arg("points"), py::arg("camera"),
                  py::arg("centre"), py::arg("parallel_scale") = 0.0,
                  "Project #L by 3 model-frame points: #L by 2 pixels.")
      .def_property_readonly("num_landmarks", &LandmarkEstimator::num_landmarks)
      .def_property_readonly("sigma2_ml", &LandmarkEstimator::sigma2_ml);
}

}  // namespace facesketch::python
