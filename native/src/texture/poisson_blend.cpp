// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/texture/poisson_blend.h"

#include <Eigen/Core>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>

#include "facesketch/error.h"
#include "facesketch/texture/rasterize_uv.h"

namespace facesketch {

namespace {

// Weight of the (f_p − g_p)² term that makes components without a Dirichlet neighbour regular.
constexpr double kIsolatedWeight = 1e-8;

using SparseMatrix = Eigen::SparseMatrix<double, Eigen::ColMajor, int>;
using Permutation = Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int>;
using Rows = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

void check_image(const Image& img, const char* name) {
  if (img.width < 0 || img.height < 0 || (!img.empty() && img.channels <= 0))
    throw std::invalid_argument(std::string("poisson_blend: ") + name + " has invalid dimensions");
  if (img.pixels.size() != static_cast<size_t>(img.width) * img.height * std::max(img.channels, 0))
    throw std::invalid_argument(std::string("poisson_blend: ") + name +
                                " pixels do not match width·height·channels");
}

void check_finite(float v) {
  if (!std::isfinite(v))
    throw std::invalid_argument("poisson_blend: non-finite value in a texel the solve reads");
}

// x ← L⁻¹ x, x ← D⁻¹ x, x ← L⁻ᵀ x for the unit lower L (strictly lower entries stored by
// column) and diagonal D of a SimplicialLDLT, on all channels of the row-major n by nc x at once.
// Per channel the operations and their order are exactly those of Eigen's sparse triangular
// solves in SimplicialLDLT::solve (one column at a time), so the result is bit-identical; only the
// traversal of L is shared by the channels.
void ldlt_solve_in_place(const SparseMatrix& L, const Eigen::VectorXd& D, Rows& x) {
  const int n = static_cast<int>(L.cols()), nc = static_cast<int>(x.cols());
  double* X = x.data();
  std::vector<double> t(nc);
  for (int i = 0; i < n; ++i) {
    std::copy(X + static_cast<size_t>(i) * nc, X + static_cast<size_t>(i + 1) * nc, t.begin());
    for (SparseMatrix::InnerIterator it(L, i); it; ++it) {
      if (it.index() <= i) continue;
      double* xk = X + static_cast<size_t>(it.index()) * nc;
      for (int c = 0; c < nc; ++c)
        if (t[c] != 0.0) xk[c] -= t[c] * it.value();  // as Eigen: a zero entry updates nothing
    }
  }
  for (int i = 0; i < n; ++i) {
    const double inv = 1.0 / D[i];
    for (int c = 0; c < nc; ++c)
      X[static_cast<size_t>(i) * nc + c] = inv * X[static_cast<size_t>(i) * nc + c];
  }
  for (int i = n - 1; i >= 0; --i) {
    double* xi = X + static_cast<size_t>(i) * nc;
    std::copy(xi, xi + nc, t.begin());
    for (SparseMatrix::InnerIterator it(L, i); it; ++it) {
      if (it.index() <= i) continue;
      const double* xk = X + static_cast<size_t>(it.index()) * nc;
      for (int c = 0; c < nc; ++c) t[c] -= it.value() * xk[c];
    }
    std::copy(t.begin(), t.end(), xi);
  }
}

// What one solve allocates, kept per thread so the next solve (a texture blends four regions)
// reuses memory that is already mapped instead of faulting fresh pages; released after a system
// of more than kKeepUnknowns unknowns or a bounding box of more than kKeepBox texels, so a big
// texture does not pin its factor (at 1024² a region has about 25,000 unknowns).
struct Workspace {
  std::vector<int> index, px, py, component, stack;
  std::vector<char> has_dirichlet;
  std::vector<int> outer, inner;  // the lower triangle, compressed by column
  std::vector<double> values;
  SparseMatrix upper;
  Eigen::MatrixXd rhs;
  Rows x, solution;
  Eigen::SimplicialLDLT<SparseMatrix, Eigen::Upper, Eigen::NaturalOrdering<int>> ldlt;
};
constexpr size_t kKeepUnknowns = size_t{1} << 16, kKeepBox = size_t{1} << 21;

void solve(const float* base, const float* guidance, int w, int h, int nc,
           const unsigned char* mask, const unsigned char* valid, float* out, Workspace& ws) {
  const auto is_valid = [&](int x, int y) {
    return x >= 0 && y >= 0 && x < w && y < h &&
           (valid == nullptr || valid[static_cast<size_t>(y) * w + x] != 0);
  };
  const auto at = [&](const float* img, int x, int y, int c) {
    return img[(static_cast<size_t>(y) * w + x) * nc + c];
  };

  // Bounding box of Ω = mask ∧ valid.
  int x0 = w, y0 = h, x1 = -1, y1 = -1;
  for (int y = 0; y < h; ++y) {
    const unsigned char* m = mask + static_cast<size_t>(y) * w;
    const unsigned char* v = valid ? valid + static_cast<size_t>(y) * w : nullptr;
    int first = -1, last = -1;
    for (int x = 0; x < w; ++x)
      if (m[x] != 0 && (v == nullptr || v[x] != 0)) {
        if (first < 0) first = x;
        last = x;
      }
    if (first < 0) continue;
    x0 = std::min(x0, first), x1 = std::max(x1, last);
    y0 = std::min(y0, y), y1 = y;
  }
  if (x1 < 0) return;
  const int bw = x1 - x0 + 1, bh = y1 - y0 + 1;

  // Unknown indices in raster order within the bounding box (−1 outside Ω).
  std::vector<int>& index = ws.index;
  std::vector<int>&px = ws.px, &py = ws.py;
  index.assign(static_cast<size_t>(bw) * bh, -1);
  px.clear();
  py.clear();
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x) {
      const size_t i = static_cast<size_t>(y) * w + x;
      if (mask[i] != 0 && (valid == nullptr || valid[i] != 0)) {
        index[static_cast<size_t>(y - y0) * bw + (x - x0)] = static_cast<int>(px.size());
        px.push_back(x);
        py.push_back(y);
      }
    }
  const int n = static_cast<int>(px.size());
  const auto unknown = [&](int x, int y) {  // index of (x, y) if in Ω, else −1
    if (x < x0 || x > x1 || y < y0 || y > y1) return -1;
    return index[static_cast<size_t>(y - y0) * bw + (x - x0)];
  };
  static constexpr int kDx[4] = {1, -1, 0, 0}, kDy[4] = {0, 0, 1, -1};

