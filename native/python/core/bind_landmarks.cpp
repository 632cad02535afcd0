// SPDX-License-Identifier: GPL-3.0-or-later
#include <limits>
#include <optional>

#include "../bindings.h"
#include "facesketch/landmarks/active_shape_model.h"
#include "facesketch/landmarks/landmark_detector.h"
#include "facesketch/landmarks/landmark_estimator.h"
#include "facesketch/landmarks/landmark_posterior.h"
#include "facesketch/landmarks/procrustes_2d.h"

namespace facesketch::python {

namespace {

using ImageArray = py::array_t<float, py::array::c_style | py::array::forcecast>;

LandmarkDetectorOptions detector_options(int max_iterations, double converged_fraction,
                                         double low_confidence_threshold, bool multi_start,
                                         bool weighted_fit) {
  LandmarkDetectorOptions o;
  o.multi_start = multi_start;
  o.weighted_fit = weighted_fit;
  o.max_iterations_per_level = max_iterations;
  o.converged_fraction = converged_fraction;
  o.low_confidence_threshold = low_confidence_threshold;
  return o;
}

LandmarkDetection run_detector(const LandmarkDetector& d, const Image& img,
                               const std::optional<MatrixXdR>& initial,
                               const std::optional<std::vector<bool>>& observed,
                               const LandmarkDetectorOptions& o) {
  if (!initial) return d.detect(img, o);
  const std::vector<bool> obs =
      observed ? *observed : std::vector<bool>(static_cast<size_t>(initial->rows()), true);
  return d.detect(img, *initial, obs, o);
}

void bind_detector(py::module_& m) {
  py::class_<ActiveShapeModelOptions>(m, "ActiveShapeModelOptions",
                                      "Training settings of the sketch Active Shape Model.")
      .def(py::init<>())
      .def_readwrite("levels", &ActiveShapeModelOptions::levels)
      .def_readwrite("profile_half_length", &ActiveShapeModelOptions::profile_half_length)
      .def_readwrite("search_half_length", &ActiveShapeModelOptions::search_half_length)
      .def_readwrite("canonical_face_size", &ActiveShapeModelOptions::canonical_face_size)
      .def_readwrite("blur_sigma", &ActiveShapeModelOptions::blur_sigma)
      .def_readwrite("min_explained_variance", &ActiveShapeModelOptions::min_explained_variance)
      .def_readwrite("max_shape_components", &ActiveShapeModelOptions::max_shape_components)
      .def_readwrite("covariance_regularization",
                     &ActiveShapeModelOptions::covariance_regularization);
  py::class_<ActiveShapeModel>(m, "ActiveShapeModel",
                               "Active Shape Model of the 83 sketch landmarks (shape PCA + "
                               "normalised gradient profile models per level).")
      .def(py::init<>())
      .def_readonly("options", &ActiveShapeModel::options)
      .def_readonly("shape", &ActiveShapeModel::shape)
      .def_readonly("neighbours", &ActiveShapeModel::neighbours)
      .def_readonly("profile_mean", &ActiveShapeModel::profile_mean)
      .def_readonly("profile_cost_p90", &ActiveShapeModel::profile_cost_p90)
      .def_readonly("ink_hit_rate", &ActiveShapeModel::ink_hit_rate,
                    "#L: share of training sketches with ink at the landmark")
      .def_readonly("pose_scale", &ActiveShapeModel::pose_scale)
      .def_readonly("pose_rotation", &ActiveShapeModel::pose_rotation)
      .def_readonly("pose_translation", &ActiveShapeModel::pose_translation)
      .def_readonly("num_training_images", &ActiveShapeModel::num_training_images)
      .def_property_readonly("num_landmarks", &ActiveShapeModel::num_landmarks)
      .def_property_readonly("canonical_image_size", &ActiveShapeModel::canonical_image_size)
      .def("empty", &ActiveShapeModel::empty, "True when no detector was trained.");
  m.attr("DETECTOR_FORMAT_VERSION") = ActiveShapeModel::kFormatVersion;
  m.attr("MIN_DETECT_IMAGE_SIDE") = kMinDetectImageSide;
  m.attr("MAX_DETECT_IMAGE_SIDE") = kMaxDetectImageSide;
  m.def("landmark_contour_neighbours_83", &landmark_contour_neighbours_83,
        "#L by 2 contour neighbours of the 83 landmarks (their difference is the tangent).");
  py::class_<ActiveShapeModelTrainer>(m, "ActiveShapeModelTrainer",
                                      "Collects training sketches one at a time; finish() builds "
                                      "the ActiveShapeModel.")
      .def(py::init<const MatrixXiR&, const ActiveShapeModelOptions&>(), py::arg("neighbours"),
           py::arg("options") = ActiveShapeModelOptions())
      .def(
          "add",
          [](ActiveShapeModelTrainer& t, const ImageArray& image,
             const Eigen::Ref<const MatrixXdR>& points) {
            Image img = from_numpy(image);
            MatrixXdR p = points;
            py::gil_scoped_release release;
            t.add(img, p);
          },
          py::arg("image"), py::arg("points"),
          "Add a sketch (H by W [by C] float array, 0..1) and its #L by 2 true points (pixels).")
      .def_property_readonly("size", &ActiveShapeModelTrainer::size, "Examples added so far.")
      .def(
          "finish",
          [](const ActiveShapeModelTrainer& t) {
            py::gil_scoped_release release;
            return t.finish();
          },
          "Build the model (Procrustes + PCA shape model, profile models, mean pose).");

  py::class_<LandmarkDetection>(m, "LandmarkDetection", "The 83 landmarks found in a sketch.")
      .def_readonly("points", &LandmarkDetection::points, "#L by 2 pixels (y down)")
      .def_readonly("confidence", &LandmarkDetection::confidence, "0..1")
      .def_readonly("low_confidence", &LandmarkDetection::low_confidence)
      .def_readonly("point_cost", &LandmarkDetection::point_cost,
                    "#L final profile cost / the training 90th percentile")
      .def_readonly("shape_coefficients", &LandmarkDetection::shape_coefficients,
                    "b in units of sqrt(lambda)")
      .def_readonly("iterations", &LandmarkDetection::iterations, "per level, coarse to fine")
      .def_readonly("ink_support", &LandmarkDetection::ink_support,
                    "#L: 1 ink found at an inked landmark, 0 missing, -1 not an inked landmark")
      .def_readonly("ink_fraction", &LandmarkDetection::ink_fraction)
      .def_readonly("ink_box", &LandmarkDetection::ink_box, "x0 y0 x1 y1 pixels");
  py::class_<LandmarkDetector>(m, "LandmarkDetector",
                               "Multi-resolution Active Shape Model search for the 83 landmarks.")
      .def(py::init<const ActiveShapeModel&>(), py::arg("model"))
      .def(
          "detect",
          [](const LandmarkDetector& d, const ImageArray& image,
             const std::optional<MatrixXdR>& initial,
             const std::optional<std::vector<bool>>& observed, int max_iterations,
             double converged_fraction, double low_confidence_threshold, bool multi_start,
             bool weighted_fit) {
            Image img = from_numpy(image);
            const auto o = detector_options(max_iterations, converged_fraction,
                                            low_confidence_threshold, multi_start, weighted_fit);
            py::gil_scoped_release release;
            return run_detector(d, img, initial, observed, o);
          },
          py::arg("image"), py::arg("initial") = py::none(), py::arg("observed") = py::none(),
          py::arg("max_iterations_per_level") = 12, py::arg("converged_fraction") = 0.9,
          py::arg("low_confidence_threshold") = 0.75, py::arg("multi_start") = true,
          py::arg("weighted_fit") = true,
          "Detect the landmarks in an H by W [by C] float image (dark lines on light paper). "
          "initial: optional #L by 2 starting points (observed flags mark the valid ones). Raises "
          "ValueError for a blank, mostly dark, too small or too large image.")
      .def("fit_shape", &LandmarkDetector::fit_shape, py::arg("points"),
           py::arg("weights") = Eigen::VectorXd(),
           "The closest plausible shape (similarity + |b| <= 3 sqrt(lambda)) to #L by 2 points.")
      .def_static("fit_weight", &fit_weight, py::arg("cost_ratio"), py::arg("ink"),
                  "Weight of a searched point in the shape fit: 1 / (1 + cost_ratio), times "
                  "kNoInkWeight when ink is 0 (an inked landmark without ink).")
      .def_property_readonly("model", &LandmarkDetector::model,
                             py::return_value_policy::reference_internal);
  m.def(
      "generalized_procrustes",
      [](const Eigen::Ref<const MatrixXdR>& shapes, bool tangent_space) {
        const ProcrustesResult r = generalized_procrustes(shapes, 20, 1e-9, tangent_space);
        return py::make_tuple(r.mean, r.aligned);
      },
      py::arg("shapes"), py::arg("tangent_space") = true,
      "Generalised Procrustes analysis of #N by 2·#L shapes: (mean #L by 2, aligned #N by 2·#L).");
}

}  // namespace

void bind_landmarks(py::module_& m) {
  bind_detector(m);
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
  py::class_<LandmarkPosterior>(m, "LandmarkPosterior",
                                "Gaussian posterior of the 3D landmarks given the 2D ones.")
      .def_readonly("covariance", &LandmarkPosterior::covariance, "3·#L by 3·#L, mm²")
      .def_readonly("std_mm", &LandmarkPosterior::std_mm, "#L by 3, mm")
      .def_readonly("placed", &LandmarkPosterior::placed);
  m.def(
      "landmark_posterior",
      [](const LandmarkEstimator& e, const LandmarkEstimate& est, const std::vector<bool>& observed,
         const Camera& camera, double pixel_noise_px, double camera_prior_std) {
        LandmarkPosteriorOptions o;
        o.pixel_noise_px = pixel_noise_px;
        o.camera_prior_std = camera_prior_std;
        py::gil_scoped_release release;
        return landmark_posterior(e, est, observed, camera, o);
      },
      py::arg("estimator"), py::arg("estimate"), py::arg("observed"), py::arg("camera"),
      py::arg("pixel_noise_px") = 1.0,
      py::arg("camera_prior_std") = std::numeric_limits<double>::infinity(),
      "Posterior covariance of an estimate's 3D landmarks (PPCA linearised at the estimate, the "
      "camera marginalised; landmark_posterior.h).");
}

}  // namespace facesketch::python
