// SPDX-License-Identifier: GPL-3.0-or-later
// Regressions of what the fuzz targets (native/fuzz/) and their sanitized builds found; each
// input is also in the target's seed corpus (native/fuzz/corpus/<target>/).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <stdexcept>
#include <vector>

#include "../src/landmarks/asm_common.h"
#include "facesketch/error.h"
#include "facesketch/io/array_archive.h"
#include "facesketch/landmarks/landmark_detector.h"
#include "facesketch/model/statistical_model.h"
#include "facesketch/texture/rasterize_uv.h"
#include "test_models.h"

using namespace facesketch;

namespace {

constexpr int kPoints = 24;  // as fuzz_detector_image

Image square_drawing(int size) {
  Image img(size, size, 1, 1.0f);
  for (int i = size / 4; i < 3 * size / 4; ++i)
    for (int e : {size / 4, 3 * size / 4 - 1}) img.at(e, i, 0) = img.at(i, e, 0) = 0.0f;
  return img;
}

}  // namespace

// fuzz_detector_image (initial points, UBSan): points 1e12 px away made the canonical frame's
// footprint ~1e12 input pixels, and canonical_pyramid converted floor(footprint) to int
// (undefined behaviour; asm_common.cpp) and sized its reduced image by the frame, not the
// picture. Far-away and coincident initial points are refused as bad input now.
TEST(FuzzRegressions, InitialPointsFarOutsideTheImageAreRefused) {
  const LandmarkDetector d(test::synthetic_detector(kPoints));
  const Image img = square_drawing(70);
  for (double far : {1e30, 1e12, 1e3}) {
    MatrixXdR init(kPoints, 2);
    for (int i = 0; i < kPoints; ++i) init.row(i) << far * (i % 3), 35.0 + i;
    EXPECT_THROW(d.detect(img, init, std::vector<bool>(kPoints, true)), std::invalid_argument)
        << far;
  }
  MatrixXdR same = MatrixXdR::Constant(kPoints, 2, 35.0);
  EXPECT_THROW(d.detect(img, same, std::vector<bool>(kPoints, true)), std::invalid_argument);
  // within one image size of the picture is still fine, and the result is finite
  MatrixXdR near(kPoints, 2);
  for (int i = 0; i < kPoints; ++i) {
    const double a = 2 * M_PI * i / kPoints;
    near.row(i) << 35 + 20 * std::cos(a) - 60, 35 + 24 * std::sin(a);
  }
  const LandmarkDetection r = d.detect(img, near, std::vector<bool>(kPoints, true));
  EXPECT_TRUE(r.points.allFinite());
}

// The same mechanism from inside: whatever frame canonical_pyramid gets, its reduced image is
// cut to the picture (no allocation of the frame's size, every int conversion in range), and a
// degenerate frame is refused.
TEST(FuzzRegressions, TheCanonicalPyramidOfAnExtremeFrameIsBounded) {
  const Image img = square_drawing(80);
  const ActiveShapeModelOptions o = test::synthetic_detector(kPoints).options;
  const int size = canonical_image_size(o);
  const double inf = std::numeric_limits<double>::infinity();
  for (double scale : {1e-300, 1e-12, 1e-3, 1.0, 1e12}) {
    for (double centre : {-1e300, -1e9, 40.0, 1e9, 1e300}) {
      detail::CanonicalFrame f;
      f.scale = scale;
      f.centre = {centre, 40.0};
      f.half = 0.5 * size;
      const std::vector<InkImage> p = detail::canonical_pyramid(img, InkLevels(), f, o, size);
      ASSERT_EQ(static_cast<int>(p.size()), o.levels);
      EXPECT_EQ(p[0].width, size);
      for (float v : p[0].ink) ASSERT_TRUE(std::isfinite(v) && v >= 0.0f && v <= 1.0f);
    }
  }
  // the unchanged case: the frame of the ink box sees the square
  detail::CanonicalFrame f;
  f.scale = 0.8;
  f.centre = {40.0, 40.0};
  f.half = 0.5 * size;
  const std::vector<InkImage> p = detail::canonical_pyramid(img, InkLevels(), f, o, size);
  EXPECT_GT(detail::peak_ink(p[0]), 0.3f);
  for (double bad : {0.0, -1.0, inf, std::nan("")}) {
    f.scale = bad;
    EXPECT_THROW(detail::canonical_pyramid(img, InkLevels(), f, o, size), std::invalid_argument);
  }
}

// Found while checking what a validated model feeds (UBSan): rasterize_uv converted
// floor(u·width) to int for any finite u, undefined for |u·width| >= 2^31. UVs beyond ±1e4 are
// bad input now (and a model's UVs must lie in -1..2, ModelValidation).
TEST(FuzzRegressions, RasterizeUvRefusesCoordinatesBeyondTheIntRange) {
  MatrixXiR tri(1, 3);
  tri << 0, 1, 2;
  for (double far : {1e300, -1e12, 2e4}) {
    MatrixXdR uv(3, 2);
    uv << 0, 0, far, 0, 0, 1;
    EXPECT_THROW(rasterize_uv(uv, tri, 64, 64, 2), std::invalid_argument) << far;
  }
  MatrixXdR uv(3, 2);
  uv << 0, 0, 1, 0, 0, 1;
  EXPECT_GT(rasterize_uv(uv, tri, 64, 64, 2).covered(), 1000);
}

// fuzz_model_loader (crash-e399b62c…): a detector whose shape component had one entry of
// 8.8e199 (finite, so it passed) loaded; fitting a shape overflowed to NaN and
// fit_similarity_2d's std::invalid_argument escaped fit_shape. PCA components must have unit
// norm now, the detector's shape model be a Procrustes one (centred unit-norm mean, orthonormal
// centred components, bounded variance), and a fit that fails numerically is facesketch::Error.
TEST(FuzzRegressions, AShapeComponentOf1e200IsRefusedOnLoad) {
  const std::string path =
      (std::filesystem::temp_directory_path() / "facesketch_regression_component.fsm").string();
  save_statistical_model(test::synthetic_model(), path);
  ArrayArchive a =
      ArrayArchive::load(path, StatisticalModel::kKind, StatisticalModel::kFormatVersion);
  MatrixXdR c = a.matrix("detector.shape.components");
  c(0, 4) = 8.79345e199;
  a.put("detector.shape.components", c);
  a.save(path, StatisticalModel::kKind, StatisticalModel::kFormatVersion);
  try {
    load_statistical_model(path);
    ADD_FAILURE() << "loaded";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("section detector.shape: component 0 has norm"),
              std::string::npos)
        << e.what();
  }
  std::remove(path.c_str());
  // in memory: the detector refuses it, and other non-Procrustes shape models
  ActiveShapeModel d = test::synthetic_detector(kPoints);
  d.shape.components(0, 4) = 8.79345e199;
  EXPECT_THROW(LandmarkDetector{d}, std::invalid_argument);
  d = test::synthetic_detector(kPoints);
  d.shape.mean *= 3.0;
  EXPECT_THROW(LandmarkDetector{d}, std::invalid_argument);
  d = test::synthetic_detector(kPoints);
  d.shape.components.row(1) = d.shape.components.row(0);
  EXPECT_THROW(LandmarkDetector{d}, std::invalid_argument);
  d = test::synthetic_detector(kPoints);
  d.shape.variances *= 1e3;
  d.shape.total_variance *= 1e3;
  EXPECT_THROW(LandmarkDetector{d}, std::invalid_argument);
}
