// SPDX-License-Identifier: GPL-3.0-or-later
// libFuzzer target: the model file loader (ArrayArchive + load_statistical_model, whole and
// partial). The harness recomputes the checksum of every input (anyone can: it never stops a
// crafted file), so mutations reach the validation. A file must either load or fail with
// facesketch::Error (any other exception escapes and is reported), and a model that loads must
// be usable: the consumers that index with its arrays are run on it.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "archive_bytes.h"
#include "facesketch/error.h"
#include "facesketch/io/array_archive.h"
#include "facesketch/landmarks/landmark_detector.h"
#include "facesketch/model/statistical_model.h"
#include "facesketch/prior/eigen_surfaces.h"

using namespace facesketch;

namespace {

const std::string& scratch_path() {
  static const std::string p = [] {
    const char* dir = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
    return std::string(dir) + "/facesketch_fuzz_model_" + std::to_string(getpid()) + ".fsm";
  }();
  return p;
}

/// Run what indexes with the loaded arrays: the detector (with a shape fit and a detection on
/// a small drawing when its canonical image is small), the PCAs, eigen-surfaces, the GMM.
void exercise(const StatisticalModel& m) {
  if (!m.detector.empty()) {
    const LandmarkDetector d(m.detector);  // validated: must construct
    const int l = m.detector.num_landmarks();
    const MatrixXdR mean = Eigen::Map<const MatrixXdR>(m.detector.shape.mean.data(), l, 2);
    d.fit_shape(MatrixXdR((mean * 200.0).array() + 100.0));
    if (m.detector.canonical_image_size() <= 96) {
      Image img(80, 80, 1, 1.0f);
      for (int y = 20; y < 60; ++y) img.at(20, y, 0) = img.at(59, y, 0) = 0.0f;
      for (int x = 20; x < 60; ++x) img.at(x, 20, 0) = img.at(x, 59, 0) = 0.0f;
      try {
        d.detect(img);
      } catch (const Error&) {
      }
    }
  }
  m.landmark_pca.reconstruct(m.landmark_pca.project(m.landmark_pca.mean));
  for (const DeformationPca& g : m.deformation)
    if (g.loaded) eigen_surfaces(g, 3, 1.0);
  m.skin_tones.posterior(m.subject_tones);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  test::Bytes b(data, data + size);
  test::fix_checksum(b);
  const std::string& path = scratch_path();
  {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) std::abort();
    if (size && std::fwrite(b.data(), 1, b.size(), f) != b.size()) std::abort();
    std::fclose(f);
  }
  try {
    exercise(load_statistical_model(path));
  } catch (const Error&) {
  }
  try {  // the partial load: header scan for the group names, skipped payloads
    ModelSections s;
    s.all_groups = false;
    s.groups = {"all"};
    s.vertex_pca = false;
    s.detector = size > 0 && (data[0] & 1);
    exercise(load_statistical_model(path, s));
  } catch (const Error&) {
  } catch (const std::invalid_argument&) {  // the file has no group "all": documented
  }
  return 0;
}