  // Every value the system reads must be finite: the guidance on Ω and its valid neighbours, the
  // base on the Dirichlet neighbours. If the base also equals the guidance on every Dirichlet
  // neighbour, f = g satisfies every equation (and the isolated components' f = g), so the
  // unique solution is the guidance itself: no system to solve.
  bool guidance_is_solution = true;
  for (int p = 0; p < n; ++p) {
    const int x = px[p], y = py[p];
    for (int c = 0; c < nc; ++c) check_finite(at(guidance, x, y, c));
    for (int k = 0; k < 4; ++k) {
      const int qx = x + kDx[k], qy = y + kDy[k];
      if (!is_valid(qx, qy)) continue;
      const bool dirichlet = unknown(qx, qy) < 0;
      for (int c = 0; c < nc; ++c) {
        const float gq = at(guidance, qx, qy, c);
        check_finite(gq);
        if (dirichlet) {
          const float fq = at(base, qx, qy, c);
          check_finite(fq);
          guidance_is_solution = guidance_is_solution && fq == gq;
        }
      }
    }
  }
  if (guidance_is_solution) {
    for (int p = 0; p < n; ++p)
      for (int c = 0; c < nc; ++c)
        out[(static_cast<size_t>(py[p]) * w + px[p]) * nc + c] = at(guidance, px[p], py[p], c);
    return;
  }

  // Connected components of Ω (4-neighbours) and whether each touches a Dirichlet texel.
  std::vector<int>& component = ws.component;
  std::vector<char>& has_dirichlet = ws.has_dirichlet;
  std::vector<int>& stack = ws.stack;
  component.assign(n, -1);
  has_dirichlet.clear();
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

