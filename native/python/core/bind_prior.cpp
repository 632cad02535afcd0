// SPDX-License-Identifier: GPL-3.0-or-later
#include <optional>

#include "../bindings.h"
#include "facesketch/model/build_statistical_model.h"
#include "facesketch/model/statistical_model.h"
#include "facesketch/prior/deformation_gradients.h"
#include "facesketch/prior/eigen_surfaces.h"
#include "facesketch/prior/gaussian_mixture.h"
#include "facesketch/prior/pca.h"
#include "facesketch/prior/polar_decomposition.h"
#include "facesketch/prior/skin_tone_likelihood.h"

namespace facesketch::python {

using RefD = Eigen::Ref<const MatrixXdR>;
using RefI = Eigen::Ref<const MatrixXiR>;

void bind_prior(py::module_& m) {
  py::class_<Pca>(m, "Pca",
                  "A PCA: mean (D), components (#K by D, orthonormal rows), variances (#K).")
      .def_readonly("mean", &Pca::mean)
      .def_readonly("components", &Pca::components)
      .def_readonly("variances", &Pca::variances)
      .def_readonly("total_variance", &Pca::total_variance)
      .def_property_readonly("num_components", &Pca::num_components)
      .def_property_readonly("dimension", &Pca::dimension)
      .def_property_readonly("explained_variance", &Pca::explained_variance,
                             "Fraction of the total variance the retained components explain.")
      .def("project", &Pca::project, py::arg("x"), "Coefficients of one sample (D).")
      .def("reconstruct", &Pca::reconstruct, py::arg("coefficients"),
           "mean + componentsᵀ · coefficients.");

  m.def(
      "pca",
      [](const RefD& samples, double min_explained_variance, int max_components) {
        PcaOptions o;
        o.min_explained_variance = min_explained_variance;
        o.max_components = max_components;
        py::gil_scoped_release release;
        return pca(samples, o);
      },
      py::arg("samples"), py::arg("min_explained_variance") = 0.95, py::arg("max_components") = -1,
      "PCA of the rows of samples (#N by D), keeping the fewest components that explain "
      "min_explained_variance of the variance.");

  m.def(
      "polar_decomposition",
      [](const Eigen::Matrix3d& a) {
        const PolarDecomposition p = polar_decomposition(a);
        return py::make_tuple(p.rotation, p.stretch);
      },
      py::arg("a"), "A = R·S (paper section 4): returns (R, S) for a 3 by 3 matrix.");
  m.def("rotation_log", &rotation_log, py::arg("rotation"), "Axis-angle vector of a rotation.");
  m.def("rotation_exp", &rotation_exp, py::arg("omega"), "Rotation of an axis-angle vector.");

  m.def(
      "deformation_gradients",
      [](const RefD& rest, const RefD& deformed, const RefI& triangles) {
        py::gil_scoped_release release;
        return deformation_gradients(rest, deformed, triangles);
      },
      py::arg("rest"), py::arg("deformed"), py::arg("triangles"),
      "Per-triangle deformation gradients (Sumner & Popović, fourth-vertex construction): #F by "
      "9.");
  m.def(
      "deformation_features",
      [](const RefD& gradients) {
        DeformationFeatures f;
        {
          py::gil_scoped_release release;
          f = deformation_features(gradients);
        }
        return py::make_tuple(f.log_rotation, f.stretch);
      },
      py::arg("gradients"),
      "Split #F by 9 gradients into (log R: #F by 3 axis-angle, S: #F by 6 symmetric entries).");
  m.def("compose_deformation_gradients", &compose_deformation_gradients, py::arg("log_rotation"),
        py::arg("stretch"), "A = exp(log R)·S per triangle: #F by 9.");

  py::class_<GaussianMixture>(m, "GaussianMixture", "Gaussian mixture with full covariances.")
      .def_readonly("weights", &GaussianMixture::weights)
      .def_readonly("means", &GaussianMixture::means)
      .def_readonly("covariances", &GaussianMixture::covariances,
                    "#K by D·D, row k = Σ_k row-major.")
      .def("posterior", &GaussianMixture::posterior, py::arg("samples"),
           "p(k | x): #N by #K, rows sum to 1.")
      .def("mean_log_likelihood", &GaussianMixture::mean_log_likelihood, py::arg("samples"),
           "Mean log-likelihood of #N by D samples.");
  m.def(
      "fit_gaussian_mixture",
      [](const RefD& samples, int k, int max_iterations, double tolerance, double regularization,
         std::uint64_t seed) {
        GaussianMixtureOptions o;
        o.num_components = k;
        o.max_iterations = max_iterations;
        o.tolerance = tolerance;
        o.regularization = regularization;
        o.seed = seed;
        GaussianMixtureFit f;
        {
          py::gil_scoped_release release;
          f = fit_gaussian_mixture(samples, o);
        }
        return py::make_tuple(f.mixture, f.log_likelihood, f.iterations, f.converged);
      },
      py::arg("samples"), py::arg("num_components") = 10, py::arg("max_iterations") = 300,
      py::arg("tolerance") = 1e-8, py::arg("regularization") = 1e-6, py::arg("seed") = 1,
      "EM fit of a GMM: returns (mixture, penalised log-likelihood history, iterations, "
      "converged).");
  m.def("skin_tone_likelihood", &skin_tone_likelihood, py::arg("mixture"), py::arg("tones"),
        "ψ_Texture (paper section 4): #N by #K, row i = p(base k | tone of texture i).");

  py::class_<DeformationPca>(m, "DeformationPca", "α_DG of one group: log R and S PCAs.")
      .def_readonly("group", &DeformationPca::group)
      .def_readonly("subjects", &DeformationPca::subjects)
      .def_readonly("log_rotation", &DeformationPca::log_rotation)
      .def_readonly("stretch", &DeformationPca::stretch)
      .def_readonly("loaded", &DeformationPca::loaded,
                    "False when the load left the components out (ModelSections)");
  py::class_<LandmarkRegion>(m, "LandmarkRegion", "A texture region's landmarks and their PCA.")
      .def_readonly("name", &LandmarkRegion::name)
      .def_readonly("landmarks", &LandmarkRegion::landmarks)
      .def_readonly("pca", &LandmarkRegion::pca);
  py::class_<EigenSurfaces>(m, "EigenSurfaces", "Mean + scaled eigenvectors of α_DG (section 6.1).")
      .def_readonly("log_rotation", &EigenSurfaces::log_rotation)
      .def_readonly("stretch", &EigenSurfaces::stretch)
      .def_property_readonly("count", &EigenSurfaces::count);
  m.def("eigen_surfaces", &eigen_surfaces, py::arg("pca"), py::arg("max_count") = -1,
        py::arg("scale") = 1.0,
        "Eigen-surfaces of a group: row 0 the mean, row i the mean + scale·√λ_i·eigenvector i.");

  py::class_<StatisticalModel>(m, "StatisticalModel", "The statistical face prior (section 4).")
      .def_readonly("mean_vertices", &StatisticalModel::mean_vertices)
      .def_readonly("triangles", &StatisticalModel::triangles)
      .def_readonly("uv", &StatisticalModel::uv)
      .def_readonly("landmark_vertices", &StatisticalModel::landmark_vertices)
      .def_readonly("landmark_names", &StatisticalModel::landmark_names)
      .def_readonly("subject_landmarks", &StatisticalModel::subject_landmarks)
      .def_readonly("subject_gender", &StatisticalModel::subject_gender)
      .def_readonly("subject_ethnicity", &StatisticalModel::subject_ethnicity)
      .def_readonly("subject_age", &StatisticalModel::subject_age)
      .def_readonly("subject_tones", &StatisticalModel::subject_tones)
      .def_readonly("landmark_pca", &StatisticalModel::landmark_pca)
      .def_readonly("regions", &StatisticalModel::regions)
      .def_readonly("vertex_pca", &StatisticalModel::vertex_pca)
      .def_readonly("deformation", &StatisticalModel::deformation)
      .def_readonly("skin_tones", &StatisticalModel::skin_tones)
      .def_readonly("skin_tone_likelihood", &StatisticalModel::skin_tone_likelihood)
      .def_readwrite("metadata_json", &StatisticalModel::metadata_json)
      .def_readwrite("detector", &StatisticalModel::detector,
                     "The sketch landmark detector (ActiveShapeModel; empty() if not trained).")
      .def_property_readonly(
          "has_detector", [](const StatisticalModel& s) { return !s.detector.empty(); },
          "True when the model file carries a trained landmark detector.")
      .def_property_readonly("num_vertices", &StatisticalModel::num_vertices)
      .def_property_readonly("num_triangles", &StatisticalModel::num_triangles)
      .def_property_readonly("num_subjects", &StatisticalModel::num_subjects)
      .def("deformation_group", &StatisticalModel::deformation_group, py::arg("group"),
           py::return_value_policy::reference_internal, "α_DG of a group ('all', 'female_asian').")
      .def(
          "save",
          [](const StatisticalModel& self, const std::string& path) {
            py::gil_scoped_release release;
            save_statistical_model(self, path);
          },
          py::arg("path"), "Write the versioned model file (atomic).");
  m.attr("MODEL_FORMAT_VERSION") = StatisticalModel::kFormatVersion;
  m.def(
      "load_statistical_model",
      [](const std::string& path, std::optional<std::vector<std::string>> groups, bool vertex_pca,
         bool detector) {
        ModelSections sections;
        sections.all_groups = !groups.has_value();
        if (groups) sections.groups = *groups;
        sections.vertex_pca = vertex_pca;
        sections.detector = detector;
        py::gil_scoped_release release;
        return load_statistical_model(path, sections);
      },
      py::arg("path"), py::arg("groups") = py::none(), py::arg("vertex_pca") = true,
      py::arg("detector") = true,
      "Read a model file; raises Error for a missing, truncated, corrupted or other-version file. "
      "groups: the deformation groups whose components to decode (None: all; the others keep "
      "their means and variances, loaded=False); vertex_pca / detector: decode those too. The "
      "file is read through once either way (its checksum covers every byte).");

  m.def(
      "build_statistical_model",
      [](const RefD& vertices, const RefI& triangles, const RefD& uv,
         const std::vector<int>& landmark_vertices, const std::vector<std::string>& landmark_names,
         const std::vector<std::pair<std::string, std::vector<int>>>& regions,
         const std::vector<int>& gender, const std::vector<int>& ethnicity,
         const Eigen::VectorXd& age, const RefD& tones, double landmark_variance,
         double deformation_variance, double vertex_variance, int skin_tone_components,
         std::uint64_t seed, const std::string& metadata_json) {
        TrainingSet t;
        t.vertices = vertices;
        t.triangles = triangles;
        t.uv = uv;
        t.landmark_vertices = landmark_vertices;
        t.landmark_names = landmark_names;
        t.regions = regions;
        t.gender = gender;
        t.ethnicity = ethnicity;
        t.age = age;
        t.tones = tones;
        BuildOptions o;
        o.landmark_variance = landmark_variance;
        o.region_variance = landmark_variance;
        o.deformation_variance = deformation_variance;
        o.vertex_variance = vertex_variance;
        o.skin_tone.num_components = skin_tone_components;
        o.skin_tone.seed = seed;
        StatisticalModel model;
        {
          py::gil_scoped_release release;
          model = build_statistical_model(t, o);
        }
        model.metadata_json = metadata_json;
        return model;
      },
      py::arg("vertices"), py::arg("triangles"), py::arg("uv"), py::arg("landmark_vertices"),
      py::arg("landmark_names"), py::arg("regions"), py::arg("gender"), py::arg("ethnicity"),
      py::arg("age"), py::arg("tones"), py::arg("landmark_variance") = 0.95,
      py::arg("deformation_variance") = 0.95, py::arg("vertex_variance") = 0.98,
      py::arg("skin_tone_components") = 10, py::arg("seed") = 1, py::arg("metadata_json") = "{}",
      "Build the statistical model from the training set: vertices #N by 3·#V (mm), triangles "
      "#F by 3, uv #V by 2, the 83 landmark vertices and names, texture regions [(name, "
      "[landmark ids])], labels (gender 0/1, ethnicity 0/1/2, age), forehead tones #N by 3.");
}

}  // namespace facesketch::python
