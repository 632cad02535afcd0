// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <string>

#include "facesketch/types.h"

namespace facesketch {

/// A versioned binary container of named arrays, the on-disk form of every FaceSketch model.
///
/// Layout (little-endian): magic "FACESKCH", uint32 format version, uint32 length + kind string,
/// uint64 entry count, then per entry: uint32 length + name, uint8 type (1 float64 matrix, 2 int32
/// matrix, 3 bytes), uint64 rows, uint64 cols, payload; finally a uint64 FNV-1a hash of all
/// preceding bytes. Loading checks the magic, the kind, the version, every size against the bytes
/// left and the hash, so unknown versions, truncated or corrupted files fail with a clear message.
class ArrayArchive {
 public:
  void put(const std::string& name, const MatrixXdR& value);
  void put(const std::string& name, const MatrixXiR& value);
  void put_string(const std::string& name, const std::string& value);

  bool has(const std::string& name) const;
  /// True for an entry load() read through without keeping it (its finite values checked);
  /// its shape in rows and cols.
  bool skipped(const std::string& name, Eigen::Index* rows = nullptr,
               Eigen::Index* cols = nullptr) const;
  /// Throws facesketch::Error naming the entry when it is missing or of another type.
  const MatrixXdR& matrix(const std::string& name) const;
  const MatrixXiR& int_matrix(const std::string& name) const;
  const std::string& string(const std::string& name) const;
  /// Move an entry out (the archive no longer holds it); throws like matrix().
  MatrixXdR take_matrix(const std::string& name);
  MatrixXiR take_int_matrix(const std::string& name);

  /// Write atomically (to a temporary file, then renamed). Throws facesketch::Error on I/O errors.
  void save(const std::string& path, const std::string& kind, std::uint32_t version) const;
  /// Read and verify. Throws facesketch::Error (missing file, not a FaceSketch file, other kind,
  /// version other than `version`, truncated, corrupted).
  static ArrayArchive load(const std::string& path, const std::string& kind, std::uint32_t version);
  /// load() that decodes only the entries `skip` rejects: the others are read through (the
  /// checksum covers every byte) but never allocated, so a request pays only for what it uses.
  static ArrayArchive load(const std::string& path, const std::string& kind, std::uint32_t version,
                           const std::function<bool(const std::string& name)>& skip);
  /// One string entry of a file, found by scanning the entry headers only (payloads are seeked
  /// over, nothing is verified: load() does that). Throws facesketch::Error if it is absent.
  static std::string peek_string(const std::string& path, const std::string& name);
  /// The format version stored in a file (throws facesketch::Error if it is not a FaceSketch file).
  static std::uint32_t peek_version(const std::string& path);

 private:
  std::map<std::string, MatrixXdR> doubles_;
  std::map<std::string, MatrixXiR> ints_;
  std::map<std::string, std::string> strings_;
  std::map<std::string, std::pair<Eigen::Index, Eigen::Index>> skipped_;
};

}  // namespace facesketch
