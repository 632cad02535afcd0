// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "facesketch/error.h"
#include "facesketch/io/read_image.h"
#include "facesketch/io/write_image.h"
#include "facesketch/texture/rasterize_uv.h"
#include "facesketch/texture/resample_texture.h"

using namespace facesketch;

namespace {

// Two triangles covering the unit square.
void square(MatrixXdR& uv, MatrixXiR& f) {
  uv = (MatrixXdR(4, 2) << 0, 0, 1, 0, 1, 1, 0, 1).finished();
  f = (MatrixXiR(2, 3) << 0, 1, 2, 0, 2, 3).finished();
}

}  // namespace

TEST(RasterizeUv, CoversEveryTexelOfAFullLayoutExactlyWithValidBarycentrics) {
  MatrixXdR uv;
  MatrixXiR f;
  square(uv, f);
  const UvRaster r = rasterize_uv(uv, f, 32, 16, 0);
  EXPECT_EQ(r.covered(), 32 * 16);
  for (int i = 0; i < 32 * 16; ++i) {
    const float s = r.barycentric[3 * i] + r.barycentric[3 * i + 1] + r.barycentric[3 * i + 2];
    EXPECT_NEAR(s, 1.0f, 1e-5f);
    // The barycentric point is the texel centre.
    const int x = i % 32, y = i / 32;
    double u = 0, v = 0;
    for (int k = 0; k < 3; ++k) {
      u += r.barycentric[3 * i + k] * uv(f(r.triangle[i], k), 0);
      v += r.barycentric[3 * i + k] * uv(f(r.triangle[i], k), 1);
    }
    EXPECT_NEAR(u, (x + 0.5) / 32, 1e-5);
    EXPECT_NEAR(v, 1.0 - (y + 0.5) / 16, 1e-5);
  }
}

TEST(RasterizeUv, GutterGrowsTheFootprintWithoutMovingInsideTexels) {
  MatrixXdR uv = (MatrixXdR(3, 2) << 0.25, 0.25, 0.75, 0.25, 0.5, 0.75).finished();
  MatrixXiR f = (MatrixXiR(1, 3) << 0, 1, 2).finished();
  const UvRaster a = rasterize_uv(uv, f, 64, 64, 0), b = rasterize_uv(uv, f, 64, 64, 3);
  EXPECT_GT(b.covered(), a.covered());
  for (size_t i = 0; i < a.triangle.size(); ++i)
    if (a.triangle[i] >= 0) {
      EXPECT_EQ(b.triangle[i], a.triangle[i]);
    }
  EXPECT_THROW(rasterize_uv(uv, f, 0, 64), std::invalid_argument);
}

TEST(ResampleTexture, IdentityLayoutReproducesTheSourceAndAFlipMirrorsIt) {
  MatrixXdR uv;
  MatrixXiR f;
  square(uv, f);
  Image src(16, 16, 3);
  for (int y = 0; y < 16; ++y)
    for (int x = 0; x < 16; ++x) {
      src.at(x, y, 0) = x / 15.0f;
      src.at(x, y, 1) = y / 15.0f;
      src.at(x, y, 2) = 0.5f;
    }
  const UvRaster r = rasterize_uv(uv, f, 16, 16, 0);
  const Image same = resample_texture(src, uv, f, r);
  for (size_t i = 0; i < src.pixels.size(); ++i) EXPECT_NEAR(same.pixels[i], src.pixels[i], 1e-5f);
  MatrixXdR flipped = uv;
  flipped.col(0) = 1.0 - uv.col(0).array();
  const Image mirrored = resample_texture(src, flipped, f, r);
  for (int y = 0; y < 16; ++y)
    for (int x = 0; x < 16; ++x) EXPECT_NEAR(mirrored.at(x, y, 0), src.at(15 - x, y, 0), 1e-5f);
}

TEST(ImageIo, PngRoundTripsAt8BitsAndErrorsNameThePath) {
  Image img(5, 4, 3);
  for (size_t i = 0; i < img.pixels.size(); ++i) img.pixels[i] = (i % 256) / 255.0f;
  const std::string path =
      (std::filesystem::temp_directory_path() / "facesketch_test.png").string();
  write_image(img, path);
  const ImageSize size = read_image_size(path);  // the header alone agrees with the pixels
  EXPECT_EQ(size.width, 5);
  EXPECT_EQ(size.height, 4);
  EXPECT_EQ(size.channels, 3);
  const Image back = read_image(path);
  ASSERT_EQ(back.width, 5);
  ASSERT_EQ(back.height, 4);
  ASSERT_EQ(back.channels, 3);
  for (size_t i = 0; i < img.pixels.size(); ++i)
    EXPECT_NEAR(back.pixels[i], img.pixels[i], 1.0f / 255);
  std::remove(path.c_str());
  try {
    read_image("/nonexistent/sketch.png");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/sketch.png"), std::string::npos);
  }
  const std::string text =
      (std::filesystem::temp_directory_path() / "facesketch_not_image.png").string();
  { std::ofstream(text) << "not an image"; }
  EXPECT_THROW(read_image(text), Error);
  EXPECT_THROW(read_image_size(text), Error);
  EXPECT_THROW(read_image_size("/nonexistent/sketch.png"), Error);
  std::remove(text.c_str());
  EXPECT_THROW(write_image(Image(), path), std::invalid_argument);
}
