// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <chrono>
#include <cmath>
#include <cstring>
#include <functional>
#include <iostream>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include "facesketch/error.h"
#include "facesketch/texture/poisson_blend.h"

using namespace facesketch;

namespace {

using Bytes = std::vector<unsigned char>;

Image make_image(int w, int h, int c, const std::function<float(int, int, int)>& f) {
  Image img(w, h, c);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int k = 0; k < c; ++k) img.at(x, y, k) = f(x, y, k);
  return img;
}

Image noise_image(int w, int h, int c, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  return make_image(w, h, c, [&](int, int, int) { return u(rng); });
}

// A smooth texture-like pattern, different per seed and channel.
Image smooth_image(int w, int h, int c, double seed) {
  return make_image(w, h, c, [=](int x, int y, int k) {
    const double s = seed + 0.7 * k;
    return static_cast<float>(0.5 + 0.2 * std::sin(0.11 * x + s) * std::cos(0.07 * y - 2 * s) +
                              0.1 * std::cos(0.05 * (x + y) + 3 * s));
  });
}

Bytes disc(int w, int h, double cx, double cy, double r) {
  Bytes m(static_cast<size_t>(w) * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      m[static_cast<size_t>(y) * w + x] = (x - cx) * (x - cx) + (y - cy) * (y - cy) <= r * r;
  return m;
}

Bytes rect(int w, int h, int x0, int y0, int x1, int y1) {  // [x0, x1) × [y0, y1)
  Bytes m(static_cast<size_t>(w) * h);
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) m[static_cast<size_t>(y) * w + x] = 1;
  return m;
}

bool at(const Bytes& m, int w, int h, int x, int y) {
  return x >= 0 && y >= 0 && x < w && y < h && m[static_cast<size_t>(y) * w + x] != 0;
}

constexpr int kDx[4] = {1, -1, 0, 0}, kDy[4] = {0, 0, 1, -1};

double max_abs_diff(const Image& a, const Image& b) {
  double m = 0.0;
  for (size_t i = 0; i < a.pixels.size(); ++i)
    m = std::max(m, std::abs(static_cast<double>(a.pixels[i]) - b.pixels[i]));
  return m;
}

bool same_bits(const Image& a, const Image& b) {
  return a.width == b.width && a.height == b.height && a.channels == b.channels &&
         std::memcmp(a.pixels.data(), b.pixels.data(), a.pixels.size() * sizeof(float)) == 0;
}