  // Normal equations: Σ_{q ∈ N(p)} (f_p − f_q) = Σ_{q ∈ N(p)} (g_p − g_q), f_q = base_q off Ω.
  // The lower triangle, built column by column (rows p, then its right and lower neighbours in Ω:
  // sorted, as setFromTriplets would leave them).
  std::vector<int>&outer = ws.outer, &inner = ws.inner;
  std::vector<double>& values = ws.values;
  outer.resize(static_cast<size_t>(n) + 1);
  inner.clear();
  values.clear();
  Eigen::MatrixXd& rhs = ws.rhs;
  rhs.setZero(n, nc);
  for (int p = 0; p < n; ++p) {
    const int x = px[p], y = py[p];
    const bool isolated = !has_dirichlet[component[p]];
    double diagonal = isolated ? kIsolatedWeight : 0.0;
    if (isolated)
      for (int c = 0; c < nc; ++c) rhs(p, c) += kIsolatedWeight * at(guidance, x, y, c);
    int below[2], nb = 0;
    for (int k = 0; k < 4; ++k) {
      const int qx = x + kDx[k], qy = y + kDy[k];
      if (!is_valid(qx, qy)) continue;
      diagonal += 1.0;
      const int q = unknown(qx, qy);
      if (q > p) below[nb++] = q;  // right (k = 0) before lower (k = 2): ascending
      for (int c = 0; c < nc; ++c) {
        double b = static_cast<double>(at(guidance, x, y, c)) - at(guidance, qx, qy, c);
        if (q < 0) b += at(base, qx, qy, c);
        rhs(p, c) += b;
      }
    }
    outer[p] = static_cast<int>(inner.size());
    inner.push_back(p);
    values.push_back(diagonal);
    for (int k = 0; k < nb; ++k) {
      inner.push_back(below[k]);
      values.push_back(-1.0);
    }
  }
  outer[n] = static_cast<int>(inner.size());
  const Eigen::Map<const SparseMatrix> lower(n, n, outer[n], outer.data(), inner.data(),
                                             values.data());

  // The fill-reducing ordering and the factorisation SimplicialLDLT<…, Lower, AMDOrdering> would
  // make of `lower` (the same AMD input pattern, the same permuted upper triangle), without its
  // intermediate copies; then one LDLᵀ for all channels.
  Permutation pinv;
  Eigen::AMDOrdering<int>()(lower.selfadjointView<Eigen::Lower>(), pinv);
  const Permutation perm = pinv.inverse();
  SparseMatrix& upper = ws.upper;
  upper.resize(n, n);
  upper.selfadjointView<Eigen::Upper>() = lower.selfadjointView<Eigen::Lower>().twistedBy(perm);
  ws.ldlt.compute(upper);
  if (ws.ldlt.info() != Eigen::Success)
    throw Error("poisson_blend: factorisation of the " + std::to_string(n) +
                "-texel Poisson system failed");
  ws.x = perm * rhs;
  ldlt_solve_in_place(ws.ldlt.matrixL().nestedExpression(), ws.ldlt.vectorD(), ws.x);
  ws.solution = pinv * ws.x;
  if (!ws.solution.allFinite()) throw Error("poisson_blend: the Poisson solve failed");

  for (int p = 0; p < n; ++p)
    for (int c = 0; c < nc; ++c)
      out[(static_cast<size_t>(py[p]) * w + px[p]) * nc + c] =
          static_cast<float>(ws.solution(p, c));
}

}  // namespace

void poisson_blend_into(const float* base, const float* guidance, int w, int h, int nc,
                        const unsigned char* mask, const unsigned char* valid, float* out) {
  if (w < 0 || h < 0 || nc < 0) throw std::invalid_argument("poisson_blend: negative dimensions");
  const size_t texels = static_cast<size_t>(w) * h;
  if (out != base) std::copy(base, base + texels * nc, out);
  if (texels == 0 || nc == 0) return;
  thread_local std::unique_ptr<Workspace> kept;
  std::unique_ptr<Workspace> ws = kept ? std::move(kept) : std::make_unique<Workspace>();
  solve(base, guidance, w, h, nc, mask, valid, out, *ws);  // on an exception ws is released
  if (ws->px.size() <= kKeepUnknowns && ws->index.capacity() <= kKeepBox) kept = std::move(ws);
}

