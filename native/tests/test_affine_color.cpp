// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include "facesketch/texture/affine_color.h"

using namespace facesketch;

namespace {

std::vector<float> random_image(int w, int h, int c, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<float> img(static_cast<std::size_t>(w) * h * c);
  for (float& v : img) v = u(rng);
  return img;
}

AffineColorMap identity() {
  AffineColorMap m = AffineColorMap::Zero();
  m(0, 0) = m(1, 1) = m(2, 2) = 1.0;
  return m;
}

}  // namespace

TEST(AffineColor, IdentityMapKeepsEveryTexel) {
  auto img = random_image(7, 5, 4, 1);
  const auto ref = img;
  apply_affine_color(img.data(), 7, 5, 4, nullptr, identity());
  EXPECT_EQ(img, ref);
}

TEST(AffineColor, MatchesTheFormulaOnMaskedTexelsOnlyAndKeepsExtraChannels) {
  const int w = 6, h = 4, c = 4;
  auto img = random_image(w, h, c, 2);
  const auto ref = img;
  std::vector<unsigned char> mask(w * h, 0);
  for (int i = 0; i < w * h; i += 3) mask[i] = 1;
  AffineColorMap m;
  m << 0.5, 0.1, 0.0,  //
      0.2, 0.6, 0.1,   //
      0.0, 0.1, 0.7,   //
      0.05, -0.02, 0.1;
  apply_affine_color(img.data(), w, h, c, mask.data(), m);
  for (int i = 0; i < w * h; ++i) {
    const float* p = &ref[i * c];
    for (int k = 0; k < 3; ++k) {
      const double want =
          mask[i] ? std::clamp(p[0] * m(0, k) + p[1] * m(1, k) + p[2] * m(2, k) + m(3, k), 0.0, 1.0)
                  : p[k];
      EXPECT_NEAR(img[i * c + k], want, 1e-6) << "texel " << i << " channel " << k;
    }
    EXPECT_EQ(img[i * c + 3], p[3]) << "the alpha channel is kept";
  }
}

TEST(AffineColor, ClampsToTheUnitRange) {
  std::vector<float> img = {0.9f, 0.5f, 0.1f};
  AffineColorMap m = identity() * 2.0;
  m(3, 2) = -0.5;
  apply_affine_color(img.data(), 1, 1, 3, nullptr, m);
  EXPECT_FLOAT_EQ(img[0], 1.0f);
  EXPECT_FLOAT_EQ(img[1], 1.0f);
  EXPECT_FLOAT_EQ(img[2], 0.0f);
}

TEST(AffineColor, RefusesBadArguments) {
  std::vector<float> img(12, 0.5f);
  EXPECT_THROW(apply_affine_color(img.data(), 2, 2, 2, nullptr, identity()), std::invalid_argument);
  EXPECT_THROW(apply_affine_color(img.data(), -1, 2, 3, nullptr, identity()),
               std::invalid_argument);
  AffineColorMap bad = identity();
  bad(1, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(apply_affine_color(img.data(), 2, 2, 3, nullptr, bad), std::invalid_argument);
}
