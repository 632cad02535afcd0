// SPDX-License-Identifier: GPL-3.0-or-later
// The sketch Active Shape Model: Procrustes, the shape constraint, detection on synthetic line
// drawings (trained and tested on drawings the test makes itself), storage and bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

#include "facesketch/error.h"
#include "facesketch/io/array_archive.h"
#include "facesketch/landmarks/active_shape_model.h"
#include "facesketch/landmarks/ink_image.h"
#include "facesketch/landmarks/landmark_detector.h"
#include "facesketch/landmarks/procrustes_2d.h"
#include "test_support.h"

using namespace facesketch;

namespace {

// A toy "face": two eye loops (8 points each), a mouth loop (12) and an outline chain (15):
// 43 points, with random shape variation and a random similarity, drawn as 2 px pen lines.
constexpr int kPoints = 43;

MatrixXiR toy_neighbours() {
  MatrixXiR nb(kPoints, 2);
  auto loop = [&](int first, int count) {
    for (int i = 0; i < count; ++i) {
      nb(first + i, 0) = first + (i + count - 1) % count;
      nb(first + i, 1) = first + (i + 1) % count;
    }
  };
  loop(0, 8);
  loop(8, 8);
  loop(16, 12);
  for (int i = 0; i < 15; ++i) {
    nb(28 + i, 0) = 28 + std::max(0, i - 1);
    nb(28 + i, 1) = 28 + std::min(14, i + 1);
  }
  return nb;
}

MatrixXdR toy_shape(std::mt19937_64& rng, double image_size) {
  std::normal_distribution<double> g(0.0, 1.0);
  const double eye_w = 40 + 4 * g(rng), eye_h = 14 + 2 * g(rng), eye_dx = 70 + 5 * g(rng);
  const double eye_y = -40 + 4 * g(rng), mouth_w = 60 + 6 * g(rng), mouth_h = 18 + 3 * g(rng);
  const double mouth_y = 80 + 6 * g(rng), face_w = 190 + 10 * g(rng), face_h = 240 + 10 * g(rng);
  MatrixXdR p(kPoints, 2);
  for (int e = 0; e < 2; ++e)
    for (int i = 0; i < 8; ++i) {
      const double a = 2 * M_PI * i / 8;
      p.row(8 * e + i) << (e ? 1 : -1) * eye_dx + eye_w * std::cos(a), eye_y + eye_h * std::sin(a);
    }
  for (int i = 0; i < 12; ++i) {
    const double a = 2 * M_PI * i / 12;
    p.row(16 + i) << mouth_w * std::cos(a), mouth_y + mouth_h * std::sin(a);
  }
  for (int i = 0; i < 15; ++i) {  // lower part of an ellipse, temple to temple
    const double a = M_PI * (1.0 - i / 14.0);
    p.row(28 + i) << face_w * std::cos(a), face_h * std::sin(a) * 0.9 + 20;
  }
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double s = image_size / 640.0 * (1.0 + 0.1 * u(rng)), th = 0.05 * u(rng);
  const Eigen::Vector2d t(image_size / 2 + 0.05 * image_size * u(rng),
                          image_size / 2 + 0.05 * image_size * u(rng));
  Similarity2d sim;
  sim.a = s * std::cos(th);
  sim.b = s * std::sin(th);
  sim.t = t;
  return sim.apply(p);
}

void draw_segment(Image& img, Eigen::Vector2d a, Eigen::Vector2d b, double width) {
  const double r = 0.5 * width + 1.0;
  const int x0 = std::max(0, static_cast<int>(std::floor(std::min(a.x(), b.x()) - r)));
  const int x1 = std::min(img.width - 1, static_cast<int>(std::ceil(std::max(a.x(), b.x()) + r)));
  const int y0 = std::max(0, static_cast<int>(std::floor(std::min(a.y(), b.y()) - r)));
  const int y1 = std::min(img.height - 1, static_cast<int>(std::ceil(std::max(a.y(), b.y()) + r)));
  const Eigen::Vector2d d = b - a;
  const double len2 = std::max(1e-12, d.squaredNorm());
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x) {
      const Eigen::Vector2d c(x + 0.5, y + 0.5);
      const double t = std::clamp((c - a).dot(d) / len2, 0.0, 1.0);
      const double dist = (a + t * d - c).norm();
      const float cover = static_cast<float>(std::clamp(0.5 * width + 0.5 - dist, 0.0, 1.0));
      img.at(x, y, 0) = std::min(img.at(x, y, 0), 1.0f - cover);
    }
}