// The implementation before the binding stopped copying and the system stopped going through
// triplets and SimplicialLDLT's own ordering copies: the reference the new path must reproduce
// bit for bit.
Image reference_poisson_blend(const Image& base, const Image& guidance, const Bytes& mask,
                              const Bytes& valid) {
  const int w = base.width, h = base.height, nc = base.channels;
  const auto is_valid = [&](int x, int y) {
    return x >= 0 && y >= 0 && x < w && y < h &&
           (valid.empty() || valid[static_cast<size_t>(y) * w + x] != 0);
  };
  const auto in_omega = [&](int x, int y) {
    return is_valid(x, y) && mask[static_cast<size_t>(y) * w + x] != 0;
  };
  int x0 = w, y0 = h, x1 = -1, y1 = -1;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (in_omega(x, y)) {
        x0 = std::min(x0, x), x1 = std::max(x1, x);
        y0 = std::min(y0, y), y1 = std::max(y1, y);
      }
  if (x1 < 0) return base;
  const int bw = x1 - x0 + 1, bh = y1 - y0 + 1;
  std::vector<int> index(static_cast<size_t>(bw) * bh, -1);
  std::vector<int> px, py;
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x)
      if (in_omega(x, y)) {
        index[static_cast<size_t>(y - y0) * bw + (x - x0)] = static_cast<int>(px.size());
        px.push_back(x);
        py.push_back(y);
      }
  const int n = static_cast<int>(px.size());
  const auto unknown = [&](int x, int y) {
    if (x < x0 || x > x1 || y < y0 || y > y1) return -1;
    return index[static_cast<size_t>(y - y0) * bw + (x - x0)];
  };
  std::vector<int> component(n, -1);
  std::vector<char> has_dirichlet;
  std::vector<int> stack;
  for (int s = 0; s < n; ++s) {
    if (component[s] >= 0) continue;
    const int c = static_cast<int>(has_dirichlet.size());
    has_dirichlet.push_back(0);
    component[s] = c;
    stack.assign(1, s);
    while (!stack.empty()) {
      const int p = stack.back();
      stack.pop_back();
      for (int k = 0; k < 4; ++k) {
        const int qx = px[p] + kDx[k], qy = py[p] + kDy[k];
        if (!is_valid(qx, qy)) continue;
        const int q = unknown(qx, qy);
        if (q < 0) {
          has_dirichlet[c] = 1;
        } else if (component[q] < 0) {
          component[q] = c;
          stack.push_back(q);
        }
      }
    }
  }
  std::vector<Eigen::Triplet<double>> entries;
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(n, nc);
  for (int p = 0; p < n; ++p) {
    const int x = px[p], y = py[p];
    const bool isolated = !has_dirichlet[component[p]];
    double diagonal = isolated ? 1e-8 : 0.0;
    for (int c = 0; c < nc; ++c)
      if (isolated) rhs(p, c) += 1e-8 * guidance.at(x, y, c);
    for (int k = 0; k < 4; ++k) {
      const int qx = x + kDx[k], qy = y + kDy[k];
      if (!is_valid(qx, qy)) continue;
      diagonal += 1.0;
      const int q = unknown(qx, qy);
      if (q > p) entries.emplace_back(q, p, -1.0);
      for (int c = 0; c < nc; ++c) {
        double b = static_cast<double>(guidance.at(x, y, c)) - guidance.at(qx, qy, c);
        if (q < 0) b += base.at(qx, qy, c);
        rhs(p, c) += b;
      }
    }
    entries.emplace_back(p, p, diagonal);
  }
  Eigen::SparseMatrix<double> system(n, n);
  system.setFromTriplets(entries.begin(), entries.end());
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower> ldlt;
  ldlt.compute(system);
  const Eigen::MatrixXd solution = ldlt.solve(rhs);
  Image out = base;
  for (int p = 0; p < n; ++p)
    for (int c = 0; c < nc; ++c) out.at(px[p], py[p], c) = static_cast<float>(solution(p, c));
  return out;
}

// A random blob mask: a union of discs, some of them cut by invalid texels.
Bytes blobs(int w, int h, unsigned seed, int count) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Bytes m(static_cast<size_t>(w) * h, 0);
  for (int k = 0; k < count; ++k) {
    const Bytes d = disc(w, h, u(rng) * w, u(rng) * h, 3 + u(rng) * 0.3 * std::min(w, h));
    for (size_t i = 0; i < m.size(); ++i) m[i] |= d[i];
  }
  return m;
}

}  // namespace

TEST(PoissonBlend, MatchesTheReferenceSolverBitForBit) {
  // Several systems in a row, growing and shrinking (the per-thread workspace is reused), with
  // and without invalid texels (holes, an island without Dirichlet neighbours, the border), for
  // one to four channels.
  int solved = 0;
  for (unsigned seed = 1; seed <= 8; ++seed) {
    const int w = 40 + 23 * (seed % 4), h = 36 + 17 * (seed % 3), nc = 1 + seed % 4;
    const Image base = smooth_image(w, h, nc, 0.3 * seed), g = noise_image(w, h, nc, seed);
    const Bytes mask = blobs(w, h, seed, 1 + seed % 3);
    Bytes valid = blobs(w, h, 100 + seed, 6);
    for (size_t i = 0; i < valid.size(); ++i) valid[i] = !valid[i] || (i % 7 == 0);
    for (const Bytes& v : {Bytes{}, valid}) {
      const Image f = poisson_blend(base, g, mask, v);
      EXPECT_TRUE(same_bits(f, reference_poisson_blend(base, g, mask, v)))
          << "seed " << seed << (v.empty() ? "" : ", with invalid texels");
      Image in_place = base;
      poisson_blend_into(in_place.pixels.data(), g.pixels.data(), w, h, nc, mask.data(),
                         v.empty() ? nullptr : v.data(), in_place.pixels.data());
      EXPECT_TRUE(same_bits(in_place, f)) << "seed " << seed;
      solved += f.pixels != base.pixels;
    }
  }
  EXPECT_GT(solved, 12);
  // The large system of the timing test below, once.
  const Image base = smooth_image(300, 280, 3, 0.0), g = smooth_image(300, 280, 3, 1.0);
  const Bytes mask = disc(300, 280, 150, 140, 100);
  EXPECT_TRUE(same_bits(poisson_blend(base, g, mask), reference_poisson_blend(base, g, mask, {})));
}

