// SPDX-License-Identifier: GPL-3.0-or-later
// Writes the seed corpora of the fuzz targets (native/fuzz/corpus/<target>/): small valid model
// files made in code (never the real 43 MB model), hand-made edge cases, PNG scanline streams of
// every filter type and bit depth, and line drawings as float arrays. Deterministic.
//   make_fuzz_corpus OUT_DIR        (tools/fuzz.sh --update-corpus runs it on native/fuzz/corpus)
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

#include "archive_bytes.h"
#include "facesketch/io/array_archive.h"
#include "facesketch/io/png_filter.h"
#include "facesketch/model/build_statistical_model.h"
#include "facesketch/model/statistical_model.h"
#include "fuzz_inputs.h"
#include "test_models.h"

using namespace facesketch;
namespace fs = std::filesystem;

namespace {

void write(const fs::path& p, const fuzz::Bytes& b) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
  if (!out) throw std::runtime_error("cannot write " + p.string());
}

fuzz::Bytes read(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return fuzz::Bytes(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

/// The smallest model that has every section: a 4x4 grid, 12 subjects (2 per group), 4
/// landmarks in 2 regions, 3 skin tones, a 4-point detector.
StatisticalModel minimal_model(bool detector) {
  MatrixXdR v;
  MatrixXiR f;
  test::grid_mesh(4, v, f);
  const int n = 12;
  TrainingSet t;
  t.triangles = f;
  t.uv = (v.leftCols(2).array() + 2.0) / 4.0;
  const MatrixXdR c = test::random_matrix(n, 3, 5, 0.3);
  t.vertices.resize(n, 3 * v.rows());
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < v.rows(); ++k) {
      t.vertices(i, 3 * k) = v(k, 0) * (1 + 0.1 * c(i, 0));
      t.vertices(i, 3 * k + 1) = v(k, 1);
      t.vertices(i, 3 * k + 2) = v(k, 2) + c(i, 1) * std::cos(v(k, 0)) + c(i, 2) * v(k, 1);
    }
  t.landmark_vertices = {0, 3, 12, 15};
  t.landmark_names = {"a0", "a1", "b0", "b1"};
  t.regions = {{"a", {0, 1}}, {"b", {2, 3}}};
  for (int i = 0; i < n; ++i) {
    t.gender.push_back(i % 2);
    t.ethnicity.push_back((i / 2) % 3);
  }
  t.age = Eigen::VectorXd::LinSpaced(n, 20, 70);
  t.tones = test::random_matrix(n, 3, 6, 0.05);
  t.tones.array() += 0.5;
  BuildOptions o;
  o.min_group_size = 2;
  o.skin_tone.num_components = 3;
  StatisticalModel m = build_statistical_model(t, o);
  m.metadata_json = "{}";
  if (detector) m.detector = test::synthetic_detector(4);
  return m;
}

// (No .fsm extension: the repository ignores *.fsm, built models.)
void model_corpus(const fs::path& dir) {
  fs::create_directories(dir);
  save_statistical_model(minimal_model(true), (dir / "minimal_with_detector").string());
  save_statistical_model(minimal_model(false), (dir / "minimal").string());
  ArrayArchive empty;
  empty.save((dir / "empty_archive").string(), StatisticalModel::kKind,
             StatisticalModel::kFormatVersion);
  // the crashes, each one field of the minimal model (checksums valid)
  auto variant = [&](const std::string& name, auto change) {
    ArrayArchive a = ArrayArchive::load((dir / "minimal_with_detector").string(),
                                        StatisticalModel::kKind, StatisticalModel::kFormatVersion);
    change(a);
    a.save((dir / name).string(), StatisticalModel::kKind, StatisticalModel::kFormatVersion);
  };
  variant("total_variance_0x0",
          [](ArrayArchive& a) { a.put("landmark_pca.total_variance", MatrixXdR(0, 0)); });
  variant("box_aspect_0x0", [](ArrayArchive& a) { a.put("detector.box_aspect", MatrixXdR(0, 0)); });
  variant("neighbour_84", [](ArrayArchive& a) {
    MatrixXiR nb = a.int_matrix("detector.neighbours");
    nb(1, 1) = 84;
    a.put("detector.neighbours", nb);
  });
  variant("likelihood_1_tone", [](ArrayArchive& a) {
    a.put("skin_tones.likelihood", MatrixXdR(a.matrix("skin_tones.likelihood").leftCols(1)));
  });
  // regression (test_fuzz_regressions.cpp): a shape component entry of 8.8e199
  variant("regression_shape_component_1e200", [](ArrayArchive& a) {
    MatrixXdR c = a.matrix("detector.shape.components");
    c(0, 4) = 8.79345e199;
    a.put("detector.shape.components", c);
  });
  // the 62-byte file: a byte string of 2^40 bytes declared with cols = 0
  fuzz::Bytes b62 = read(dir / "empty_archive");
  b62.resize(b62.size() - 16);  // drop the entry count and the checksum
  auto u32 = [&](std::uint32_t x) {
    b62.insert(b62.end(), (unsigned char*)&x, (unsigned char*)&x + 4);
  };
  auto u64 = [&](std::uint64_t x) {
    b62.insert(b62.end(), (unsigned char*)&x, (unsigned char*)&x + 8);
  };
  u64(1);
  u32(1);
  b62.push_back('x');
  b62.push_back(3);
  u64(1ULL << 40);
  u64(0);
  write(dir / "bytes_cols_0", b62);
}

void png_corpus(const fs::path& dir) {
  fs::create_directories(dir);
  std::mt19937 rng(3);
  int k = 0;
  const int bpps[] = {1, 2, 4, 8, 16, 24, 32, 48, 64};
  for (int bi = 0; bi < 9; ++bi)
    for (int filter = 0; filter < 5; ++filter) {
      const int w = 1 + static_cast<int>(rng() % 9), h = 1 + static_cast<int>(rng() % 4);
      const std::size_t rb = png_row_bytes(w, bpps[bi]);
      std::vector<std::uint8_t> rows(rb * h);
      for (auto& x : rows) x = static_cast<std::uint8_t>(rng() % 4 == 0 ? rng() : 128);
      const auto stream =
          png_filter(rows.data(), h, rb, bpps[bi] < 8 ? 1 : bpps[bi] / 8,
                     static_cast<PngFilter>(filter), static_cast<PngFilter>((filter + 1) % 5));
      fuzz::Bytes b = {static_cast<unsigned char>((w - 1) & 255),
                       static_cast<unsigned char>((w - 1) >> 8),
                       static_cast<unsigned char>(h - 1),
                       static_cast<unsigned char>(bi),
                       0,
                       static_cast<unsigned char>(filter)};
      b.insert(b.end(), stream.begin(), stream.end());
      write(dir / ("filtered_" + std::to_string(k++)), b);
    }
  write(dir / "bad_filter_type", {3, 0, 0, 3, 0, 0, 7, 1, 2, 3, 4});
  write(dir / "size_mismatch", {3, 0, 5, 4, 1, 0, 1, 1, 2, 3});
  write(dir / "invalid_bpp", {3, 0, 0, 10, 0, 0, 0, 0, 0});
}

/// A closed ellipse like the synthetic detector's mean shape, 2 px lines on white paper.
Image drawing(int w, int h, int channels, bool alpha_ink = false) {
  Image img(w, h, channels, 1.0f);
  if (channels == 2 || channels == 4)
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) img.at(x, y, channels - 1) = alpha_ink ? 0.0f : 1.0f;
  const double cx = 0.5 * w, cy = 0.5 * h, rx = 0.3 * w, ry = 0.36 * h;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double dx = (x + 0.5 - cx) / rx, dy = (y + 0.5 - cy) / ry;
      const double d = std::abs(std::sqrt(dx * dx + dy * dy) - 1.0) * std::min(rx, ry);
      const bool eye = std::hypot(x + 0.5 - cx + 0.12 * w, y + 0.5 - cy + 0.1 * h) < 0.05 * w ||
                       std::hypot(x + 0.5 - cx - 0.12 * w, y + 0.5 - cy + 0.1 * h) < 0.05 * w;
      if (d < 1.0 || eye) {
        for (int c = 0; c < std::min(channels, 3); ++c) img.at(x, y, c) = 0.0f;
        if (channels == 2 || channels == 4) img.at(x, y, channels - 1) = 1.0f;
      }
    }
  return img;
}

