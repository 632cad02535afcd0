// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <vector>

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

// ---- The implementations before the texture stage was made cheap, kept as the reference the
// fast paths must reproduce bit for bit: a full-grid gutter pass per ring (rasterize_uv) and a
// per-texel lookup through Image::at (resample_texture).

bool reference_barycentric(const double* a, const double* b, const double* c, double px, double py,
                           double* w) {
  const double d = (b[1] - c[1]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[1] - c[1]);
  if (std::abs(d) < 1e-300) return false;
  w[0] = ((b[1] - c[1]) * (px - c[0]) + (c[0] - b[0]) * (py - c[1])) / d;
  w[1] = ((c[1] - a[1]) * (px - c[0]) + (a[0] - c[0]) * (py - c[1])) / d;
  w[2] = 1.0 - w[0] - w[1];
  return true;
}

UvRaster reference_rasterize_uv(const MatrixXdR& uv, const MatrixXiR& tris, int width, int height,
                                int gutter) {
  UvRaster r;
  r.width = width;
  r.height = height;
  const size_t n = static_cast<size_t>(width) * height;
  r.triangle.assign(n, -1);
  r.barycentric.assign(3 * n, 0.0f);
  r.inside.assign(n, 0);
  for (Eigen::Index t = 0; t < tris.rows(); ++t) {
    double p[3][2];
    for (int k = 0; k < 3; ++k) {
      p[k][0] = uv(tris(t, k), 0) * width - 0.5;
      p[k][1] = (1.0 - uv(tris(t, k), 1)) * height - 0.5;
    }
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({p[0][0], p[1][0], p[2][0]}))));
    const int x1 =
        std::min(width - 1, static_cast<int>(std::ceil(std::max({p[0][0], p[1][0], p[2][0]}))));
    const int y0 = std::max(0, static_cast<int>(std::floor(std::min({p[0][1], p[1][1], p[2][1]}))));
    const int y1 =
        std::min(height - 1, static_cast<int>(std::ceil(std::max({p[0][1], p[1][1], p[2][1]}))));
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        double w[3];
        if (!reference_barycentric(p[0], p[1], p[2], x, y, w)) continue;
        const double eps = -1e-9;
        if (w[0] < eps || w[1] < eps || w[2] < eps) continue;
        const size_t i = static_cast<size_t>(y) * width + x;
        r.triangle[i] = static_cast<int>(t);
        r.inside[i] = 1;
        for (int k = 0; k < 3; ++k) r.barycentric[3 * i + k] = static_cast<float>(w[k]);
      }
  }
  for (int ring = 0; ring < gutter; ++ring) {
    std::vector<int> next = r.triangle;
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x) {
        const size_t i = static_cast<size_t>(y) * width + x;
        if (r.triangle[i] >= 0) continue;
        int best = -1;
        for (int dy = -1; dy <= 1 && best < 0; ++dy)
          for (int dx = -1; dx <= 1 && best < 0; ++dx) {
            const int xx = x + dx, yy = y + dy;
            if (xx < 0 || yy < 0 || xx >= width || yy >= height) continue;
            const int t = r.triangle[static_cast<size_t>(yy) * width + xx];
            if (t >= 0) best = t;
          }
        if (best < 0) continue;
        double p[3][2];
        for (int k = 0; k < 3; ++k) {
          p[k][0] = uv(tris(best, k), 0) * width - 0.5;
          p[k][1] = (1.0 - uv(tris(best, k), 1)) * height - 0.5;
        }
        double w[3];
        if (!reference_barycentric(p[0], p[1], p[2], x, y, w)) continue;
        double s = 0.0;
        for (double& v : w) s += (v = std::max(0.0, v));
        if (s <= 0.0) continue;
        next[i] = best;
        for (int k = 0; k < 3; ++k) r.barycentric[3 * i + k] = static_cast<float>(w[k] / s);
      }
    const bool grew = next != r.triangle;
    r.triangle.swap(next);
    if (!grew) break;
  }
  return r;
}

