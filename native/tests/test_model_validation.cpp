// SPDX-License-Identifier: GPL-3.0-or-later
// Validation of model files from elsewhere: a valid synthetic model, one thing corrupted per
// case, saved with a correct checksum (anyone can recompute it), must fail to load with a
// facesketch::Error naming the file and the section; random single-field corruptions must
// never crash; models that are invalid in memory are never saved.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "archive_bytes.h"
#include "facesketch/error.h"
#include "facesketch/io/array_archive.h"
#include "facesketch/landmarks/landmark_detector.h"
#include "facesketch/model/model_validation.h"
#include "facesketch/model/statistical_model.h"
#include "test_models.h"

using namespace facesketch;

namespace {

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("facesketch_validation_" + name)).string();
}

/// The synthetic model with a detector, saved once.
const std::string& valid_file() {
  static const std::string path = [] {
    const std::string p = temp_path("valid.fsm");
    save_statistical_model(test::synthetic_model(), p);
    return p;
  }();
  return path;
}

ArrayArchive valid_archive() {
  return ArrayArchive::load(valid_file(), StatisticalModel::kKind,
                            StatisticalModel::kFormatVersion);
}

test::Bytes read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return test::Bytes(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void write_bytes(const std::string& path, const test::Bytes& b) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

std::vector<std::string> lines(const std::string& s) {
  std::vector<std::string> out;
  size_t a = 0;
  while (a <= s.size()) {
    const size_t b = s.find('\n', a);
    out.push_back(s.substr(a, b == std::string::npos ? std::string::npos : b - a));
    if (b == std::string::npos) break;
    a = b + 1;
  }
  return out;
}

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? "\n" : "") + v[i];
  return s;
}

MatrixXdR doubles(const ArrayArchive& a, const std::string& n) { return a.matrix(n); }
MatrixXiR ints(const ArrayArchive& a, const std::string& n) { return a.int_matrix(n); }

struct Corruption {
  std::string name;
  std::function<void(ArrayArchive&)> apply;
  std::string section;   ///< "" when the message need not name a section (a missing entry)
  std::string fragment;  ///< part of the expected message
};

const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();

