// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <string>

#include "facesketch/io/array_archive.h"

namespace facesketch {

/// Checks of the entries of an ArrayArchive read from a file that may come from elsewhere,
/// before a loader reads them, so every read is in bounds. Each throws facesketch::Error
/// "section <section>: <field> ... (expected ...)".

/// Entry `name` exists and is a float64 1x1 array.
void validate_scalar_entry(const ArrayArchive& archive, const std::string& name,
                           const std::string& section);
/// Entry `name` exists and is a float64 1 by n array (n = `size` unless `size` < 0).
void validate_vector_entry(const ArrayArchive& archive, const std::string& name,
                           const std::string& section, Eigen::Index size = -1);
/// Entry `name` exists and is an int32 1 by n array (n = `size` unless `size` < 0).
void validate_int_vector_entry(const ArrayArchive& archive, const std::string& name,
                               const std::string& section, Eigen::Index size = -1);
/// Entry `name` exists and is a float64 array (any shape).
void validate_matrix_entry(const ArrayArchive& archive, const std::string& name,
                           const std::string& section);

}  // namespace facesketch