Image draw_toy(const MatrixXdR& p, int size, double width, int height = 0) {
  Image img(size, height > 0 ? height : size, 1, 1.0f);
  auto stroke = [&](int first, int count, bool closed) {
    for (int i = 0; i + 1 < count + (closed ? 1 : 0); ++i)
      draw_segment(img, p.row(first + i).transpose(), p.row(first + (i + 1) % count).transpose(),
                   width);
  };
  stroke(0, 8, true);
  stroke(8, 8, true);
  stroke(16, 12, true);
  stroke(28, 15, false);
  // the top of the head closes the outline (ink above the eyes, no landmarks on it)
  for (int i = 0; i < 10; ++i) {
    const double a0 = M_PI * i / 10, a1 = M_PI * (i + 1) / 10;
    const Eigen::Vector2d c = 0.5 * (p.row(28) + p.row(42)).transpose();
    const double rx = 0.5 * (p.row(28) - p.row(42)).norm(), ry = 0.8 * rx;
    draw_segment(img, c + Eigen::Vector2d(rx * std::cos(a0), -ry * std::sin(a0)),
                 c + Eigen::Vector2d(rx * std::cos(a1), -ry * std::sin(a1)), width);
  }
  return img;
}

ActiveShapeModel train_toy(int n, std::uint64_t seed, int size = 512) {
  std::mt19937_64 rng(seed);
  ActiveShapeModelOptions o;
  o.canonical_face_size = 160;
  ActiveShapeModelTrainer t(toy_neighbours(), o);
  for (int s = 0; s < n; ++s) {
    const MatrixXdR p = toy_shape(rng, size);
    t.add(draw_toy(p, size, 2.0), p);
  }
  return t.finish();
}

double mean_error(const MatrixXdR& a, const MatrixXdR& b) {
  return (a - b).rowwise().norm().mean();
}

const ActiveShapeModel& toy_model() {
  static const ActiveShapeModel m = train_toy(60, 11);
  return m;
}

}  // namespace

TEST(Procrustes, FitSimilarityRecoversAKnownTransformAndInverts) {
  const MatrixXdR x = test::random_matrix(20, 2, 3, 10.0);
  Similarity2d s;
  s.a = 1.7 * std::cos(0.4);
  s.b = 1.7 * std::sin(0.4);
  s.t = {5.0, -3.0};
  const Similarity2d f = fit_similarity_2d(x, s.apply(x));
  EXPECT_NEAR(f.scale(), 1.7, 1e-12);
  EXPECT_NEAR(f.rotation(), 0.4, 1e-12);
  EXPECT_NEAR((f.t - s.t).norm(), 0.0, 1e-10);
  EXPECT_LT((f.inverse().apply(f.apply(x)) - x).cwiseAbs().maxCoeff(), 1e-10);
  // zero weights ignore points entirely
  MatrixXdR y = s.apply(x);
  y.row(0) << 1e6, 1e6;
  Eigen::VectorXd w = Eigen::VectorXd::Ones(20);
  w[0] = 0.0;
  EXPECT_NEAR(fit_similarity_2d(x, y, w).scale(), 1.7, 1e-10);
  EXPECT_THROW(fit_similarity_2d(x, y.topRows(3)), std::invalid_argument);
  EXPECT_THROW(fit_similarity_2d(x, y, -w), std::invalid_argument);
}