Image reference_resample_texture(const Image& source, const MatrixXdR& source_uv,
                                 const MatrixXiR& triangles, const UvRaster& target,
                                 float background) {
  Image out(target.width, target.height, source.channels, background);
  for (int y = 0; y < target.height; ++y)
    for (int x = 0; x < target.width; ++x) {
      const size_t i = static_cast<size_t>(y) * target.width + x;
      const int t = target.triangle[i];
      if (t < 0) continue;
      double u = 0.0, v = 0.0;
      for (int k = 0; k < 3; ++k) {
        const double w = target.barycentric[3 * i + k];
        u += w * source_uv(triangles(t, k), 0);
        v += w * source_uv(triangles(t, k), 1);
      }
      const double px = std::clamp(u * source.width - 0.5, 0.0, source.width - 1.0);
      const double py = std::clamp((1.0 - v) * source.height - 0.5, 0.0, source.height - 1.0);
      const int x0 = static_cast<int>(px), y0 = static_cast<int>(py);
      const int x1 = std::min(x0 + 1, source.width - 1), y1 = std::min(y0 + 1, source.height - 1);
      const double fx = px - x0, fy = py - y0;
      for (int c = 0; c < source.channels; ++c) {
        const double top = source.at(x0, y0, c) * (1 - fx) + source.at(x1, y0, c) * fx;
        const double bot = source.at(x0, y1, c) * (1 - fx) + source.at(x1, y1, c) * fx;
        out.at(x, y, c) = static_cast<float>(top * (1 - fy) + bot * fy);
      }
    }
  return out;
}

// A UV layout like the template's: two jittered, triangulated charts (one with a hole), a few
// overlapping and sliver triangles, a degenerate one and one hanging over the texture's edge.
void chart_layout(unsigned seed, MatrixXdR& uv, MatrixXiR& f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> jitter(-0.3, 0.3), unit(0.0, 1.0);
  std::vector<std::array<double, 2>> v;
  std::vector<std::array<int, 3>> t;
  const auto chart = [&](double u0, double v0, double size, int n, bool hole) {
    const int first = static_cast<int>(v.size());
    const double step = size / (n - 1);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        const bool border = i == 0 || j == 0 || i == n - 1 || j == n - 1;
        v.push_back({u0 + step * (j + (border ? 0.0 : jitter(rng))),
                     v0 + step * (i + (border ? 0.0 : jitter(rng)))});
      }
    for (int i = 0; i + 1 < n; ++i)
      for (int j = 0; j + 1 < n; ++j) {
        if (hole && std::abs(i - n / 2) <= 1 && std::abs(j - n / 2) <= 1) continue;
        const int a = first + i * n + j, b = a + 1, c = a + n, d = c + 1;
        t.push_back({a, b, d});
        t.push_back({a, d, c});
      }
  };
  chart(0.04, 0.05, 0.55, 12, true);
  chart(0.66, 0.30, 0.30, 7, false);
  for (int k = 0; k < 6; ++k) {  // overlapping triangles: the later one wins
    const int a = static_cast<int>(v.size());
    const double cu = 0.1 + 0.8 * unit(rng), cv = 0.1 + 0.8 * unit(rng);
    v.push_back({cu, cv});
    v.push_back({cu + 0.05 + 0.1 * unit(rng), cv + 0.02 * unit(rng)});
    v.push_back({cu + 0.03 * unit(rng), cv + 0.05 + 0.1 * unit(rng)});
    t.push_back({a, a + 1, a + 2});
  }
  const int a = static_cast<int>(v.size());
  v.push_back({0.7, 0.1});  // a sliver, a degenerate triangle, one over the edge (clockwise)
  v.push_back({0.95, 0.1003});
  v.push_back({0.8, 0.1001});
  v.push_back({0.5, 0.9});
  v.push_back({0.5, 0.9});
  v.push_back({0.9, 0.95});
  v.push_back({1.08, 0.97});
  t.push_back({a, a + 1, a + 2});
  t.push_back({a + 3, a + 4, a + 5});
  t.push_back({a + 6, a + 5, a + 3});
  uv.resize(static_cast<Eigen::Index>(v.size()), 2);
  for (size_t i = 0; i < v.size(); ++i) uv.row(i) << v[i][0], v[i][1];
  f.resize(static_cast<Eigen::Index>(t.size()), 3);
  for (size_t i = 0; i < t.size(); ++i) f.row(i) << t[i][0], t[i][1], t[i][2];
}

bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

}  // namespace