TEST(PoissonBlend, GuidanceEqualToTheBaseOnTheBoundaryIsTheSolutionItself) {
  // Where the base equals the guidance on every Dirichlet neighbour, f = g solves the system
  // exactly: it is returned without a solve (the reference solve agrees to rounding).
  const int w = 70, h = 60;
  const Image g = noise_image(w, h, 3, 4);
  const Bytes mask = blobs(w, h, 3, 3);
  Image base = smooth_image(w, h, 3, 0.5);
  for (size_t i = 0; i < mask.size(); ++i)
    if (!mask[i])
      for (int c = 0; c < 3; ++c) base.pixels[3 * i + c] = g.pixels[3 * i + c];
  Bytes valid(static_cast<size_t>(w) * h, 1);
  for (int y = 0; y < h; ++y) valid[static_cast<size_t>(y) * w + 30] = 0;  // a chart border
  for (const Bytes& v : {Bytes{}, valid}) {
    const Image f = poisson_blend(base, g, mask, v);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        for (int c = 0; c < 3; ++c) {
          const bool omega = at(mask, w, h, x, y) && (v.empty() || at(v, w, h, x, y));
          ASSERT_EQ(f.at(x, y, c), omega ? g.at(x, y, c) : base.at(x, y, c)) << x << "," << y;
        }
    EXPECT_LT(max_abs_diff(f, reference_poisson_blend(base, g, mask, v)), 1e-6);
  }
  // One differing boundary texel is enough to need the solve.
  Image changed = base;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x + 1 < w; ++x)
      if (!at(mask, w, h, x, y) && at(mask, w, h, x + 1, y)) {
        changed.at(x, y, 1) += 0.25f;
        y = h;
        break;
      }
  EXPECT_TRUE(
      same_bits(poisson_blend(changed, g, mask), reference_poisson_blend(changed, g, mask, {})));
  // The inputs are checked as before: a non-finite guidance texel in Ω throws.
  Image nan = g;
  for (size_t i = 0; i < mask.size(); ++i)
    if (mask[i]) {
      nan.pixels[3 * i] = std::numeric_limits<float>::quiet_NaN();
      break;
    }
  EXPECT_THROW(poisson_blend(base, nan, mask), std::invalid_argument);
}

TEST(PoissonBlend, GuidanceWithTheBasesGradientsReproducesTheBase) {
  const int w = 64, h = 48;
  const Image base = noise_image(w, h, 3, 1);
  const Bytes mask = disc(w, h, 30, 22, 15);
  // Same gradients: the base itself, the base plus a constant, and (because a linear function
  // is discretely harmonic) the base plus a linear ramp, whose gradient the border cancels.
  for (const auto& add : std::vector<std::function<float(int, int, int)>>{
           [](int, int, int) { return 0.0f; }, [](int, int, int k) { return 0.37f + 0.1f * k; },
           [](int x, int y, int) { return 0.02f * x - 0.015f * y + 0.3f; }}) {
    const Image g =
        make_image(w, h, 3, [&](int x, int y, int k) { return base.at(x, y, k) + add(x, y, k); });
    EXPECT_LT(max_abs_diff(poisson_blend(base, g, mask), base), 1e-5);
  }
  const Image flat(w, h, 2, 0.25f);
  EXPECT_LT(max_abs_diff(poisson_blend(flat, Image(w, h, 2, 0.8f), mask), flat), 1e-6);
}

