// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/texture/resample_texture.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace facesketch {

namespace {

// Bilinear lookup in row-major interleaved pixels (the arithmetic of sample_bilinear; C > 0 fixes
// the channel count at compile time, C == 0 takes it from `channels`).
template <int C>
inline void sample(const float* px, int width, int height, int channels, double u, double v,
                   float* out) {
  const int nc = C > 0 ? C : channels;
  const double x = std::clamp(u * width - 0.5, 0.0, width - 1.0);
  const double y = std::clamp((1.0 - v) * height - 0.5, 0.0, height - 1.0);
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  const int x1 = std::min(x0 + 1, width - 1), y1 = std::min(y0 + 1, height - 1);
  const double fx = x - x0, fy = y - y0;
  const float* p00 = px + (static_cast<size_t>(y0) * width + x0) * nc;
  const float* p10 = px + (static_cast<size_t>(y0) * width + x1) * nc;
  const float* p01 = px + (static_cast<size_t>(y1) * width + x0) * nc;
  const float* p11 = px + (static_cast<size_t>(y1) * width + x1) * nc;
  for (int c = 0; c < nc; ++c) {
    const double top = p00[c] * (1 - fx) + p10[c] * fx;
    const double bot = p01[c] * (1 - fx) + p11[c] * fx;
    out[c] = static_cast<float>(top * (1 - fy) + bot * fy);
  }
}

template <int C>
void resample(const float* source, int sw, int sh, int channels, const std::vector<double>& corner,
              const UvRaster& target, float background, float* out) {
  const int nc = C > 0 ? C : channels;
  const int ntri = static_cast<int>(corner.size() / 6);
  const size_t n = static_cast<size_t>(target.width) * target.height;
  for (size_t i = 0; i < n; ++i) {
    float* o = out + i * nc;
    const int t = target.triangle[i];
    if (t < 0) {
      for (int c = 0; c < nc; ++c) o[c] = background;
      continue;
    }
    if (t >= ntri) throw std::invalid_argument("resample_texture: raster triangle out of range");
    const double* q = &corner[6 * static_cast<size_t>(t)];
    const float* w = &target.barycentric[3 * i];
    double u = 0.0, v = 0.0;
    for (int k = 0; k < 3; ++k) {
      const double wk = w[k];
      u += wk * q[2 * k];
      v += wk * q[2 * k + 1];
    }
    sample<C>(source, sw, sh, nc, u, v, o);
  }
}

#if defined(__SSE2__)
// Three channels with SSE2: (u, v), and channels 0 and 1, share the two lanes of a register.
// Each lane does the IEEE operations of the scalar code in the same order (SSE2 has no fused
// multiply-add), so the result is bit-identical to resample<3>; it just takes fewer instructions.
void resample3_sse2(const float* source, int sw, int sh, const std::vector<double>& corner,
                    const UvRaster& target, float background, float* out) {
  const int ntri = static_cast<int>(corner.size() / 6);
  const size_t n = static_cast<size_t>(target.width) * target.height;
  const auto pair = [](const float* p) {  // two floats, as doubles
    return _mm_cvtps_pd(_mm_castsi128_ps(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p))));
  };
  for (size_t i = 0; i < n; ++i) {
    float* o = out + i * 3;
    const int t = target.triangle[i];
    if (t < 0) {
      o[0] = o[1] = o[2] = background;
      continue;
    }
    if (t >= ntri) throw std::invalid_argument("resample_texture: raster triangle out of range");
    const double* q = &corner[6 * static_cast<size_t>(t)];
    const float* w = &target.barycentric[3 * i];
    __m128d uv = _mm_setzero_pd();  // (u, v) = 0 + w0·q0 + w1·q1 + w2·q2, in that order
    uv = _mm_add_pd(uv, _mm_mul_pd(_mm_set1_pd(w[0]), _mm_loadu_pd(q)));
    uv = _mm_add_pd(uv, _mm_mul_pd(_mm_set1_pd(w[1]), _mm_loadu_pd(q + 2)));
    uv = _mm_add_pd(uv, _mm_mul_pd(_mm_set1_pd(w[2]), _mm_loadu_pd(q + 4)));
    const double u = _mm_cvtsd_f64(uv), v = _mm_cvtsd_f64(_mm_unpackhi_pd(uv, uv));
    const double x = std::clamp(u * sw - 0.5, 0.0, sw - 1.0);
    const double y = std::clamp((1.0 - v) * sh - 0.5, 0.0, sh - 1.0);
    const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
    const int x1 = std::min(x0 + 1, sw - 1), y1 = std::min(y0 + 1, sh - 1);
    const double fx = x - x0, fy = y - y0;
    const float* p00 = source + (static_cast<size_t>(y0) * sw + x0) * 3;
    const float* p10 = source + (static_cast<size_t>(y0) * sw + x1) * 3;
    const float* p01 = source + (static_cast<size_t>(y1) * sw + x0) * 3;
    const float* p11 = source + (static_cast<size_t>(y1) * sw + x1) * 3;
    const __m128d ax = _mm_set1_pd(1 - fx), bx = _mm_set1_pd(fx);
    const __m128d ay = _mm_set1_pd(1 - fy), by = _mm_set1_pd(fy);
    const __m128d top = _mm_add_pd(_mm_mul_pd(pair(p00), ax), _mm_mul_pd(pair(p10), bx));
    const __m128d bot = _mm_add_pd(_mm_mul_pd(pair(p01), ax), _mm_mul_pd(pair(p11), bx));
    const __m128 r = _mm_cvtpd_ps(_mm_add_pd(_mm_mul_pd(top, ay), _mm_mul_pd(bot, by)));
    _mm_storel_epi64(reinterpret_cast<__m128i*>(o), _mm_castps_si128(r));
    const double top2 = p00[2] * (1 - fx) + p10[2] * fx;
    const double bot2 = p01[2] * (1 - fx) + p11[2] * fx;
    o[2] = static_cast<float>(top2 * (1 - fy) + bot2 * fy);
  }
}
#endif

}  // namespace

