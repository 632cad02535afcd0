// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <vector>

#include "facesketch/io/image.h"
#include "facesketch/landmarks/active_shape_model.h"
#include "facesketch/types.h"

namespace facesketch {

/// Smallest and largest sketch side the detector accepts (pixels); outside it detect() refuses.
constexpr int kMinDetectImageSide = 64;
constexpr int kMaxDetectImageSide = 8192;

struct LandmarkDetectorOptions {
  int max_iterations_per_level = 12;
  double converged_fraction = 0.9;  ///< a level ends when this share of points moves ≤ n_s/2
  /// confidence below this sets LandmarkDetection::low_confidence
  double low_confidence_threshold = 0.75;
  /// Start the search without initial points from several placements of the mean shape (see
  /// LandmarkDetector) and keep the one with the lowest profile cost at the coarsest level.
  bool multi_start = true;
  /// Weight each point of the finest level's shape fits by its profile cost and ink support
  /// (fit_weight).
  bool weighted_fit = true;
};

/// Weight of one searched point in the shape fit (issue 15): 1 / (1 + c) for a profile cost c
/// (the Mahalanobis cost over the training 90th percentile of that landmark and level; c ≥ 0),
/// times kNoInkWeight when the landmark is an "inked" one (ink near it in ≥ 90 % of the training
/// sketches) but the chosen candidate has no ink within reach (`ink` 0; 1 ink there, −1 a
/// landmark that need not be inked). In (0, 1]; a point that matches its profile model and sits
/// on ink counts most, a badly matching one on bare paper least.
double fit_weight(double cost_ratio, int ink);
constexpr double kNoInkWeight = 0.2;

/// The 83 landmarks found in a sketch.
struct LandmarkDetection {
  MatrixXdR points;         ///< #L by 2, pixels (landmark-file convention)
  double confidence = 0.0;  ///< 0..1, see LandmarkDetector
  bool low_confidence = true;
  Eigen::VectorXd point_cost;          ///< #L: final profile cost / the training 90th percentile
                                       ///< (diagnostic: > 1 means an unusual local appearance)
  Eigen::VectorXd ink_support;         ///< #L: 1 ink at an inked landmark, 0 none, −1 not inked
  Eigen::VectorXd shape_coefficients;  ///< b, in units of √λ
  std::vector<int> iterations;         ///< per level, coarse to fine
  double ink_fraction = 0.0;
  Eigen::Vector4d ink_box{0, 0, 0, 0};  ///< x0 y0 x1 y1, pixels
};

/// Multi-resolution Active Shape Model search (Cootes et al. 1995) for the sketch landmarks.
///
/// The picture becomes ink density, is resampled into the canonical frame (the trimmed ink box
/// mapped to the model's canonical face size; or, with initial points, the frame in which those
/// points have the training shapes' mean size) and a Gaussian pyramid. The search starts from the
/// mean shape in the mean training pose relative to the ink box (or from the initial points,
/// fitted by the shape model), and at every level from coarse to fine repeats: each landmark
/// moves to the candidate along its contour normal (−n_s..n_s level pixels) whose normalised
/// gradient profile has the lowest Mahalanobis cost; the shape model is then fitted to the moved
/// points (similarity + b, |b_i| ≤ 3√λ_i), until 90 % of the points move at most n_s/2.
///
/// Without initial points (and with LandmarkDetectorOptions::multi_start) the coarsest level is
/// searched from 7 placements of the mean shape in the frame: as placed, scaled by 0.85 and
/// 1.15 about its centre, shifted by ±10 % of its height (the ink box's top is off when hair or
/// a tall forehead is drawn) and by ±8 % of its width; the one whose final cost — the mean of
/// 1 − fit_weight over the points (profile cost and ink support) — is lowest continues to the
/// finer levels. With LandmarkDetectorOptions::weighted_fit every shape fit of the finest level
/// weights its points by fit_weight (the similarity and b of fit_shape with weights); the
/// coarser levels stay unweighted, so a start far off keeps the whole shape together.
///
/// Without initial points, a result below the confidence threshold is retried from boxes of the
/// training sketches' aspect inside the ink box (top- or bottom-aligned when the ink is taller
/// than a face, e.g. a drawn neck; centred when wider; shrunk to 85 % and 70 %), and the most
/// confident result is kept; a retried result counts as confident only 0.15 above the threshold.
///
/// Confidence is the share of the "inked" landmarks (those with ink within ±4 level-0 pixels
/// along the normal in ≥ 90 % of the training sketches) that have ink there at the result,
/// times a shape-plausibility factor: 1 when the Mahalanobis distance D² = Σ b_i²/λ_i of the
/// last unclamped shape fit is within 2(K + 4√(2K)) (twice the χ²(K) mean + 4 sd: the searched
/// points' own noise inflates D²), that bound / D² beyond. Prefactors once (the model's inverse
/// covariances); detect() is const and thread-safe.
class LandmarkDetector {
 public:
  /// Throws std::invalid_argument if the model is empty (no detector was trained) or invalid
  /// (validate_active_shape_model: neighbour indices, shapes, finiteness).
  explicit LandmarkDetector(const ActiveShapeModel& model);

  /// Detect in an image (1–4 channels, dark lines on light paper). Throws std::invalid_argument
  /// for an image outside kMinDetectImageSide..kMaxDetectImageSide, a blank image (no ink) or one
  /// that is mostly ink (not a line drawing).
  LandmarkDetection detect(const Image& sketch, const LandmarkDetectorOptions& options = {}) const;

  /// Detect starting from initial points (#L by 2 pixels; `observed[i]` false marks a point to
  /// ignore, e.g. an unplaced empty). At least 3 observed points are required, finite, within
  /// one image size of the picture and not all at one place (else std::invalid_argument).
  LandmarkDetection detect(const Image& sketch, const Eigen::Ref<const MatrixXdR>& initial_points,
                           const std::vector<bool>& observed,
                           const LandmarkDetectorOptions& options = {}) const;

  /// Fit the shape model alone to #L by 2 points (weighted by `weights`, empty = all 1): the
  /// closest plausible shape, |b_i| ≤ 3√λ_i. Same frame as the points. Like detect(), throws
  /// facesketch::Error if the fit fails numerically.
  MatrixXdR fit_shape(const Eigen::Ref<const MatrixXdR>& points,
                      const Eigen::VectorXd& weights = Eigen::VectorXd()) const;

  const ActiveShapeModel& model() const { return model_; }

 private:
  LandmarkDetection search(const Image& sketch, const MatrixXdR* initial,
                           const std::vector<bool>* observed,
                           const LandmarkDetectorOptions& options) const;
  ActiveShapeModel model_;
};

}  // namespace facesketch
