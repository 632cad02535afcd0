// FaceSketch: 3D faces from 2D sketch landmarks.
// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <stdexcept>
#include <string>

namespace facesketch {

/// An I/O or numerical failure (a file that cannot be read, a solve that does not converge).
/// Bad arguments are reported with std::invalid_argument instead. The core never aborts.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

}  // namespace facesketch