std::vector<Corruption> corruptions() {
  using A = ArrayArchive;
  auto set_d = [](std::string e, int r, int c, double v) {
    return [=](A& a) {
      MatrixXdR m = doubles(a, e);
      m(r, c) = v;
      a.put(e, m);
    };
  };
  auto set_i = [](std::string e, int r, int c, int v) {
    return [=](A& a) {
      MatrixXiR m = ints(a, e);
      m(r, c) = v;
      a.put(e, m);
    };
  };
  auto empty_d = [](std::string e) { return [=](A& a) { a.put(e, MatrixXdR(0, 0)); }; };
  // a PCA of another dimension: mean and components lose their last column
  auto narrower_pca = [](std::string p) {
    return [=](A& a) {
      const MatrixXdR mean = doubles(a, p + ".mean"), comp = doubles(a, p + ".components");
      a.put(p + ".mean", MatrixXdR(mean.leftCols(mean.cols() - 1)));
      a.put(p + ".components", MatrixXdR(comp.leftCols(comp.cols() - 1)));
    };
  };
  return {
      // the issue's crashes: 0x0 scalars
      {"pca total variance 0x0", empty_d("landmark_pca.total_variance"), "landmark_pca",
       "total_variance is 0x0 (expected 1x1)"},
      {"detector box aspect 0x0", empty_d("detector.box_aspect"), "detector",
       "box_aspect is 0x0 (expected 1x1)"},
      {"detector shape total variance 0x0", empty_d("detector.shape.total_variance"),
       "detector.shape", "total_variance is 0x0 (expected 1x1)"},
      // the issue's out-of-range indices
      {"region landmark 5000", set_i("region.0.landmarks", 0, 0, 5000), "region.0",
       "landmark 0 of 'left' is 5000 (expected 0..8)"},
      {"deformation subject 100001", set_i("deformation.0.subjects", 0, 3, 100001), "deformation.0",
       "is 100001 (expected 0..23)"},
      {"detector neighbour 84", set_i("detector.neighbours", 4, 1, 84), "detector",
       "neighbour 1 of landmark 4 is 84 (expected 0..8)"},
      {"detector neighbour -1", set_i("detector.neighbours", 0, 0, -1), "detector",
       "neighbour 0 of landmark 0 is -1"},
      {"3-tone likelihood for 10 tones",
       [](A& a) {
         a.put("skin_tones.likelihood", MatrixXdR(doubles(a, "skin_tones.likelihood").leftCols(3)));
       },
       "skin_tones", "likelihood is 24x3 (expected 24x10"},
      // template
      {"triangle index", set_i("template.triangles", 5, 2, 49), "template",
       "triangle 5 vertex 2 is 49 (expected 0..48)"},
      {"vertex NaN", set_d("template.mean_vertices", 3, 1, kNaN), "template",
       "mean_vertices has a non-finite value at (3, 1)"},
      {"uv rows",
       [](A& a) { a.put("template.uv", MatrixXdR(doubles(a, "template.uv").topRows(48))); },
       "template", "uv is 48x2 (expected 49x2"},
      {"uv far outside the texture", set_d("template.uv", 7, 0, 1e300), "template",
       "uv of vertex 7 is"},
      {"vertices 2 columns",
       [](A& a) {
         a.put("template.mean_vertices",
               MatrixXdR(doubles(a, "template.mean_vertices").leftCols(2)));
       },
       "template", "mean_vertices is 49x2 (expected 49x3)"},
      // landmarks
      {"landmark vertex", set_i("landmarks.vertices", 0, 2, -4), "landmarks",
       "vertex of landmark 2 is -4"},
      {"landmark names",
       [](A& a) {
         auto n = lines(a.string("landmarks.names"));
         n.pop_back();
         a.put_string("landmarks.names", join(n));
       },
       "landmarks", "names has 8 values (expected 9"},
      // subjects
      {"gender 2", set_i("subjects.gender", 0, 0, 2), "subjects", "gender of subject 0 is 2"},
      {"ethnicity -1", set_i("subjects.ethnicity", 0, 7, -1), "subjects",
       "ethnicity of subject 7 is -1"},
      {"age count",
       [](A& a) { a.put("subjects.age", MatrixXdR(doubles(a, "subjects.age").leftCols(23))); },
       "subjects", "age has 23 values (expected 24"},
      {"tone inf", set_d("subjects.tones", 2, 0, kInf), "subjects",
       "tones has a non-finite value at (2, 0)"},
      {"subject landmarks columns",
       [](A& a) {
         a.put("subjects.landmarks", MatrixXdR(doubles(a, "subjects.landmarks").leftCols(26)));
       },
       "subjects", "landmarks is 24x26 (expected 24x27"},
      // landmark_pca
      {"pca dimension", narrower_pca("landmark_pca"), "landmark_pca",
       "mean has 26 values (expected 27)"},
      {"pca extra component",
       [](A& a) {
         MatrixXdR c = doubles(a, "landmark_pca.components");
         c.conservativeResize(c.rows() + 1, Eigen::NoChange);
         c.row(c.rows() - 1).setZero();
         a.put("landmark_pca.components", c);
       },
       "landmark_pca", "components is"},
      {"pca component norm", set_d("landmark_pca.components", 1, 3, 1e6), "landmark_pca",
       "component 1 has norm"},
      {"pca negative variance", set_d("landmark_pca.variances", 0, 1, -1.0), "landmark_pca",
       "variance 1 is -1"},
      {"pca total NaN", set_d("landmark_pca.total_variance", 0, 0, kNaN), "landmark_pca",
       "total_variance is nan"},
      {"pca variances above total", set_d("landmark_pca.total_variance", 0, 0, 1e-6),
       "landmark_pca", "more than total_variance"},
      {"pca mean 2 rows",
       [](A& a) {
         const MatrixXdR m = doubles(a, "landmark_pca.mean");
         a.put("landmark_pca.mean", MatrixXdR(Eigen::Map<const MatrixXdR>(m.data(), 3, 9)));
       },
       "landmark_pca", "mean is 3x9 (expected 1xN)"},
      // regions
      {"region names twice", [](A& a) { a.put_string("regions.names", "left\nleft\nright"); },
       "regions", "region 'left' is listed twice"},
      {"region pca dimension", narrower_pca("region.1.pca"), "region.1.pca",
       "mean has 8 values (expected 9)"},
      {"region empty", [](A& a) { a.put("region.2.landmarks", MatrixXiR(1, 0)); }, "region.2",
       "landmarks is empty"},
      // vertex_pca
      {"vertex pca extra variance",
       [](A& a) {
         MatrixXdR v = doubles(a, "vertex_pca.variances");
         v.conservativeResize(1, v.cols() + 1);
         v(0, v.cols() - 1) = 0.0;
         a.put("vertex_pca.variances", v);
       },
       "vertex_pca", "components is"},
      // deformation
      {"group 0 not all",
       [](A& a) {
         auto g = lines(a.string("deformation.groups"));
         std::swap(g[0], g[1]);
         a.put_string("deformation.groups", join(g));
       },
       "deformation", "group 0 is 'female_european' (expected \"all\")"},
      {"unknown group",
       [](A& a) {
         auto g = lines(a.string("deformation.groups"));
         g[2] = "martian";
         a.put_string("deformation.groups", join(g));
       },
       "deformation", "group 2 is 'martian'"},
      {"subject of other labels", set_i("deformation.1.subjects", 0, 0, 1), "deformation.1",
       "subject 1 is male_european, not in group 'female_european'"},
      {"subject twice", set_i("deformation.0.subjects", 0, 1, 0), "deformation.0",
       "subject 0 is listed twice"},
      {"log rotation dimension", narrower_pca("deformation.2.log_rotation"),
       "deformation.2.log_rotation", "mean has 215 values (expected 216)"},
      {"stretch component count",
       [](A& a) {  // 4 subjects per group: at most 3 components
         const std::string p = "deformation.3.stretch";
         const MatrixXdR c = doubles(a, p + ".components");
         MatrixXdR c5 = MatrixXdR::Zero(5, c.cols());
         c5.topRows(c.rows()) = c;
         a.put(p + ".components", c5);
         a.put(p + ".variances", MatrixXdR(MatrixXdR::Constant(1, 5, 1e-9)));
       },
       "deformation.3.stretch", "5 components (expected at most 3"},
      // skin tones
      {"weights sum", set_d("skin_tones.weights", 0, 0, 0.9), "skin_tones", "the weights sum to"},
      {"covariance not SPD",
       [](A& a) {
         MatrixXdR c = doubles(a, "skin_tones.covariances");
         c(4, 0) = -1.0;
         a.put("skin_tones.covariances", c);
       },
       "skin_tones", "covariance 4 is not symmetric positive definite"},
      {"means 2 columns",
       [](A& a) {
         a.put("skin_tones.means", MatrixXdR(doubles(a, "skin_tones.means").leftCols(2)));
       },
       "skin_tones", "means is 10x2 (expected 10x3"},
      {"likelihood row sum", set_d("skin_tones.likelihood", 5, 0, 0.75), "skin_tones",
       "likelihood row 5 sums to"},
      {"missing means", [](A& a) { a.take_matrix("skin_tones.means"); }, "", "'skin_tones.means'"},
      // detector
      {"detector levels 9", set_i("detector.header", 0, 1, 9), "detector", "out of range"},
      {"detector blur 1e300", set_d("detector.options", 0, 1, 1e300), "detector", "out of range"},
      {"detector 3 images", set_i("detector.header", 0, 5, 3), "detector",
       "trained on 3 images (expected >= 10)"},
      {"detector version", set_i("detector.header", 0, 0, 7), "detector", "detector version 7"},
      {"detector header size",
       [](A& a) { a.put("detector.header", MatrixXiR(ints(a, "detector.header").leftCols(5))); },
       "detector", "header is 1x5 (expected 1x6)"},
      {"profile inverse rows",
       [](A& a) {
         const MatrixXdR m = doubles(a, "detector.profile_inverse.1");
         a.put("detector.profile_inverse.1", MatrixXdR(m.topRows(m.rows() - 1)));
       },
       "detector", "profile_inverse.1 is 62x7 (expected 63x7)"},
      {"ink hit rate 2", set_d("detector.ink_hit_rate", 0, 0, 2.0), "detector",
       "ink_hit_rate has a value outside [0, 1]"},
      {"pose NaN", set_d("detector.pose", 0, 0, kNaN), "detector", "is not a pose"},
      {"pose far away", set_d("detector.pose", 0, 2, 1e300), "detector", "is not a pose"},
      {"p90 zero", set_d("detector.profile_cost_p90.0", 0, 3, 0.0), "detector",
       "profile_cost_p90.0 has a value"},
      {"detector shape mean scaled",
       [](A& a) {
         a.put("detector.shape.mean", MatrixXdR(doubles(a, "detector.shape.mean") * 2.0));
       },
       "detector", "the shape mean is not centred with unit norm"},
      {"detector shape dimension", narrower_pca("detector.shape"), "detector.shape",
       "mean has 17 values (expected 18)"},
      {"detector missing pose", [](A& a) { a.take_matrix("detector.pose"); }, "detector",
       "pose is missing"},
      {"detector neighbours float",
       [](A& a) {
         const MatrixXiR nb = a.take_int_matrix("detector.neighbours");
         a.put("detector.neighbours", MatrixXdR(nb.cast<double>()));
       },
       "detector", "neighbours is not an int32 array"},
      {"detector of 8 landmarks",
       [](A& a) { put_active_shape_model(a, "detector.", test::synthetic_detector(8)); },
       "detector", "neighbours has 8 rows (expected 9: one per landmark)"},
  };
}

}  // namespace