TEST(PoissonBlend, ResidualIsHarmonicInTheRegionAndTheOutsideIsTheBase) {
  const int w = 80, h = 70;
  const Image base = smooth_image(w, h, 3, 0.0);
  const Image other = smooth_image(w, h, 3, 1.9);
  const Image g = make_image(w, h, 3, [&](int x, int y, int k) {
    return other.at(x, y, k) + 0.01f * x + 0.004f * y * (k + 1);
  });
  const Bytes mask = disc(w, h, 40, 33, 24);
  // With and without invalid texels crossing the region (a chart border: Neumann there).
  Bytes cut(static_cast<size_t>(w) * h, 1);
  for (int y = 0; y < h; ++y)
    for (int x = 37; x < 40; ++x) cut[static_cast<size_t>(y) * w + x] = 0;
  for (const Bytes& valid : {Bytes{}, cut}) {
    const Bytes& v = valid.empty() ? Bytes(static_cast<size_t>(w) * h, 1) : valid;
    const Image f = poisson_blend(base, g, mask, valid);
    double worst = 0.0;
    int checked = 0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const bool omega = at(mask, w, h, x, y) && at(v, w, h, x, y);
        for (int c = 0; c < 3; ++c) {
          if (!omega) {
            ASSERT_EQ(f.at(x, y, c), base.at(x, y, c)) << x << "," << y;
            continue;
          }
          // Discrete Laplacian of r = f − g over the valid neighbours.
          double lap = 0.0;
          for (int k = 0; k < 4; ++k) {
            const int qx = x + kDx[k], qy = y + kDy[k];
            if (!at(v, w, h, qx, qy)) continue;
            lap += (f.at(x, y, c) - g.at(x, y, c)) - (f.at(qx, qy, c) - g.at(qx, qy, c));
          }
          worst = std::max(worst, std::abs(lap));
          ++checked;
        }
      }
    EXPECT_GT(checked, 3 * 1500);
    EXPECT_LT(worst, 1e-4);
  }
  // Guidance equal to the base outside a disc and base + ramp inside: the guidance's gradients
  // (including its jump at the border) are all matched, so the result is the guidance.
  const Image jump = make_image(w, h, 3, [&](int x, int y, int k) {
    return base.at(x, y, k) + (at(mask, w, h, x, y) ? 0.2f + 0.01f * x - 0.005f * y : 0.0f);
  });
  EXPECT_LT(max_abs_diff(poisson_blend(base, jump, mask), jump), 1e-4);
}

TEST(PoissonBlend, SolutionIsContinuousWithTheBaseAcrossTheBorder) {
  const int w = 72, h = 64;
  const Image base = smooth_image(w, h, 3, 0.4);
  const Bytes mask = disc(w, h, 36, 31, 22);
  const Bytes core = disc(w, h, 36, 31, 12);
  // A regional texture 0.5 brighter than the base, with detail away from the border: a naive
  // paste has a 0.5 seam, the blend has exactly the guidance's own differences on the border.
  const Image detail = noise_image(w, h, 3, 7);
  const Image g = make_image(w, h, 3, [&](int x, int y, int k) {
    return base.at(x, y, k) + 0.5f + (at(core, w, h, x, y) ? 0.3f * detail.at(x, y, k) : 0.0f);
  });
  const Image f = poisson_blend(base, g, mask);
  int border = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (!at(mask, w, h, x, y)) continue;
      for (int k = 0; k < 4; ++k) {
        const int qx = x + kDx[k], qy = y + kDy[k];
        if (at(mask, w, h, qx, qy)) continue;
        ++border;
        for (int c = 0; c < 3; ++c) {
          const double df = f.at(x, y, c) - f.at(qx, qy, c);
          const double dg = g.at(x, y, c) - g.at(qx, qy, c);
          EXPECT_LE(std::abs(df), std::abs(dg) + 1e-5);
          EXPECT_GT(std::abs(g.at(x, y, c) - base.at(qx, qy, c)), 0.45);  // the naive seam
        }
      }
    }
  EXPECT_GT(border, 100);

  // Unrelated textures: the border terms are part of the minimised energy, so their sum is at
  // most the energy of the naive paste, Σ_border (g_q − base_q)², and the seam is far smaller.
  const Image other = smooth_image(w, h, 3, 2.5);
  const Image g2 =
      make_image(w, h, 3, [&](int x, int y, int k) { return other.at(x, y, k) * 0.6f + 0.35f; });
  const Image f2 = poisson_blend(base, g2, mask);
  double border_energy = 0.0, paste_energy = 0.0, seam_f = 0.0, seam_paste = 0.0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (!at(mask, w, h, x, y)) continue;
      for (int k = 0; k < 4; ++k) {
        const int qx = x + kDx[k], qy = y + kDy[k];
        if (at(mask, w, h, qx, qy)) continue;
        for (int c = 0; c < 3; ++c) {
          const double df = f2.at(x, y, c) - base.at(qx, qy, c);
          const double dg = g2.at(x, y, c) - g2.at(qx, qy, c);
          border_energy += (df - dg) * (df - dg);
          paste_energy += std::pow(g2.at(qx, qy, c) - base.at(qx, qy, c), 2);
          seam_f += df * df;
          seam_paste += std::pow(g2.at(x, y, c) - base.at(qx, qy, c), 2);
        }
      }
    }
  EXPECT_LE(border_energy, paste_energy);
  EXPECT_LT(seam_f, 0.05 * seam_paste);
}