TEST(Procrustes, AlignsSimilarCopiesOntoOneNormalisedMean) {
  const MatrixXdR base = test::random_matrix(15, 2, 5, 3.0);
  MatrixXdR shapes(6, 30);
  for (int k = 0; k < 6; ++k) {
    Similarity2d s;
    s.a = (1 + k) * std::cos(0.3 * k);
    s.b = (1 + k) * std::sin(0.3 * k);
    s.t = {10.0 * k, -4.0 * k};
    const MatrixXdR p = s.apply(base);
    shapes.row(k) = Eigen::Map<const Eigen::RowVectorXd>(p.data(), 30);
  }
  const ProcrustesResult r = generalized_procrustes(shapes);
  EXPECT_NEAR(r.mean.norm(), 1.0, 1e-12);
  EXPECT_LT(r.mean.colwise().mean().norm(), 1e-12);
  for (int k = 0; k < 6; ++k) {
    const MatrixXdR a = Eigen::Map<const MatrixXdR>(r.aligned.row(k).data(), 15, 2);
    EXPECT_LT((a - r.mean).cwiseAbs().maxCoeff(), 1e-9) << "shape " << k;
  }
  EXPECT_THROW(generalized_procrustes(shapes.topRows(1)), std::invalid_argument);
}

TEST(InkImage, LuminanceAlphaAndTrimmedBox) {
  Image rgba(4, 1, 4, 1.0f);
  rgba.at(1, 0, 0) = rgba.at(1, 0, 1) = rgba.at(1, 0, 2) = 0.0f;  // black, opaque
  rgba.at(2, 0, 0) = rgba.at(2, 0, 1) = rgba.at(2, 0, 2) = 0.0f;
  rgba.at(2, 0, 3) = 0.0f;  // black but transparent: paper
  const InkImage ink = ink_image(rgba);
  EXPECT_FLOAT_EQ(ink.at(1, 0), 1.0f);
  EXPECT_FLOAT_EQ(ink.at(2, 0), 0.0f);
  EXPECT_FLOAT_EQ(ink.at(0, 0), 0.0f);
  // a square of ink plus one far speck: the trimmed box ignores the speck
  InkImage sq(200, 200);
  for (int y = 50; y < 150; ++y)
    for (int x = 40; x < 160; ++x) sq.at(x, y) = 1.0f;
  sq.at(199, 199) = 1.0f;
  const InkStatistics s = ink_statistics(sq);
  EXPECT_EQ(s.ink_pixels, 100 * 120 + 1);
  EXPECT_NEAR(s.box_min.x(), 40, 1.0);
  EXPECT_NEAR(s.box_max.x(), 160, 1.0);
  EXPECT_NEAR(s.box_max.y(), 150, 1.0);
  EXPECT_NEAR(sq.sample(100.5, 100.5), 1.0, 1e-12);
  EXPECT_NEAR(sq.sample(40.0, 100.5), 0.5, 1e-12);  // half way across the square's edge
  EXPECT_THROW(ink_image(Image()), std::invalid_argument);
}

TEST(ActiveShapeModel, ShapeModelExplainsTrainingShapesAndClampsImplausibleOnes) {
  const ActiveShapeModel& m = toy_model();
  EXPECT_EQ(m.num_landmarks(), kPoints);
  EXPECT_GE(m.shape.explained_variance(), 0.98);
  EXPECT_EQ(static_cast<int>(m.profile_mean.size()), m.options.levels);
  const LandmarkDetector d(m);
  std::mt19937_64 rng(99);
  const MatrixXdR p = toy_shape(rng, 512);
  // a new shape of the family is reproduced closely by the constrained fit
  EXPECT_LT(mean_error(d.fit_shape(p), p), 1.0);
  // a face with one eye pulled far away is pulled back towards a plausible shape
  MatrixXdR bad = p;
  bad.topRows(8).col(0).array() -= 150.0;
  const MatrixXdR fit = d.fit_shape(bad);
  EXPECT_GT(mean_error(fit.topRows(8), bad.topRows(8)), 20.0);
  // the fit is a fixed point: fitting the fitted shape changes nothing
  EXPECT_LT(mean_error(d.fit_shape(fit), fit), 1e-3);
}