TEST(ModelValidation, TheSyntheticModelIsValidAndRoundTrips) {
  const StatisticalModel m = load_statistical_model(valid_file());
  EXPECT_NO_THROW(validate_statistical_model(m));
  EXPECT_EQ(m.deformation.size(), 7u);
  EXPECT_EQ(m.detector.num_landmarks(), 9);
  EXPECT_NO_THROW(LandmarkDetector{m.detector});
}

TEST(ModelValidation, EachCorruptedSectionFailsToLoadNamingFileAndSection) {
  const std::string path = temp_path("corrupted.fsm");
  for (const Corruption& c : corruptions()) {
    ArrayArchive a = valid_archive();
    c.apply(a);
    a.save(path, StatisticalModel::kKind, StatisticalModel::kFormatVersion);  // valid checksum
    try {
      load_statistical_model(path);
      ADD_FAILURE() << c.name << ": loaded";
    } catch (const Error& e) {
      const std::string what = e.what();
      EXPECT_EQ(what.rfind(path + ": ", 0), 0u) << c.name << ": " << what;
      if (!c.section.empty()) {
        EXPECT_NE(what.find("section " + c.section + ": "), std::string::npos)
            << c.name << ": " << what;
      }
      EXPECT_NE(what.find(c.fragment), std::string::npos) << c.name << ": " << what;
    } catch (const std::exception& e) {
      ADD_FAILURE() << c.name << ": not a facesketch::Error: " << e.what();
    }
  }
  std::remove(path.c_str());
}

