// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/landmarks/landmark_detector.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "asm_common.h"
#include "facesketch/error.h"
#include "facesketch/landmarks/procrustes_2d.h"

namespace facesketch {

namespace {

constexpr double kMaxInkFraction = 0.4;
constexpr long kMinInkPixels = 10;
constexpr double kRetryMargin = 0.15;

/// The shape-model fit of paper-free ASM: similarity + clamped b.
struct ShapeFit {
  MatrixXdR points;           ///< #L by 2, in the target's frame
  Eigen::VectorXd b;          ///< clamped coefficients
  double mahalanobis2 = 0.0;  ///< Σ (b_i / √λ_i)² before clamping
};

ShapeFit fit_model_unchecked(const ActiveShapeModel& m, const MatrixXdR& target,
                             const Eigen::VectorXd& w) {
  const int l = m.num_landmarks();
  const int k = m.shape.num_components();
  const Eigen::VectorXd sd = m.shape.variances.cwiseMax(1e-18).cwiseSqrt();
  Eigen::VectorXd wc(2 * l);
  for (int i = 0; i < l; ++i) wc[2 * i] = wc[2 * i + 1] = w[i];
  // normal matrix Φ W Φᵀ + ε Λ⁻¹: a weak prior (a point noise of ~0.1 % of the shape size) that
  // only matters when points are missing (with all points weighted alike Φ Φᵀ = I)
  const bool missing = (w.array() <= 0).any();
  const double eps = missing ? 1e-6 * w.sum() / l : 0.0;
  Eigen::MatrixXd a = m.shape.components * wc.asDiagonal() * m.shape.components.transpose();
  a.diagonal() += eps * m.shape.variances.cwiseMax(1e-18).cwiseInverse();
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(a);
  ShapeFit fit;
  fit.b = Eigen::VectorXd::Zero(k);
  Similarity2d pose;
  for (int it = 0; it < 20; ++it) {
    const Eigen::VectorXd xv = m.shape.mean + m.shape.components.transpose() * fit.b;
    const MatrixXdR x = Eigen::Map<const MatrixXdR>(xv.data(), l, 2);
    pose = fit_similarity_2d(x, target, w);
    const MatrixXdR y = pose.inverse().apply(target);
    const Eigen::VectorXd yv = Eigen::Map<const Eigen::VectorXd>(y.data(), 2 * l) - m.shape.mean;
    Eigen::VectorXd b = ldlt.solve(m.shape.components * wc.cwiseProduct(yv));
    fit.mahalanobis2 = (b.array() / sd.array()).square().sum();
    b = b.cwiseMax(-3.0 * sd).cwiseMin(3.0 * sd);
    const double change = (b - fit.b).norm();
    fit.b = b;
    if (change < 1e-7) break;
  }
  const Eigen::VectorXd xv = m.shape.mean + m.shape.components.transpose() * fit.b;
  const MatrixXdR x = Eigen::Map<const MatrixXdR>(xv.data(), l, 2);
  pose = fit_similarity_2d(x, target, w);
  fit.points = pose.apply(x);
  fit.b = fit.b.cwiseQuotient(sd);
  return fit;
}

/// The shape fit; a similarity fit that fails on the way (model points collapsed, values
/// overflowed) is a numerical failure of the fit, facesketch::Error, not bad input.
ShapeFit fit_model(const ActiveShapeModel& m, const MatrixXdR& target, const Eigen::VectorXd& w) {
  try {
    return fit_model_unchecked(m, target, w);
  } catch (const std::invalid_argument& e) {
    throw Error(std::string("LandmarkDetector: the shape fit failed (") + e.what() + ")");
  }
}

double profile_cost(const ActiveShapeModel& m, int level, int i, const double* g) {
  const int p = m.profile_length();
  const auto mu = m.profile_mean[level].row(i);
  const auto inv = m.profile_inverse[level].block(i * p, 0, p, p);
  double d[64];
  for (int j = 0; j < p; ++j) d[j] = g[j] - mu[j];
  double c = 0;
  for (int r = 0; r < p; ++r) {
    double acc = 0;
    for (int j = 0; j < p; ++j) acc += inv(r, j) * d[j];
    c += d[r] * acc;
  }
  return c;
}

/// The ink box, then (for a doubtful first result) boxes of the training aspect inside it:
/// top- and bottom-aligned when the ink is taller than a face (a neck, hair), centred when it
/// is wider, and the box shrunk to 85 % and 70 % about its centre (other ink around the face).
std::vector<InkStatistics> candidate_boxes(const InkStatistics& ink, double aspect) {
  std::vector<InkStatistics> out{ink};
  const Eigen::Vector2d size = ink.box_max - ink.box_min;
  auto with = [&](Eigen::Vector2d lo, Eigen::Vector2d hi) {
    InkStatistics b = ink;
    b.box_min = lo;
    b.box_max = hi;
    out.push_back(b);
  };
  if (size.y() > 1.1 * aspect * size.x()) {
    const double h = aspect * size.x();
    with(ink.box_min, {ink.box_max.x(), ink.box_min.y() + h});
    with({ink.box_min.x(), ink.box_max.y() - h}, ink.box_max);
  } else if (size.x() > 1.1 * size.y() / aspect) {
    const double w = size.y() / aspect, cx = 0.5 * (ink.box_min.x() + ink.box_max.x());
    with({cx - 0.5 * w, ink.box_min.y()}, {cx + 0.5 * w, ink.box_max.y()});
  }
  const Eigen::Vector2d c = 0.5 * (ink.box_min + ink.box_max);
  for (double f : {0.85, 0.7}) with(c - 0.5 * f * size, c + 0.5 * f * size);
  return out;
}

/// The iterations of one level from q (level-0 canonical pixels): every point moves to its best
/// candidate, then the shape model is fitted (at level 0 weighted by fit_weight with
/// opt.weighted_fit).
/// `cost` is the mean of 1 − fit_weight over the points' last moves (profile cost and ink
/// support together: 0 when every point matches its profile model on ink).
struct LevelSearch {
  MatrixXdR q;
  double mahalanobis2 = 0.0;
  Eigen::VectorXd b;
  double cost = 0.0;
  int iterations = 0;
};

LevelSearch search_level(const ActiveShapeModel& m, const InkImage& level, float peak, int lv,
                         MatrixXdR q, int max_iterations, const LandmarkDetectorOptions& opt) {
  const ActiveShapeModelOptions& o = m.options;
  const int l = m.num_landmarks();
  const int k = o.profile_half_length, p = m.profile_length(), ns = o.search_half_length;
  const int span = k + ns;
  const double f = 1.0 / (1 << lv);
  // ink reach in level pixels (kInkReach level-0 pixels, at least one level pixel)
  const double reach = std::max(1.0, ActiveShapeModel::kInkReach * f);
  std::vector<double> grad(2 * span + 1), prof(p);
  Eigen::VectorXd w = Eigen::VectorXd::Ones(l);
  LevelSearch s;
  int it = 0;
  for (; it < max_iterations; ++it) {
    const MatrixXdR normals = detail::contour_normals(q, m.neighbours);
    MatrixXdR target = q;
    int close = 0;
    double cost_sum = 0.0;
    for (int i = 0; i < l; ++i) {
      const Eigen::Vector2d n = normals.row(i).transpose();
      detail::sample_gradients(level, q.row(i).transpose() * f, n, span, grad.data());
      double best = std::numeric_limits<double>::infinity();
      int best_j = 0;
      for (int j = -ns; j <= ns; ++j) {
        std::copy(grad.begin() + (j + ns), grad.begin() + (j + ns) + p, prof.begin());
        detail::normalise_profile(prof.data(), p);
        const double c = profile_cost(m, lv, i, prof.data()) + 1e-9 * std::abs(j);
        if (c < best) {
          best = c;
          best_j = j;
        }
      }
      target.row(i) += (best_j / f) * n.transpose();
      if (2 * std::abs(best_j) <= ns) ++close;
      const double ratio = std::max(0.0, best / m.profile_cost_p90[lv][i]);
      int ink = -1;
      if (m.ink_hit_rate[i] >= 0.9)
        ink = detail::ink_near(level, peak, target.row(i).transpose() * f, n, reach) ? 1 : 0;
      const double wi = fit_weight(ratio, ink);
      cost_sum += 1.0 - wi;
      if (opt.weighted_fit && lv == 0) w[i] = wi;
    }
    const ShapeFit fit = fit_model(m, target, w);
    q = fit.points;
    s.mahalanobis2 = fit.mahalanobis2;
    s.b = fit.b;
    s.cost = cost_sum / l;
    if (close >= opt.converged_fraction * l) {
      ++it;
      break;
    }
  }
  s.q = std::move(q);
  s.iterations = it;
  return s;
}

/// Another start replaces the first (the mean shape where the ink box puts it) only when its
/// cost is lower by this much (a share of all points' weight).
constexpr double kStartMargin = 0.03;

/// Placements of the mean shape `q0` (#L by 2) for a multi-start: as given, scaled by 0.85 and
/// 1.15 about its centre, shifted by ±10 % of its height and by ±8 % of its width.
std::vector<MatrixXdR> start_shapes(const MatrixXdR& q0) {
  const Eigen::RowVector2d c = q0.colwise().mean();
  const Eigen::RowVector2d ext = q0.colwise().maxCoeff() - q0.colwise().minCoeff();
  std::vector<MatrixXdR> out{q0};
  for (double s : {0.85, 1.15}) out.push_back(((q0.rowwise() - c) * s).rowwise() + c);
  for (double dy : {-0.1, 0.1}) out.push_back(q0.rowwise() + Eigen::RowVector2d(0, dy * ext.y()));
  for (double dx : {-0.08, 0.08}) out.push_back(q0.rowwise() + Eigen::RowVector2d(dx * ext.x(), 0));
  return out;
}

LandmarkDetection run_search(const ActiveShapeModel& m, const Image& sketch,
                             const InkLevels& levels, const detail::CanonicalFrame& frame,
                             const std::vector<MatrixXdR>& starts, int start,
                             const LandmarkDetectorOptions& opt) {
  const ActiveShapeModelOptions& o = m.options;
  const int l = m.num_landmarks();
  const int size = m.canonical_image_size();
  const std::vector<InkImage> pyramid = detail::canonical_pyramid(sketch, levels, frame, o, size);
  std::vector<float> peaks;
  for (const InkImage& lv : pyramid) peaks.push_back(detail::peak_ink(lv));

  LandmarkDetection r;
  const int k = o.profile_half_length, p = m.profile_length();
  std::vector<double> prof(p);
  // the coarsest level from every start; the lowest final profile cost continues
  LevelSearch best;
  for (size_t s = 0; s < starts.size(); ++s) {
    LevelSearch ls = search_level(m, pyramid[start], peaks[start], start, starts[s],
                                  opt.max_iterations_per_level, opt);
    if (s == 0 || ls.cost < best.cost - kStartMargin) best = std::move(ls);
  }
  MatrixXdR q = best.q;
  double mahalanobis2 = best.mahalanobis2;
  r.shape_coefficients = best.b;
  r.iterations.push_back(best.iterations);
  for (int lv = start - 1; lv >= 0; --lv) {
    LevelSearch ls =
        search_level(m, pyramid[lv], peaks[lv], lv, q, opt.max_iterations_per_level, opt);
    q = std::move(ls.q);
    mahalanobis2 = ls.mahalanobis2;
    r.shape_coefficients = ls.b;
    r.iterations.push_back(ls.iterations);
  }

  // confidence: ink at the final "inked" landmarks, and shape plausibility
  const MatrixXdR normals = detail::contour_normals(q, m.neighbours);
  const float peak = peaks[0];
  r.point_cost.resize(l);
  r.ink_support = Eigen::VectorXd::Constant(l, -1.0);
  int inked = 0, supported = 0;
  for (int i = 0; i < l; ++i) {
    const Eigen::Vector2d qi = q.row(i).transpose(), ni = normals.row(i).transpose();
    detail::sample_gradients(pyramid[0], qi, ni, k, prof.data());
    detail::normalise_profile(prof.data(), p);
    r.point_cost[i] = profile_cost(m, 0, i, prof.data()) / m.profile_cost_p90[0][i];
    if (m.ink_hit_rate[i] >= 0.9) {
      ++inked;
      const bool near = detail::ink_near(pyramid[0], peak, qi, ni, ActiveShapeModel::kInkReach);
      r.ink_support[i] = near ? 1.0 : 0.0;
      if (near) ++supported;
    }
  }
  const double support = inked ? static_cast<double>(supported) / inked : 0.0;
  // a shape from the model's Gaussian has D² ~ χ²(K): mean K, sd √(2K); the searched points
  // carry their own noise into every (also the smallest) component, so allow twice K + 4 sd
  const double kdim = m.shape.num_components();
  const double d2_max = 2.0 * (kdim + 4.0 * std::sqrt(2.0 * kdim));
  const double plausibility = mahalanobis2 <= d2_max ? 1.0 : d2_max / mahalanobis2;
  r.confidence = support * plausibility;
  r.low_confidence = r.confidence < opt.low_confidence_threshold;
  r.points = frame.to_image(q);
  return r;
}

void set_ink(LandmarkDetection& r, const InkStatistics& stats) {
  r.ink_fraction = stats.ink_fraction;
  r.ink_box << stats.box_min.x(), stats.box_min.y(), stats.box_max.x(), stats.box_max.y();
}

}  // namespace

double fit_weight(double cost_ratio, int ink) {
  const double c = cost_ratio > 0 ? cost_ratio : 0.0;  // NaN and negatives count as 0
  return (1.0 / (1.0 + (std::isfinite(c) ? c : 1e300))) * (ink == 0 ? kNoInkWeight : 1.0);
}

LandmarkDetector::LandmarkDetector(const ActiveShapeModel& model) : model_(model) {
  if (model_.empty() || model_.shape.num_components() == 0 ||
      static_cast<int>(model_.profile_mean.size()) != model_.options.levels)
    throw std::invalid_argument(
        "LandmarkDetector: the model has no trained detector (build the model with sketches)");
  if (model_.profile_length() > 64)
    throw std::invalid_argument("LandmarkDetector: profiles longer than 64 samples");
  try {  // neighbour indices, array shapes, finiteness: the search indexes with all of them
    validate_active_shape_model(model_, "detector");
  } catch (const Error& e) {
    throw std::invalid_argument(std::string("LandmarkDetector: ") + e.what());
  }
}

LandmarkDetection LandmarkDetector::detect(const Image& sketch,
                                           const LandmarkDetectorOptions& options) const {
  return search(sketch, nullptr, nullptr, options);
}

LandmarkDetection LandmarkDetector::detect(const Image& sketch,
                                           const Eigen::Ref<const MatrixXdR>& initial_points,
                                           const std::vector<bool>& observed,
                                           const LandmarkDetectorOptions& options) const {
  const int l = model_.num_landmarks();
  if (initial_points.rows() != l || initial_points.cols() != 2 ||
      static_cast<int>(observed.size()) != l)
    throw std::invalid_argument(
        "LandmarkDetector::detect: expected " + std::to_string(l) + " by 2 initial points and " +
        std::to_string(l) + " observed flags, got " + std::to_string(initial_points.rows()) +
        " by " + std::to_string(initial_points.cols()) + " and " + std::to_string(observed.size()));
  int count = 0;
  for (int i = 0; i < l; ++i)
    if (observed[i]) {
      if (!initial_points.row(i).allFinite())
        throw std::invalid_argument("LandmarkDetector::detect: initial point " + std::to_string(i) +
                                    " is not finite");
      // within one image size of the picture (farther, the frame would not see the sketch)
      const double x = initial_points(i, 0), y = initial_points(i, 1);
      if (!(x >= -sketch.width && x <= 2.0 * sketch.width && y >= -sketch.height &&
            y <= 2.0 * sketch.height))
        throw std::invalid_argument("LandmarkDetector::detect: initial point " + std::to_string(i) +
                                    " (" + std::to_string(x) + ", " + std::to_string(y) +
                                    ") is far outside the " + std::to_string(sketch.width) + "x" +
                                    std::to_string(sketch.height) + " image");
      ++count;
    }
  if (count < 3)
    throw std::invalid_argument("LandmarkDetector::detect: need at least 3 initial points, got " +
                                std::to_string(count));
  const MatrixXdR init = initial_points;
  return search(sketch, &init, &observed, options);
}

MatrixXdR LandmarkDetector::fit_shape(const Eigen::Ref<const MatrixXdR>& points,
                                      const Eigen::VectorXd& weights) const {
  const int l = model_.num_landmarks();
  if (points.rows() != l || points.cols() != 2 || !points.allFinite())
    throw std::invalid_argument("LandmarkDetector::fit_shape: expected " + std::to_string(l) +
                                " by 2 finite points");
  const Eigen::VectorXd w = weights.size() ? weights : Eigen::VectorXd::Ones(l);
  if (w.size() != l || (w.array() < 0).any())
    throw std::invalid_argument("LandmarkDetector::fit_shape: bad weights");
  return fit_model(model_, points, w).points;
}

LandmarkDetection LandmarkDetector::search(const Image& sketch, const MatrixXdR* initial,
                                           const std::vector<bool>* observed,
                                           const LandmarkDetectorOptions& opt) const {
  const ActiveShapeModel& m = model_;
  const ActiveShapeModelOptions& o = m.options;
  if (sketch.width < kMinDetectImageSide || sketch.height < kMinDetectImageSide ||
      sketch.width > kMaxDetectImageSide || sketch.height > kMaxDetectImageSide)
    throw std::invalid_argument("the sketch is " + std::to_string(sketch.width) + "x" +
                                std::to_string(sketch.height) + " pixels; the detector accepts " +
                                std::to_string(kMinDetectImageSide) + " to " +
                                std::to_string(kMaxDetectImageSide) + " pixels per side");
  if (opt.max_iterations_per_level < 1 || !(opt.converged_fraction > 0) ||
      !(opt.converged_fraction <= 1))
    throw std::invalid_argument("LandmarkDetectorOptions: a value is out of range");
  const InkLevels levels = detail::sketch_levels(sketch);
  const InkStatistics stats = ink_statistics(sketch, levels);
  if (stats.ink_pixels < kMinInkPixels)
    throw std::invalid_argument("the sketch is blank: " + std::to_string(stats.ink_pixels) +
                                " ink pixels (dark lines on light paper are expected)");
  if (stats.ink_fraction > kMaxInkFraction)
    throw std::invalid_argument(
        "the picture is " + std::to_string(static_cast<int>(std::round(100 * stats.ink_fraction))) +
        "% ink: not a line drawing (dark lines on light paper are expected)");

  const int l = m.num_landmarks();
  const int size = m.canonical_image_size();
  const MatrixXdR mean = Eigen::Map<const MatrixXdR>(m.shape.mean.data(), l, 2);
  Similarity2d mean_pose;
  mean_pose.a = m.pose_scale * std::cos(m.pose_rotation);
  mean_pose.b = m.pose_scale * std::sin(m.pose_rotation);
  mean_pose.t = m.pose_translation;

  if (initial) {
    Eigen::VectorXd w0 = Eigen::VectorXd::Ones(l);
    for (int i = 0; i < l; ++i) w0[i] = (*observed)[i] ? 1.0 : 0.0;
    const Similarity2d s = fit_similarity_2d(mean, *initial, w0);
    // the frame in which the initial points have the mean training size and position
    detail::CanonicalFrame frame;
    frame.scale = m.pose_scale / s.scale();
    frame.half = 0.5 * size;
    frame.centre = s.t - (m.pose_translation.array() - frame.half).matrix() / frame.scale;
    if (!(frame.scale > 0) || !std::isfinite(frame.scale) || !frame.centre.allFinite())
      throw std::invalid_argument("LandmarkDetector::detect: the observed initial points coincide");
    MatrixXdR init = frame.to_canonical(*initial);
    for (int i = 0; i < l; ++i)
      if (!(*observed)[i]) init.row(i).setZero();
    LandmarkDetection r = run_search(m, sketch, levels, frame, {fit_model(m, init, w0).points},
                                     std::min(1, o.levels - 1), opt);
    set_ink(r, stats);
    return r;
  }
  // From the ink box; when that result is doubtful, from boxes of the training sketches' shape
  // inside it (a drawn neck or hair makes the ink box taller or wider than the face).
  // An alternative box is a second guess, so its result must clear a higher bar (the threshold
  // + kRetryMargin) to count as confident: more guesses, more chances to fit stray ink.
  LandmarkDetection best;
  const std::vector<InkStatistics> boxes = candidate_boxes(stats, m.box_aspect);
  for (size_t c = 0; c < boxes.size(); ++c) {
    const detail::CanonicalFrame frame = detail::frame_from_ink_box(boxes[c], o, size);
    const MatrixXdR q0 = mean_pose.apply(mean);
    LandmarkDetection r =
        run_search(m, sketch, levels, frame, opt.multi_start ? start_shapes(q0) : std::vector{q0},
                   o.levels - 1, opt);
    if (c > 0) r.low_confidence = r.confidence < opt.low_confidence_threshold + kRetryMargin;
    if (best.points.size() == 0 || r.confidence > best.confidence + 1e-9) best = std::move(r);
    if (!best.low_confidence) break;
  }
  set_ink(best, stats);
  return best;
}

}  // namespace facesketch