TEST(LandmarkDetector, FindsTheLandmarksOfUnseenDrawingsFromTheInkAlone) {
  const LandmarkDetector d(toy_model());
  std::mt19937_64 rng(2024);
  for (int s = 0; s < 5; ++s) {
    const int size = s % 2 ? 700 : 512;
    const MatrixXdR truth = toy_shape(rng, size);
    const Image img = draw_toy(truth, size, s % 2 ? 3.0 : 2.0);
    const LandmarkDetection r = d.detect(img);
    const double iod =
        (truth.topRows(8).colwise().mean() - truth.middleRows(8, 8).colwise().mean()).norm();
    const MatrixXdR start = d.fit_shape(truth);  // (the best the shape model can do)
    EXPECT_LT(mean_error(r.points, truth) / iod, 0.04) << "drawing " << s;
    EXPECT_GT(r.confidence, 0.6) << "drawing " << s;
    EXPECT_FALSE(r.low_confidence);
    EXPECT_EQ(static_cast<int>(r.iterations.size()), d.model().options.levels);
    (void)start;
  }
}

TEST(LandmarkDetector, StartsFromInitialPointsAndIgnoresUnobservedOnes) {
  const LandmarkDetector d(toy_model());
  std::mt19937_64 rng(7);
  const MatrixXdR truth = toy_shape(rng, 600);
  const Image img = draw_toy(truth, 600, 2.0);
  MatrixXdR init = truth;
  init.rowwise() += Eigen::RowVector2d(6.0, -5.0);
  std::vector<bool> observed(kPoints, true);
  for (int i = 0; i < 10; ++i) {
    observed[i] = false;
    init.row(i) << -1e3, 1e3;  // garbage where unobserved
  }
  const LandmarkDetection r = d.detect(img, init, observed);
  const double iod =
      (truth.topRows(8).colwise().mean() - truth.middleRows(8, 8).colwise().mean()).norm();
  EXPECT_LT(mean_error(r.points, truth) / iod, 0.04);
  std::vector<bool> few(kPoints, false);
  few[0] = few[1] = true;
  EXPECT_THROW(d.detect(img, init, few), std::invalid_argument);
}

TEST(LandmarkDetector, FaintPencilOnGreyPaperReadsLikeInkOnWhite) {
  const LandmarkDetector d(toy_model());
  std::mt19937_64 rng(4242);
  const MatrixXdR truth = toy_shape(rng, 512);
  Image img = draw_toy(truth, 512, 2.0);
  for (float& v : img.pixels) v = 0.62f + 0.13f * v;  // lines at 62 %, paper at 75 % grey
  const InkLevels lv = ink_levels(img);
  EXPECT_NEAR(lv.paper, 0.75, 0.01);
  EXPECT_NEAR(lv.contrast, 0.13, 0.03);
  const LandmarkDetection r = d.detect(img);
  const double iod =
      (truth.topRows(8).colwise().mean() - truth.middleRows(8, 8).colwise().mean()).norm();
  EXPECT_LT(mean_error(r.points, truth) / iod, 0.04);
  EXPECT_FALSE(r.low_confidence);
}

TEST(LandmarkDetector, ATallInkBoxIsRetriedFromFaceShapedBoxes) {
  const LandmarkDetector d(toy_model());
  std::mt19937_64 rng(31);
  const MatrixXdR truth = toy_shape(rng, 640);
  Image img = draw_toy(truth, 640, 2.0, 1100);
  const double iod =
      (truth.topRows(8).colwise().mean() - truth.middleRows(8, 8).colwise().mean()).norm();
  // a long "neck" from the chin to the bottom edge: the ink box grows far below the face
  const Eigen::Vector2d chin = truth.row(35).transpose();
  for (double dx : {-0.6 * iod, 0.6 * iod})
    draw_segment(img, chin + Eigen::Vector2d(dx, -0.3 * iod), {chin.x() + dx, 1099.0}, 2.0);
  const LandmarkDetection r = d.detect(img);
  EXPECT_LT(mean_error(r.points, truth) / iod, 0.05);
  EXPECT_FALSE(r.low_confidence) << "confidence " << r.confidence;
}