void image_corpus(const fs::path& dir) {
  fs::create_directories(dir);
  write(dir / "gray_72", fuzz::encode_image(drawing(72, 72, 1), 0, 0));
  write(dir / "rgb_64", fuzz::encode_image(drawing(64, 64, 3), 0, 0));
  write(dir / "gray_alpha_64", fuzz::encode_image(drawing(64, 64, 2), 0, 0));
  // initial points: the first 48 floats (times the width) are the 24 points
  Image init = drawing(70, 70, 1);
  for (int i = 0; i < 24; ++i) {
    const double a = 2 * M_PI * i / 24;
    init.pixels[2 * i] = static_cast<float>(0.5 + 0.3 * std::cos(a));
    init.pixels[2 * i + 1] = static_cast<float>(0.5 + 0.36 * std::sin(a));
  }
  write(dir / "initial_points_70", fuzz::encode_image(init, fuzz::kInitialPoints, ~0ULL));
  // regressions (test_fuzz_regressions.cpp): initial points 1e30 image widths away (the frame's
  // footprint overflowed an int in canonical_pyramid), and initial points all at one place
  Image far = drawing(70, 70, 1), same = drawing(70, 70, 1);
  for (int i = 0; i < 48; ++i) {
    far.pixels[i] = i % 2 ? 0.5f : 1e30f;
    same.pixels[i] = 0.5f;
  }
  write(dir / "regression_far_initial_points",
        fuzz::encode_image(far, fuzz::kInitialPoints, ~0ULL));
  write(dir / "regression_same_initial_points",
        fuzz::encode_image(same, fuzz::kInitialPoints, ~0ULL));
  write(dir / "blank_100", fuzz::encode_image(Image(100, 100, 1, 1.0f), 0, 0));
  Image nan(64, 64, 3, std::nanf(""));
  write(dir / "nan_64", fuzz::encode_image(nan, 0, 0));
  fuzz::Bytes stripes = fuzz::encode_image(Image(2, 1, 1, 0.0f), 0, 0);
  stripes[0] = 199;  // 200 x 150 pixels cycling through 0, 0, 1, 1, 1
  stripes[1] = 149;
  const float more[3] = {1.0f, 1.0f, 1.0f};
  stripes.insert(stripes.end(), (const unsigned char*)more, (const unsigned char*)more + 12);
  write(dir / "stripes_200x150", stripes);
  write(dir / "tiny_wrong_count",
        fuzz::encode_image(drawing(20, 20, 1), fuzz::kWrongPixelCount, 0));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: make_fuzz_corpus OUT_DIR\n";
    return 2;
  }
  try {
    const fs::path out = argv[1];
    model_corpus(out / "fuzz_model_loader");
    png_corpus(out / "fuzz_png_unfilter");
    image_corpus(out / "fuzz_detector_image");
  } catch (const std::exception& e) {
    std::cerr << "make_fuzz_corpus: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