Image poisson_blend(const Image& base, const Image& guidance,
                    const std::vector<unsigned char>& mask,
                    const std::vector<unsigned char>& valid) {
  check_image(base, "base");
  check_image(guidance, "guidance");
  if (guidance.width != base.width || guidance.height != base.height ||
      (!base.empty() && guidance.channels != base.channels))
    throw std::invalid_argument("poisson_blend: guidance is " + std::to_string(guidance.width) +
                                "x" + std::to_string(guidance.height) + "x" +
                                std::to_string(guidance.channels) + ", base is " +
                                std::to_string(base.width) + "x" + std::to_string(base.height) +
                                "x" + std::to_string(base.channels));
  const size_t texels = static_cast<size_t>(base.width) * base.height;
  if (mask.size() != texels)
    throw std::invalid_argument("poisson_blend: mask has " + std::to_string(mask.size()) +
                                " entries, expected width·height = " + std::to_string(texels));
  if (!valid.empty() && valid.size() != texels)
    throw std::invalid_argument("poisson_blend: valid has " + std::to_string(valid.size()) +
                                " entries, expected 0 or width·height = " + std::to_string(texels));
  if (base.empty()) return base;
  Image out;  // a copy of base (huge pages advised before it is touched), solved in place
  out.width = base.width;
  out.height = base.height;
  out.channels = base.channels;
  out.pixels.reserve(base.pixels.size());
  advise_huge_pages(out.pixels.data(), base.pixels.size() * sizeof(float));
  out.pixels.assign(base.pixels.begin(), base.pixels.end());
  poisson_blend_into(out.pixels.data(), guidance.pixels.data(), base.width, base.height,
                     base.channels, mask.data(), valid.empty() ? nullptr : valid.data(),
                     out.pixels.data());
  return out;
}

std::vector<unsigned char> dilate_mask(const std::vector<unsigned char>& mask, int width,
                                       int height, int radius) {
  if (width < 0 || height < 0) throw std::invalid_argument("dilate_mask: negative dimensions");
  if (radius < 0) throw std::invalid_argument("dilate_mask: radius must be >= 0");
  if (mask.size() != static_cast<size_t>(width) * height)
    throw std::invalid_argument(
        "dilate_mask: mask has " + std::to_string(mask.size()) +
        " entries, expected width·height = " + std::to_string(static_cast<size_t>(width) * height));
  // Separable: a running count of set texels in a window of 2·radius + 1, along x then y.
  std::vector<unsigned char> rows(mask.size()), out(mask.size());
  for (int y = 0; y < height; ++y) {
    const unsigned char* in = mask.data() + static_cast<size_t>(y) * width;
    unsigned char* o = rows.data() + static_cast<size_t>(y) * width;
    int count = 0;
    for (int x = 0; x < std::min(radius, width); ++x) count += in[x] != 0;
    for (int x = 0; x < width; ++x) {
      if (x + radius < width) count += in[x + radius] != 0;
      if (x - radius - 1 >= 0) count -= in[x - radius - 1] != 0;
      o[x] = count > 0;
    }
  }
  for (int x = 0; x < width; ++x) {
    const auto in = [&](int y) { return rows[static_cast<size_t>(y) * width + x] != 0; };
    int count = 0;
    for (int y = 0; y < std::min(radius, height); ++y) count += in(y);
    for (int y = 0; y < height; ++y) {
      if (y + radius < height) count += in(y + radius);
      if (y - radius - 1 >= 0) count -= in(y - radius - 1);
      out[static_cast<size_t>(y) * width + x] = count > 0;
    }
  }
  return out;
}

}  // namespace facesketch
