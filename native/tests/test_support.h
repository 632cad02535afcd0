// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <random>

#include "facesketch/types.h"

namespace facesketch::test {

/// An n by n vertex grid on z = bump(x, y), triangulated: a small face-like open surface.
inline void grid_mesh(int n, MatrixXdR& v, MatrixXiR& f) {
  v.resize(n * n, 3);
  f.resize(2 * (n - 1) * (n - 1), 3);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      const double x = j - 0.5 * (n - 1), y = i - 0.5 * (n - 1);
      v.row(i * n + j) << x, y, 3.0 * std::exp(-(x * x + y * y) / (0.2 * n * n));
    }
  int t = 0;
  for (int i = 0; i + 1 < n; ++i)
    for (int j = 0; j + 1 < n; ++j) {
      const int a = i * n + j, b = a + 1, c = a + n, d = c + 1;
      f.row(t++) << a, b, d;
      f.row(t++) << a, d, c;
    }
}

inline MatrixXdR random_matrix(int rows, int cols, std::uint64_t seed, double scale = 1.0) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, scale);
  MatrixXdR m(rows, cols);
  for (int i = 0; i < m.size(); ++i) m.data()[i] = n(rng);
  return m;
}

}  // namespace facesketch::test
