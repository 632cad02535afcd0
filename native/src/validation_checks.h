// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
// Internal: the checks shared by the archive-entry, PCA and model validators
// (io/archive_validation.h, prior/pca_validation.h, model/model_validation.h). Each failure
// throws facesketch::Error "section <name>: <problem> (expected ...)".

#include <cmath>
#include <string>

#include "facesketch/error.h"
#include "facesketch/io/array_archive.h"
#include "facesketch/types.h"

namespace facesketch::detail {

[[noreturn]] inline void fail(const std::string& section, const std::string& what) {
  throw Error("section " + section + ": " + what);
}

inline std::string shape(Eigen::Index rows, Eigen::Index cols) {
  return std::to_string(rows) + "x" + std::to_string(cols);
}

/// "landmark_pca.total_variance" in section "landmark_pca" → "total_variance".
inline std::string field_of(const std::string& name, const std::string& section) {
  if (name.size() > section.size() + 1 && name.compare(0, section.size(), section) == 0 &&
      name[section.size()] == '.')
    return name.substr(section.size() + 1);
  return name;
}

template <class M>
void expect_shape(const M& m, Eigen::Index rows, Eigen::Index cols, const std::string& section,
                  const std::string& field, const std::string& why = "") {
  if (m.rows() != rows || m.cols() != cols)
    fail(section, field + " is " + shape(m.rows(), m.cols()) + " (expected " + shape(rows, cols) +
                      (why.empty() ? "" : ": " + why) + ")");
}

inline void expect_count(Eigen::Index n, Eigen::Index expected, const std::string& section,
                         const std::string& field, const std::string& why = "") {
  if (n != expected)
    fail(section, field + " has " + std::to_string(n) + " values (expected " +
                      std::to_string(expected) + (why.empty() ? "" : ": " + why) + ")");
}

/// Every value finite; the message names the first one that is not.
template <class M>
void expect_finite(const M& m, const std::string& section, const std::string& field) {
  if (m.allFinite()) return;
  for (Eigen::Index r = 0; r < m.rows(); ++r)
    for (Eigen::Index c = 0; c < m.cols(); ++c)
      if (!std::isfinite(m(r, c)))
        fail(section, field + " has a non-finite value at (" + std::to_string(r) + ", " +
                          std::to_string(c) + ")");
}

inline void expect_index(long long value, long long count, const std::string& section,
                         const std::string& what) {
  if (value < 0 || value >= count)
    fail(section, what + " is " + std::to_string(value) + " (expected 0.." +
                      std::to_string(count - 1) + ")");
}

inline const MatrixXdR* float_entry(const ArrayArchive& a, const std::string& name,
                                    const std::string& section, const std::string& expected) {
  if (!a.has(name))
    fail(section, field_of(name, section) + " is missing (expected " + expected + ")");
  try {
    return &a.matrix(name);
  } catch (const Error&) {
    fail(section, field_of(name, section) + " is not a float64 array (expected " + expected + ")");
  }
}

template <class V>
Eigen::Index vector_size(const V& v) {
  return static_cast<Eigen::Index>(v.size());
}

}  // namespace facesketch::detail
