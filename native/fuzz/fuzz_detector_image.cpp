// SPDX-License-Identifier: GPL-3.0-or-later
// libFuzzer target: the core's image entry points on arbitrary float arrays (any values: NaN,
// inf, negative, huge; any size and channel count, inconsistent pixel counts): ink_image,
// ink_levels, ink_statistics and LandmarkDetector::detect (from the ink alone and from initial
// points). Bad input must be std::invalid_argument; a detection must be finite, confidence in
// [0, 1].
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <vector>

#include "facesketch/error.h"
#include "facesketch/landmarks/ink_image.h"
#include "facesketch/landmarks/landmark_detector.h"
#include "fuzz_inputs.h"
#include "test_models.h"

using namespace facesketch;

namespace {

constexpr int kLandmarks = 24;

const LandmarkDetector& detector() {
  static const LandmarkDetector d(test::synthetic_detector(kLandmarks));
  return d;
}

void check(const LandmarkDetection& r) {
  if (r.points.rows() != kLandmarks || r.points.cols() != 2 || !r.points.allFinite() ||
      !(r.confidence >= 0.0 && r.confidence <= 1.0))
    std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const fuzz::ImageInput in = fuzz::decode_image(data, size);
  if (size < fuzz::kImageHeader) return 0;
  const Image& img = in.image;
  try {
    const InkImage ink = ink_image(img);
    const InkStatistics s = ink_statistics(ink);
    if (s.ink_pixels < 0 || s.ink_pixels > static_cast<long>(ink.ink.size())) std::abort();
  } catch (const std::invalid_argument&) {
  }
  try {
    const InkLevels lv = ink_levels(img);
    if (!std::isfinite(lv.paper) || !std::isfinite(lv.contrast)) std::abort();
    ink_statistics(img, lv);
  } catch (const std::invalid_argument&) {
  }
  try {
    if (in.flags & fuzz::kInitialPoints) {
      MatrixXdR init(kLandmarks, 2);
      std::vector<bool> observed(kLandmarks);
      for (int i = 0; i < kLandmarks; ++i) {
        observed[i] = (in.observed >> (i % 64)) & 1;
        for (int c = 0; c < 2; ++c) {
          const std::size_t k = 2 * i + c;
          init(i, c) = k < in.floats.size() ? double(in.floats[k]) * img.width : 10.0 * i;
        }
      }
      check(detector().detect(img, init, observed));
    } else {
      check(detector().detect(img));
    }
  } catch (const std::invalid_argument&) {
  } catch (const Error&) {  // a numerical failure, reported as the conventions say
  }
  return 0;
}