TEST(ModelValidation, TheIssueMessageFormat) {
  ArrayArchive a = valid_archive();
  a.put("landmark_pca.total_variance", MatrixXdR(0, 0));
  const std::string path = temp_path("issue.fsm");
  a.save(path, StatisticalModel::kKind, StatisticalModel::kFormatVersion);
  try {
    load_statistical_model(path);
    ADD_FAILURE() << "loaded";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()),
              path + ": section landmark_pca: total_variance is 0x0 (expected 1x1)");
  }
  std::remove(path.c_str());
}

TEST(ModelValidation, InvalidModelsInMemoryAreNotSaved) {
  StatisticalModel m = test::synthetic_model();
  const std::string path = temp_path("not_saved.fsm");
  m.regions[1].landmarks[0] = 5000;
  try {
    save_statistical_model(m, path);
    ADD_FAILURE() << "saved";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("section region.1: landmark 0 of 'middle' is 5000"),
              std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(std::filesystem::exists(path));
  m = test::synthetic_model();
  m.skin_tone_likelihood = MatrixXdR(m.skin_tone_likelihood.leftCols(3));
  EXPECT_THROW(save_statistical_model(m, path), std::invalid_argument);
  m = test::synthetic_model();
  m.deformation[2].loaded = false;  // a partial load must not be written as a whole model
  EXPECT_THROW(save_statistical_model(m, path), std::invalid_argument);
}

// libFuzzer's out-of-range read in detail::contour_normals came from a detector's unchecked
// contour-neighbour indices: the detector refuses them (and every other inconsistency).
TEST(ModelValidation, TheDetectorRefusesAnInvalidModel) {
  ActiveShapeModel d = test::synthetic_detector(9);
  EXPECT_NO_THROW(LandmarkDetector{d});
  d.neighbours(3, 1) = 84;
  try {
    LandmarkDetector{d};
    ADD_FAILURE() << "accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("neighbour 1 of landmark 3 is 84"), std::string::npos)
        << e.what();
  }
  d = test::synthetic_detector(9);
  d.profile_inverse[1].conservativeResize(10, Eigen::NoChange);
  EXPECT_THROW(LandmarkDetector{d}, std::invalid_argument);
  d = test::synthetic_detector(9);
  d.shape.variances[0] = kNaN;
  EXPECT_THROW(LandmarkDetector{d}, std::invalid_argument);
  // the same through an archive of its own (get_active_shape_model validates)
  ArrayArchive a;
  d = test::synthetic_detector(9);
  d.neighbours(0, 0) = -3;
  put_active_shape_model(a, "asm.", d);
  try {
    get_active_shape_model(a, "asm.");
    ADD_FAILURE() << "read";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("section asm: neighbour 0 of landmark 0 is -3"),
              std::string::npos)
        << e.what();
  }
}