TEST(PoissonBlend, InvalidTexelsNeitherChangeNorInfluenceTheResult) {
  const int w = 60, h = 40;
  // Two UV islands separated by a 4-texel gutter, background around them.
  Bytes valid = rect(w, h, 4, 4, 28, 36);
  const Bytes right = rect(w, h, 32, 4, 56, 36);
  for (size_t i = 0; i < valid.size(); ++i) valid[i] |= right[i];
  const Bytes mask = rect(w, h, 10, 0, 50, 30);  // touches the gutter and the background
  const Image base = smooth_image(w, h, 3, 0.2), g = smooth_image(w, h, 3, 1.3);
  Image base2 = base, g2 = g;
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> garbage(-1e6f, 1e6f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (!at(valid, w, h, x, y))
        for (int c = 0; c < 3; ++c) base2.at(x, y, c) = garbage(rng), g2.at(x, y, c) = garbage(rng);
  const Image f = poisson_blend(base, g, mask, valid);
  const Image f2 = poisson_blend(base2, g2, mask, valid);
  Image nan_base = base2, nan_g = g2;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (!at(valid, w, h, x, y))
        for (int c = 0; c < 3; ++c)
          nan_base.at(x, y, c) = nan_g.at(x, y, c) = std::numeric_limits<float>::quiet_NaN();
  const Image f3 = poisson_blend(nan_base, nan_g, mask, valid);
  // The left island alone: the right one must not influence it (no bleeding across charts).
  Bytes mask_left = mask;
  for (int y = 0; y < h; ++y)
    for (int x = 30; x < w; ++x) mask_left[static_cast<size_t>(y) * w + x] = 0;
  const Image f_left = poisson_blend(base, g, mask_left, valid);
  int changed = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c) {
        if (!at(valid, w, h, x, y)) {
          EXPECT_EQ(f.at(x, y, c), base.at(x, y, c));
          EXPECT_EQ(f2.at(x, y, c), base2.at(x, y, c));
          continue;
        }
        EXPECT_EQ(f.at(x, y, c), f2.at(x, y, c)) << x << "," << y;
        EXPECT_EQ(f.at(x, y, c), f3.at(x, y, c)) << x << "," << y;
        if (x < 30) {
          EXPECT_EQ(f.at(x, y, c), f_left.at(x, y, c)) << x << "," << y;
        }
        changed += f.at(x, y, c) != base.at(x, y, c);
      }
  EXPECT_GT(changed, 1000);
}

TEST(PoissonBlend, RegionWithoutDirichletNeighbourIsSolvedWithoutFailing) {
  const int w = 40, h = 30;
  const Image base = smooth_image(w, h, 2, 0.0), g = smooth_image(w, h, 2, 2.0);
  // An island entirely inside the mask, a single isolated texel, and an ordinary region.
  Bytes valid = rect(w, h, 5, 5, 15, 20);
  valid[static_cast<size_t>(25) * w + 20] = 1;
  const Bytes ordinary = rect(w, h, 22, 2, 38, 28);
  for (size_t i = 0; i < valid.size(); ++i) valid[i] |= ordinary[i];
  Bytes mask = rect(w, h, 3, 3, 17, 22);
  mask[static_cast<size_t>(25) * w + 20] = 1;
  const Bytes inner = rect(w, h, 26, 6, 34, 24);
  for (size_t i = 0; i < mask.size(); ++i) mask[i] |= inner[i];
  Image f;
  ASSERT_NO_THROW(f = poisson_blend(base, g, mask, valid));
  for (float v : f.pixels) ASSERT_TRUE(std::isfinite(v));
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 2; ++c) {
        const bool island = (x >= 5 && x < 15 && y >= 5 && y < 20) || (x == 20 && y == 25);
        if (island) {
          EXPECT_NEAR(f.at(x, y, c), g.at(x, y, c), 1e-4) << x << "," << y;
        }
      }
  // The whole image masked, no valid array: one free component, the guidance is copied.
  const Image whole = poisson_blend(base, g, Bytes(static_cast<size_t>(w) * h, 1));
  EXPECT_LT(max_abs_diff(whole, g), 1e-4);
}