TEST(LandmarkDetector, InitialPointsOnEmptyPaperGiveLowConfidence) {
  const LandmarkDetector d(toy_model());
  std::mt19937_64 rng(77);
  const MatrixXdR truth = toy_shape(rng, 600);
  const Image img = draw_toy(truth, 600, 2.0);
  // a small copy of the shape in an empty corner: nothing there to lock onto
  MatrixXdR init = (truth.rowwise() - truth.colwise().mean()) * 0.2;
  init.rowwise() += Eigen::RowVector2d(60.0, 60.0);
  const LandmarkDetection r = d.detect(img, init, std::vector<bool>(kPoints, true));
  EXPECT_TRUE(r.low_confidence) << "confidence " << r.confidence;
}

TEST(LandmarkDetector, RefusesBlankDarkTinyAndHugeImagesAndAnEmptyModel) {
  const LandmarkDetector d(toy_model());
  EXPECT_THROW(d.detect(Image(400, 400, 1, 1.0f)), std::invalid_argument);  // blank paper
  EXPECT_THROW(d.detect(Image(400, 400, 3, 0.0f)), std::invalid_argument);  // all ink
  EXPECT_THROW(d.detect(Image(32, 32, 1, 0.5f)), std::invalid_argument);    // tiny
  EXPECT_THROW(d.detect(Image(kMaxDetectImageSide + 1, 64, 1, 1.0f)), std::invalid_argument);
  EXPECT_THROW(LandmarkDetector{ActiveShapeModel()}, std::invalid_argument);
  try {
    d.detect(Image(400, 400, 1, 1.0f));
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("blank"), std::string::npos) << e.what();
  }
}

TEST(LandmarkDetector, NonFaceInkGivesLowConfidence) {
  const LandmarkDetector d(toy_model());
  Image img(512, 512, 1, 1.0f);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(20.0, 490.0);
  for (int i = 0; i < 25; ++i)  // random scribbles
    draw_segment(img, {u(rng), u(rng)}, {u(rng), u(rng)}, 2.0);
  const LandmarkDetection r = d.detect(img);
  EXPECT_TRUE(r.low_confidence) << "confidence " << r.confidence;
  EXPECT_TRUE(r.points.allFinite());
}

TEST(ActiveShapeModel, ArchiveRoundTripDetectsIdenticallyAndRejectsOtherVersions) {
  const ActiveShapeModel& m = toy_model();
  ArrayArchive a;
  put_active_shape_model(a, "asm.", m);
  const ActiveShapeModel back = get_active_shape_model(a, "asm.");
  std::mt19937_64 rng(3);
  const MatrixXdR truth = toy_shape(rng, 512);
  const Image img = draw_toy(truth, 512, 2.0);
  const LandmarkDetection r1 = LandmarkDetector(m).detect(img);
  const LandmarkDetection r2 = LandmarkDetector(back).detect(img);
  EXPECT_EQ((r1.points - r2.points).cwiseAbs().maxCoeff(), 0.0);
  MatrixXiR h = a.int_matrix("asm.header");
  h(0, 0) = 99;
  a.put("asm.header", h);
  EXPECT_THROW(get_active_shape_model(a, "asm."), Error);
  EXPECT_THROW(get_active_shape_model(ArrayArchive(), "asm."), Error);
}

TEST(ActiveShapeModel, TrainerRejectsBadExamples) {
  ActiveShapeModelTrainer t(toy_neighbours());
  std::mt19937_64 rng(1);
  const MatrixXdR p = toy_shape(rng, 300);
  EXPECT_THROW(t.add(draw_toy(p, 300, 2.0), p.topRows(5)), std::invalid_argument);
  EXPECT_THROW(t.add(Image(300, 300, 1, 1.0f), p), std::invalid_argument);
  MatrixXdR nan = p;
  nan(0, 0) = std::nan("");
  EXPECT_THROW(t.add(draw_toy(p, 300, 2.0), nan), std::invalid_argument);
  EXPECT_THROW(t.finish(), std::invalid_argument);
  MatrixXiR nb = toy_neighbours();
  nb(0, 0) = 1000;
  EXPECT_THROW(ActiveShapeModelTrainer{nb}, std::invalid_argument);
  EXPECT_EQ(landmark_contour_neighbours_83().rows(), 83);
}