namespace {

/// One random damaging value for a field (as the fuzzer would try).
void corrupt_field(test::Bytes& b, const test::ArchiveField& f, std::mt19937_64& rng) {
  auto pick = [&](std::initializer_list<long double> v) {
    return *(v.begin() + static_cast<long>(rng() % v.size()));
  };
  unsigned char* p = b.data() + f.offset;
  switch (f.kind) {
    case test::ArchiveField::f64: {
      double v;
      std::memcpy(&v, p, 8);
      const double n = static_cast<double>(pick({0, 1, 2, 3, 4, 5, 6, 7, 8}));
      const double out = n == 0   ? kNaN
                         : n == 1 ? kInf
                         : n == 2 ? -kInf
                         : n == 3 ? -1.0
                         : n == 4 ? 0.0
                         : n == 5 ? 1e300
                         : n == 6 ? -v
                         : n == 7 ? v * 1e6
                                  : v + 1.0;
      std::memcpy(p, &out, 8);
      break;
    }
    case test::ArchiveField::i32: {
      int v;
      std::memcpy(&v, p, 4);
      const long long choices[] = {-1,
                                   std::numeric_limits<int>::min(),
                                   std::numeric_limits<int>::max(),
                                   0,
                                   v + 1LL,
                                   v - 1LL,
                                   100001,
                                   5000,
                                   84,
                                   2,
                                   3};
      const int out = static_cast<int>(choices[rng() % std::size(choices)]);
      std::memcpy(p, &out, 4);
      break;
    }
    case test::ArchiveField::byte:
    case test::ArchiveField::type: {
      const unsigned char choices[] = {0, 1, 2, 3, 4, 255, '\n', 'a'};
      *p = choices[rng() % std::size(choices)];
      break;
    }
    default: {  // length, count and dimension fields
      std::uint64_t v = 0;
      std::memcpy(&v, p, f.size);
      const std::uint64_t choices[] = {0,          1,          v + 1,      v - 1, v * 2, 0x7fffffff,
                                       0x80000000, 1ULL << 40, 1ULL << 63, ~0ULL, v + 8, 1025};
      const std::uint64_t out = choices[rng() % std::size(choices)];
      std::memcpy(p, &out, f.size);
      break;
    }
  }
}

}  // namespace