void sample_bilinear(const Image& img, double u, double v, float* out) {
  sample<0>(img.pixels.data(), img.width, img.height, img.channels, u, v, out);
}

void resample_texture_into(const float* source, int source_width, int source_height, int channels,
                           const Eigen::Ref<const MatrixXdR>& source_uv,
                           const Eigen::Ref<const MatrixXiR>& triangles, const UvRaster& target,
                           float background, float* out) {
  if (source == nullptr || source_width <= 0 || source_height <= 0 || channels <= 0)
    throw std::invalid_argument("resample_texture: empty source image");
  if (source_uv.cols() != 2 || triangles.cols() != 3)
    throw std::invalid_argument("resample_texture: uv must be #V by 2, triangles #F by 3");
  if (triangles.size() && (triangles.minCoeff() < 0 || triangles.maxCoeff() >= source_uv.rows()))
    throw std::invalid_argument("resample_texture: triangle index out of range");
  const size_t n = static_cast<size_t>(target.width) * target.height;
  if (target.width < 0 || target.height < 0 || target.triangle.size() != n ||
      target.barycentric.size() != 3 * n)
    throw std::invalid_argument("resample_texture: inconsistent raster");
  // The source UVs of every triangle's corners, contiguous.
  std::vector<double> corner(6 * static_cast<size_t>(triangles.rows()));
  for (Eigen::Index t = 0; t < triangles.rows(); ++t)
    for (int k = 0; k < 3; ++k) {
      corner[6 * t + 2 * k] = source_uv(triangles(t, k), 0);
      corner[6 * t + 2 * k + 1] = source_uv(triangles(t, k), 1);
    }
  if (channels == 3)
#if defined(__SSE2__)
    resample3_sse2(source, source_width, source_height, corner, target, background, out);
#else
    resample<3>(source, source_width, source_height, 3, corner, target, background, out);
#endif
  else
    resample<0>(source, source_width, source_height, channels, corner, target, background, out);
}

Image resample_texture(const Image& source, const Eigen::Ref<const MatrixXdR>& source_uv,
                       const Eigen::Ref<const MatrixXiR>& triangles, const UvRaster& target,
                       float background) {
  if (source.empty() || source.channels <= 0)
    throw std::invalid_argument("resample_texture: empty source image");
  if (source.pixels.size() != static_cast<size_t>(source.width) * source.height * source.channels)
    throw std::invalid_argument("resample_texture: source pixels do not match its size");
  Image out;
  out.width = target.width;
  out.height = target.height;
  out.channels = source.channels;
  assign_texels(
      out.pixels,
      static_cast<size_t>(std::max(target.width, 0)) * std::max(target.height, 0) * source.channels,
      background);
  resample_texture_into(source.pixels.data(), source.width, source.height, source.channels,
                        source_uv, triangles, target, background, out.pixels.data());
  return out;
}

}  // namespace facesketch
