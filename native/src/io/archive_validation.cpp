// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/io/archive_validation.h"

#include "../validation_checks.h"

namespace facesketch {

using namespace detail;

void validate_scalar_entry(const ArrayArchive& a, const std::string& name,
                           const std::string& section) {
  expect_shape(*float_entry(a, name, section, "a float64 1x1 array"), 1, 1, section,
               field_of(name, section));
}

void validate_vector_entry(const ArrayArchive& a, const std::string& name,
                           const std::string& section, Eigen::Index size) {
  const MatrixXdR& m = *float_entry(a, name, section, "a float64 row vector");
  if (m.rows() != 1 || (size >= 0 && m.cols() != size))
    fail(section, field_of(name, section) + " is " + shape(m.rows(), m.cols()) + " (expected " +
                      (size >= 0 ? shape(1, size) : std::string("1xN")) + ")");
}

void validate_int_vector_entry(const ArrayArchive& a, const std::string& name,
                               const std::string& section, Eigen::Index size) {
  const std::string field = field_of(name, section);
  if (!a.has(name)) fail(section, field + " is missing (expected an int32 row vector)");
  const MatrixXiR* m = nullptr;
  try {
    m = &a.int_matrix(name);
  } catch (const Error&) {
    fail(section, field + " is not an int32 array (expected an int32 row vector)");
  }
  if (m->rows() != 1 || (size >= 0 && m->cols() != size))
    fail(section, field + " is " + shape(m->rows(), m->cols()) + " (expected " +
                      (size >= 0 ? shape(1, size) : std::string("1xN")) + ")");
}

void validate_matrix_entry(const ArrayArchive& a, const std::string& name,
                           const std::string& section) {
  float_entry(a, name, section, "a float64 array");
}

}  // namespace facesketch