TEST(LandmarkDetector, FitWeightFallsWithProfileCostAndWithoutInk) {
  EXPECT_DOUBLE_EQ(fit_weight(0.0, 1), 1.0);
  EXPECT_DOUBLE_EQ(fit_weight(0.0, -1), 1.0);  // a landmark that need not be inked
  EXPECT_DOUBLE_EQ(fit_weight(1.0, 1), 0.5);
  double last = 2.0;
  for (double c : {0.0, 0.5, 1.0, 3.0, 10.0, 1e6}) {
    const double w = fit_weight(c, 1);
    EXPECT_GT(w, 0.0);
    EXPECT_LE(w, 1.0);
    EXPECT_LT(w, last);
    EXPECT_DOUBLE_EQ(fit_weight(c, 0), kNoInkWeight * w);
    last = w;
  }
  EXPECT_DOUBLE_EQ(fit_weight(-3.0, 1), 1.0);  // a negative cost counts as 0
  EXPECT_GE(fit_weight(std::nan(""), 1), 0.0);
  EXPECT_LT(fit_weight(std::numeric_limits<double>::infinity(), 1), 1e-100);
}

TEST(LandmarkDetector, WeightedShapeFitReducesToTheUnweightedOneAndIgnoresDownweightedOutliers) {
  const LandmarkDetector d(toy_model());
  std::mt19937_64 rng(123);
  const MatrixXdR p = toy_shape(rng, 512);
  const Eigen::VectorXd ones = Eigen::VectorXd::Ones(kPoints);
  const MatrixXdR plain = d.fit_shape(p);
  // weights of 1, or any common weight, reproduce the unweighted fit
  EXPECT_LT((d.fit_shape(p, ones) - plain).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((d.fit_shape(p, 0.37 * ones) - plain).cwiseAbs().maxCoeff(), 1e-6);
  // one point thrown 150 px away: with weight 1 it drags the fit, with a small weight it does not
  MatrixXdR bad = p;
  bad.row(20) += Eigen::RowVector2d(150.0, -120.0);
  Eigen::VectorXd w = ones;
  w[20] = 1e-4;
  const double dragged = mean_error(d.fit_shape(bad), plain);
  const double kept = mean_error(d.fit_shape(bad, w), plain);
  EXPECT_GT(dragged, 2.0);
  EXPECT_LT(kept, 0.1);
  EXPECT_LT(kept, 0.05 * dragged);
  // the down-weighted point itself follows the shape, not its outlying target
  EXPECT_LT((d.fit_shape(bad, w).row(20) - plain.row(20)).norm(), 1.0);
}

TEST(LandmarkDetector, MultiStartAndWeightedFitChangeTheSearchAndEachFindsTheFace) {
  // every variant finds the toy faces; off/on differ (the options are wired into the search)
  const LandmarkDetector d(toy_model());
  std::mt19937_64 rng(2025);
  const MatrixXdR truth = toy_shape(rng, 600);
  const Image img = draw_toy(truth, 600, 2.0);
  const double iod =
      (truth.topRows(8).colwise().mean() - truth.middleRows(8, 8).colwise().mean()).norm();
  LandmarkDetectorOptions off;
  off.multi_start = off.weighted_fit = false;
  const LandmarkDetection a = d.detect(img, off), b = d.detect(img);
  EXPECT_LT(mean_error(a.points, truth) / iod, 0.04);
  EXPECT_LT(mean_error(b.points, truth) / iod, 0.04);
  EXPECT_GT((a.points - b.points).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_EQ(d.detect(img, off).points, a.points);  // deterministic
}