TEST(RasterizeUv, MatchesTheFullGridReferenceBitForBit) {
  for (unsigned seed : {1u, 2u, 3u}) {
    MatrixXdR uv;
    MatrixXiR f;
    chart_layout(seed, uv, f);
    for (const auto& [w, h] : {std::pair{64, 64}, std::pair{200, 130}, std::pair{257, 511}})
      for (int gutter : {0, 1, 2, 4, 7}) {
        const UvRaster a = rasterize_uv(uv, f, w, h, gutter);
        const UvRaster b = reference_rasterize_uv(uv, f, w, h, gutter);
        ASSERT_EQ(a.width, b.width);
        ASSERT_EQ(a.height, b.height);
        EXPECT_EQ(a.triangle, b.triangle) << seed << " " << w << "x" << h << " gutter " << gutter;
        EXPECT_EQ(a.inside, b.inside) << seed << " " << w << "x" << h << " gutter " << gutter;
        EXPECT_TRUE(same_bits(a.barycentric, b.barycentric))
            << seed << " " << w << "x" << h << " gutter " << gutter;
      }
  }
  // A gutter wider than the empty space: the rings stop when nothing is left to grow.
  MatrixXdR uv;
  MatrixXiR f;
  square(uv, f);
  uv *= 0.5;
  const UvRaster a = rasterize_uv(uv, f, 20, 12, 20), b = reference_rasterize_uv(uv, f, 20, 12, 20);
  EXPECT_EQ(a.triangle, b.triangle);
  EXPECT_TRUE(same_bits(a.barycentric, b.barycentric));
  EXPECT_EQ(a.covered(), 20 * 12);
}

TEST(ResampleTexture, MatchesTheReferenceBitForBitAndIntoCallerStorage) {
  MatrixXdR uv, uv2;
  MatrixXiR f;
  chart_layout(5, uv, f);
  uv2 = uv;  // a second layout of the same mesh: mirrored and shrunk
  uv2.col(0) = 0.9 - 0.8 * uv.col(0).array();
  uv2.col(1) = 0.05 + 0.9 * uv.col(1).array();
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (int channels : {1, 3, 4}) {
    Image src(96, 80, channels);
    for (float& p : src.pixels) p = u(rng);
    for (int gutter : {0, 4}) {
      const UvRaster r = rasterize_uv(uv2, f, 150, 170, gutter);
      for (const MatrixXdR* source_uv : {&uv, &uv2}) {
        const Image a = resample_texture(src, *source_uv, f, r, 0.25f);
        const Image b = reference_resample_texture(src, *source_uv, f, r, 0.25f);
        ASSERT_EQ(a.width, 150);
        ASSERT_EQ(a.height, 170);
        ASSERT_EQ(a.channels, channels);
        EXPECT_TRUE(same_bits(a.pixels, b.pixels)) << channels << " channels, gutter " << gutter;
        std::vector<float> into(a.pixels.size(), -7.0f);
        resample_texture_into(src.pixels.data(), src.width, src.height, channels, *source_uv, f, r,
                              0.25f, into.data());
        EXPECT_TRUE(same_bits(into, a.pixels));
      }
    }
  }
  const UvRaster r = rasterize_uv(uv, f, 8, 8, 0);
  EXPECT_THROW(resample_texture(Image(), uv, f, r), std::invalid_argument);
  UvRaster broken = r;
  broken.barycentric.pop_back();
  EXPECT_THROW(resample_texture(Image(4, 4, 3), uv, f, broken), std::invalid_argument);
  broken = r;
  broken.triangle[0] = static_cast<int>(f.rows());
  EXPECT_THROW(resample_texture(Image(4, 4, 3), uv, f, broken), std::invalid_argument);
}

TEST(TexelBuffers, AssignTexelsFillsLikeAssign) {
  std::vector<float> v{1.0f, 2.0f};
  assign_texels(v, 3u << 20, 0.5f);  // 12 MiB: advised for huge pages
  EXPECT_EQ(v.size(), 3u << 20);
  EXPECT_TRUE(std::all_of(v.begin(), v.end(), [](float x) { return x == 0.5f; }));
  assign_texels(v, 5, -1.0f);  // shrinking keeps the storage
  EXPECT_EQ(v, std::vector<float>(5, -1.0f));
  advise_huge_pages(nullptr, 1u << 30);  // a hint: nothing to advise, no failure
}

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