TEST(PoissonBlend, RejectsMismatchedInputAndPassesEmptyMasksThrough) {
  const Image a(16, 12, 3, 0.5f);
  const Bytes m(16 * 12, 1);
  EXPECT_THROW(poisson_blend(a, Image(16, 13, 3), m), std::invalid_argument);
  EXPECT_THROW(poisson_blend(a, Image(15, 12, 3), m), std::invalid_argument);
  EXPECT_THROW(poisson_blend(a, Image(16, 12, 1), m), std::invalid_argument);
  EXPECT_THROW(poisson_blend(a, a, Bytes(16 * 11, 1)), std::invalid_argument);
  EXPECT_THROW(poisson_blend(a, a, m, Bytes(5, 1)), std::invalid_argument);
  Image broken = a;
  broken.pixels.pop_back();
  EXPECT_THROW(poisson_blend(broken, a, m), std::invalid_argument);
  Image nan = a;
  nan.at(3, 3, 1) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(poisson_blend(a, nan, m), std::invalid_argument);
  const Image noisy = noise_image(16, 12, 3, 5);
  EXPECT_EQ(poisson_blend(noisy, a, Bytes(16 * 12, 0)).pixels, noisy.pixels);
  EXPECT_EQ(poisson_blend(noisy, a, m, Bytes(16 * 12, 0)).pixels, noisy.pixels);
  EXPECT_TRUE(poisson_blend(Image(), Image(), {}).empty());
}

TEST(PoissonBlend, LargeTextureSolvesInReasonableTime) {
  const int w = 1024, h = 1024;
  const Image base = smooth_image(w, h, 3, 0.0), g = smooth_image(w, h, 3, 1.0);
  const Bytes mask = rect(w, h, 400, 420, 600, 620);
  Image f;
  for (const char* run : {"first", "second"}) {  // the first run also pays for fresh memory
    const auto t0 = std::chrono::steady_clock::now();
    f = poisson_blend(base, g, mask);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    std::cout << "[ poisson ] 1024x1024x3, 200x200 mask (40000 unknowns), " << run << " run: " << ms
              << " ms\n";
  }
  for (float v : f.pixels) ASSERT_TRUE(std::isfinite(v));
  EXPECT_EQ(f.at(10, 10, 0), base.at(10, 10, 0));
}

TEST(PoissonDilateMask, MatchesBruteForceSquareDilation) {
  const int w = 37, h = 23;
  std::mt19937 rng(11);
  std::bernoulli_distribution bit(0.04);
  Bytes mask(static_cast<size_t>(w) * h);
  for (auto& b : mask) b = bit(rng) ? 7 : 0;
  mask[0] = 1;
  mask.back() = 255;
  for (int r : {0, 1, 2, 5, 40}) {
    const Bytes d = dilate_mask(mask, w, h, r);
    ASSERT_EQ(d.size(), mask.size());
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        bool expect = false;
        for (int dy = -r; dy <= r && !expect; ++dy)
          for (int dx = -r; dx <= r && !expect; ++dx) expect = at(mask, w, h, x + dx, y + dy);
        ASSERT_EQ(d[static_cast<size_t>(y) * w + x], expect ? 1 : 0) << r << ": " << x << "," << y;
      }
  }
  EXPECT_THROW(dilate_mask(mask, w, h, -1), std::invalid_argument);
  EXPECT_THROW(dilate_mask(mask, w + 1, h, 1), std::invalid_argument);
  EXPECT_TRUE(dilate_mask({}, 0, 0, 3).empty());
}