TEST(ModelValidation, RandomSingleFieldCorruptionsWithARecomputedChecksumNeverCrash) {
  const test::Bytes valid = read_bytes(valid_file());
  const test::ArchiveLayout layout = test::walk_archive(valid);
  ASSERT_TRUE(layout.complete);
  std::vector<test::ArchiveField> headers, payload;
  for (const auto& f : layout.fields)
    (f.kind == test::ArchiveField::f64 || f.kind == test::ArchiveField::i32 ||
             f.kind == test::ArchiveField::byte
         ? payload
         : headers)
        .push_back(f);
  const std::string path = temp_path("random.fsm");
  std::mt19937_64 rng(16);
  int loaded = 0, rejected = 0;
  for (int it = 0; it < 400; ++it) {
    test::Bytes b = valid;
    const auto& fields = it % 2 ? headers : payload;
    const test::ArchiveField f = fields[rng() % fields.size()];
    corrupt_field(b, f, rng);
    test::fix_checksum(b);
    write_bytes(path, b);
    try {
      const StatisticalModel m = load_statistical_model(path);
      ++loaded;
      // what loads is usable: the consumers that index with the loaded arrays do not crash
      if (!m.detector.empty()) {
        const LandmarkDetector d(m.detector);
        const MatrixXdR mean = Eigen::Map<const MatrixXdR>(m.detector.shape.mean.data(),
                                                           m.detector.num_landmarks(), 2);
        d.fit_shape(mean * 100.0);
      }
      m.landmark_pca.reconstruct(m.landmark_pca.project(m.landmark_pca.mean));
      m.skin_tones.posterior(m.subject_tones);
    } catch (const Error&) {
      ++rejected;
    } catch (const std::exception& e) {
      ADD_FAILURE() << "iteration " << it << ", field at " << f.offset << ": " << e.what();
    }
  }
  EXPECT_GT(rejected, 150);
  EXPECT_GT(loaded, 10);
  std::remove(path.c_str());
}

TEST(ModelValidation, TheBuiltModelIsValid) {
  const char* dir = std::getenv("FACESKETCH_MODEL");
  if (!dir) GTEST_SKIP() << "FACESKETCH_MODEL is not set (CTest sets it to build/model)";
  const std::string path = std::string(dir) + "/model.fsm";
  ASSERT_TRUE(std::filesystem::exists(path)) << path << " is missing: run ./setup.sh";
  const StatisticalModel m = load_statistical_model(path);
  EXPECT_NO_THROW(validate_statistical_model(m));
  if (!m.detector.empty()) {
    EXPECT_NO_THROW(LandmarkDetector{m.detector});
  }
}
